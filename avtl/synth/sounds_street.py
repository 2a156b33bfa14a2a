"""Street ambience at a crossing: traffic rumble, passing vehicles, horns, voices and wind.

Levels are absolute (dB on the :data:`avtl.synth.sounds.DB_FULL_SCALE` scale, roughly dB SPL at the
microphone), so the ambient level a scene produces, and therefore the SNR of the crossing signal, emerges from
how busy the scene is. A :class:`Scene` holds the ranges one recording's parameters are drawn from.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avtl.synth.sounds import Bands, add_at, butter_sos, db_to_rms, filtered_noise, formant_sos, smooth_noise

SPEED_OF_SOUND = 343.0


@dataclass(frozen=True)
class Scene:
    """Ranges for one kind of street: distant-traffic rumble and wind levels (dB), event rates (1/s)."""

    name: str
    rumble_db: tuple[float, float]
    vehicle_rate_hz: tuple[float, float]
    voice_rate_hz: tuple[float, float]
    wind_db: tuple[float, float]
    horn_rate_hz: tuple[float, float]


SCENES: dict[str, Scene] = {
    s.name: s
    for s in (
        Scene("quiet_street", (40, 48), (0.02, 0.07), (0.02, 0.08), (25, 40), (0.0, 0.005)),
        Scene("suburban_road", (50, 58), (0.10, 0.30), (0.03, 0.10), (30, 45), (0.003, 0.01)),
        Scene("city_centre", (55, 63), (0.15, 0.35), (0.25, 0.60), (30, 45), (0.01, 0.03)),
        Scene("arterial_road", (61, 69), (0.35, 0.80), (0.02, 0.08), (30, 45), (0.01, 0.03)),
        Scene("windy", (46, 55), (0.05, 0.20), (0.02, 0.08), (55, 66), (0.0, 0.01)),
    )
}

# Vowel formants (F1, F2, F3) in Hz, adult averages; babble cycles through them syllable by syllable.
_VOWELS = np.array(
    [
        (730, 1090, 2440),
        (530, 1840, 2480),
        (270, 2290, 3010),
        (570, 840, 2410),
        (300, 870, 2240),
        (660, 1720, 2410),
        (490, 1350, 1690),
        (440, 1020, 2240),
    ],
    dtype=np.float64,
)


def add_rumble(bands: Bands, rng: np.random.Generator, level_db: float) -> None:
    """Distant traffic: low-passed noise whose level drifts a few dB over tens of seconds."""
    sr = bands.low_sr
    sos = butter_sos(2, rng.uniform(120, 350), "lowpass", sr)
    x = filtered_noise(bands.n_low, rng, sos)
    drift_db = 3.0 * smooth_noise(bands.n_low, sr, 0.08, rng) + 1.5 * smooth_noise(bands.n_low, sr, 0.4, rng)
    bands.low += db_to_rms(level_db) * x * 10 ** (drift_db / 20)


def add_wind(bands: Bands, rng: np.random.Generator, level_db: float) -> None:
    """Wind on the microphone: very low-frequency buffeting in gusts a few seconds long."""
    sr = bands.low_sr
    sos = butter_sos(2, rng.uniform(60, 160), "lowpass", sr)
    x = filtered_noise(bands.n_low, rng, sos)
    gust = np.exp(1.2 * smooth_noise(bands.n_low, sr, 0.35, rng))
    gust /= np.sqrt(np.mean(gust**2))
    bands.low += db_to_rms(level_db) * x * gust


def add_vehicles(bands: Bands, rng: np.random.Generator, rate_hz: float, events: list) -> None:
    """Passing vehicles: tyre noise swelling as 1/distance, and engine harmonics with a Doppler glide."""
    from scipy.signal import sosfilt

    duration = bands.duration_s
    lead = 4.0
    count = int(rng.poisson(rate_hz * (duration + 2 * lead)))
    if count == 0:
        return
    ctrl_hz = 100.0
    t_ctrl = np.arange(int(duration * ctrl_hz) + 2) / ctrl_hz
    tyre_power = np.zeros_like(t_ctrl)
    t_low = np.arange(bands.n_low) / bands.low_sr
    for _ in range(count):
        tc = rng.uniform(-lead, duration + lead)
        heavy = rng.random() < 0.15
        ref_db = rng.uniform(86, 92) if heavy else rng.uniform(76, 84)
        closest_m = rng.uniform(3.0, 15.0)
        speed = rng.uniform(7.0, 17.0)
        r = np.hypot(closest_m, speed * (t_ctrl - tc))
        tyre_power += db_to_rms(ref_db) ** 2 / r**2
        if 0 <= tc < duration:
            events.append((float(tc), "vehicle"))
        # Engine: firing-frequency harmonics, shifted by the radial speed (approaching high, receding low).
        a, b = np.searchsorted(t_low, [tc - 3.0, tc + 3.0])
        if b - a < 2:
            continue
        tw = t_low[a:b]
        s = speed * (tw - tc)
        rw = np.hypot(closest_m, s)
        dr_dt = speed * s / rw
        f0 = rng.uniform(28, 110) * (1.4 if heavy else 1.0)
        f = f0 * SPEED_OF_SOUND / (SPEED_OF_SOUND + dr_dt)
        phase = 2 * np.pi * np.cumsum(f) / bands.low_sr + rng.uniform(0, 2 * np.pi)
        tone = np.zeros_like(tw)
        for k in range(1, 6):
            if k * f0 * 1.1 < 0.45 * bands.low_sr:
                tone += np.sin(k * phase + rng.uniform(0, 6.3)) / k
        fade = np.sin(np.linspace(0, np.pi, b - a)) ** 2
        engine_db = ref_db - rng.uniform(4, 10)
        bands.low[a:b] += db_to_rms(engine_db) / rw * tone * fade / 0.9
    # Tyre/road noise: one broadband noise shaped by the summed swell of every vehicle.
    sos = butter_sos(2, (150.0, rng.uniform(1500, 3000)), "bandpass", bands.mid_sr)
    noise = sosfilt(sos.astype(np.float32), rng.standard_normal(bands.n_mid, dtype=np.float32))
    noise /= np.sqrt(np.mean(noise**2)) + 1e-12
    env = np.interp(np.arange(bands.n_mid) / bands.mid_sr, t_ctrl, np.sqrt(tyre_power))
    bands.mid += (noise * env).astype(np.float32)


def add_horns(bands: Bands, rng: np.random.Generator, rate_hz: float, events: list) -> None:
    """Car horns: two detuned harmonic tones, a quarter to over a second long, sometimes a double toot."""
    sr = bands.mid_sr
    for _ in range(int(rng.poisson(rate_hz * bands.duration_s))):
        t0 = rng.uniform(0, bands.duration_s)
        level = rng.uniform(100, 108) - 20 * np.log10(rng.uniform(10, 50))
        f1 = rng.uniform(380, 460)
        f2 = f1 * rng.uniform(1.18, 1.3)
        toots = [rng.uniform(0.25, 1.2)] if rng.random() < 0.6 else [rng.uniform(0.12, 0.3)] * 2
        start = t0
        for dur in toots:
            t = np.arange(int(dur * sr)) / sr
            x = np.zeros_like(t)
            for f in (f1, f2):
                for k in range(1, 9):
                    if k * f < 0.45 * sr:
                        x += np.sin(2 * np.pi * k * f * t) / k
            env = np.clip(t / 0.01, 0, 1) * np.clip((dur - t) / 0.03, 0, 1)
            x *= env / (np.sqrt(np.mean(x**2)) + 1e-12)
            add_at(bands.mid, x.astype(np.float32), int(start * sr), float(db_to_rms(level)))
            events.append((float(start), "horn"))
            start += dur + rng.uniform(0.08, 0.2)


def _utterance(duration_s: float, sample_rate: float, rng: np.random.Generator) -> np.ndarray:
    """Speech-like sound: a glottal pulse train and aspiration through a cascade of vowel formant resonators,
    one vowel per syllable, with the odd fricative."""
    from scipy.signal import sosfilt

    n = int(duration_s * sample_rate)
    f0 = rng.uniform(90, 140) if rng.random() < 0.5 else rng.uniform(170, 260)
    f0_track = f0 * (1 + 0.08 * smooth_noise(n, sample_rate, 3.0, rng))
    phase = np.cumsum(f0_track) / sample_rate
    source = np.zeros(n)
    source[np.nonzero(np.diff(np.floor(phase), prepend=0.0))[0]] = 1.0
    source = np.diff(source, prepend=0.0)  # radiation: +6 dB/octave on the glottal pulses
    source += 0.01 * rng.standard_normal(n)
    fricative = butter_sos(2, 3500, "highpass", sample_rate)
    out = np.zeros(n)
    pos = 0
    while pos < n:
        syl = int(rng.uniform(0.12, 0.32) * sample_rate)
        seg = slice(pos, min(n, pos + syl))
        m = seg.stop - seg.start
        if m < 8:
            break
        if rng.random() < 0.15:
            y = filtered_noise(m, rng, fricative) * 0.3
        else:
            formants = _VOWELS[rng.integers(len(_VOWELS))] * rng.uniform(0.9, 1.15)
            y = sosfilt(formant_sos(formants, 60 + 0.08 * formants, sample_rate), source[seg])
            y /= np.sqrt(np.mean(y**2)) + 1e-12
        out[seg] += y * np.sin(np.linspace(0, np.pi, m)) ** 0.7
        pos += syl + int(rng.uniform(0.0, 0.12) * sample_rate)
    return out / (np.sqrt(np.mean(out**2)) + 1e-12)


def add_voices(bands: Bands, rng: np.random.Generator, rate_hz: float, events: list) -> None:
    """Passers-by talking, 1.5-10 m away; at high rates utterances overlap into babble."""
    sr = bands.mid_sr
    for _ in range(int(rng.poisson(rate_hz * bands.duration_s))):
        t0 = rng.uniform(-1.0, bands.duration_s)
        x = _utterance(rng.uniform(0.6, 2.5), sr, rng)
        level = rng.uniform(55, 66) - 20 * np.log10(rng.uniform(1.5, 10.0))
        add_at(bands.mid, x.astype(np.float32), int(t0 * sr), float(db_to_rms(level)))
        if t0 >= 0:
            events.append((float(t0), "voice"))


def add_street(bands: Bands, rng: np.random.Generator, scene: Scene, events: list) -> None:
    """All ambience of ``scene`` into ``bands`` (each component draws its own parameters from ``rng``)."""
    u = rng.uniform
    add_rumble(bands, rng, u(*scene.rumble_db))
    add_wind(bands, rng, u(*scene.wind_db))
    add_vehicles(bands, rng, u(*scene.vehicle_rate_hz), events)
    add_voices(bands, rng, u(*scene.voice_rate_hz), events)
    add_horns(bands, rng, u(*scene.horn_rate_hz), events)
