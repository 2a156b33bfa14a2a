"""Accessible pedestrian signal (APS) sounds: device models and the waveforms they play.

Two profiles, after the public descriptions in docs and ``shared/reference.md``:

``au`` (Australia, PB/5-like push buttons, standardised nationally)
    - DON'T WALK and clearance: *locator* pips, 20-30 ms pulses (NSW ATS/2), repeating about every 1-2.5 s
      (the national figure is about once every 2 s; the period is drawn per device).
    - WALK onset: the *alert* ("kapow", the laser or "bwip" sound): a very brief burst of high-frequency sound
      rapidly decaying to a tone near 500 Hz, about 14 dB above ambient.
    - WALK: rapid *ticks*, a pattern repeating every 100-200 ms (about six a second, the seed paper's
      measurement), with a "tick-tock" timbre (alternate ticks pitched lower on most devices). The ticks
      start 300-600 ms after the light turns green (the paper's onset delay).
``us`` (MUTCD 2009 section 4E)
    - DON'T WALK and clearance: a locator tone every 1.0 s, each at most 0.15 s long, several frequencies
      with a strong component near 880 Hz, 2-5 dB above ambient.
    - WALK: a rapid tick at 8-10 per second; no alert.

The exact Australian tick rate and timbre are in a paywalled standard (AS 2353:2018), so every parameter is
drawn per device around these figures rather than fixed. Templates are rendered once per device and sample
rate and normalised to unit RMS over their nominal length, so a level in dB maps straight to a gain.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import lru_cache

import numpy as np

PROFILES: tuple[str, str] = ("au", "us")

#: Tick timbres alternate within a WALK pattern; index 0 is the "tick", 1 the "tock".
TICK, TOCK = 0, 1


@dataclass(frozen=True)
class ApsDevice:
    """One push-button device: what it plays, how fast and how loud.

    Levels are in dB relative to the ambient level the device measures (devices track ambient noise over 35-75
    dB(A)); ``walk_offset_db`` is the WALK tick level above ambient at 1 m; the locator and the alert are
    given relative to the ticks so one SNR figure fixes all three.
    """

    profile: str
    locator_period_s: float
    locator_duration_s: float
    locator_hz: float
    locator_glide: float  # relative frequency change over one pip (a chirp); 0 = steady tone
    locator_partials: tuple[float, ...]  # amplitudes of harmonics 1, 2, 3, ...
    locator_second_tone: (
        float  # ratio of an inharmonic second tone (0 = none); US tones use "several frequencies"
    )
    walk_period_s: float
    tick_hz: float
    tock_ratio: float  # pitch of every other tick relative to tick_hz (1.0 = plain ticks, no tock)
    tick_decay_s: float
    tick_click_mix: float  # share of broadband transient in a tick, 0..1
    tick_partials: tuple[float, ...]
    alert_duration_s: float  # 0 = no alert (US)
    alert_start_hz: float
    alert_end_hz: float
    alert_glide_s: float  # time constant of the exponential fall from start to end frequency
    onset_delay_s: tuple[float, float]  # range the WALK onset delay is drawn from at each onset
    walk_offset_db: float
    locator_gain_db: float
    alert_gain_db: float

    @property
    def walk_rate_hz(self) -> float:
        return 1.0 / self.walk_period_s

    def to_dict(self) -> dict:
        return asdict(self)


def draw_device(profile: str, rng: np.random.Generator) -> ApsDevice:
    """Draw one device of ``profile`` ("au" or "us") with its own pitch, rate, timbre and level."""
    u = rng.uniform
    if profile == "au":
        walk_offset = u(3.0, 9.0)
        return ApsDevice(
            profile="au",
            locator_period_s=u(1.2, 2.4),
            locator_duration_s=u(0.020, 0.030),
            locator_hz=u(650.0, 1500.0),
            locator_glide=float(rng.choice([0.0, u(-0.3, -0.1), u(0.1, 0.4)])),
            locator_partials=(1.0, u(0.0, 0.6), u(0.0, 0.4), u(0.0, 0.2)),
            locator_second_tone=0.0,
            walk_period_s=u(0.11, 0.19),
            tick_hz=u(450.0, 750.0),
            tock_ratio=1.0 if rng.random() < 0.3 else u(0.7, 0.9),
            tick_decay_s=u(0.006, 0.020),
            tick_click_mix=u(0.2, 0.7),
            tick_partials=(1.0, u(0.1, 0.6), u(0.0, 0.4), u(0.0, 0.25)),
            alert_duration_s=u(0.12, 0.26),
            alert_start_hz=u(2500.0, 6000.0),
            alert_end_hz=u(460.0, 560.0),
            alert_glide_s=u(0.010, 0.040),
            onset_delay_s=(0.3, 0.6),
            walk_offset_db=walk_offset,
            locator_gain_db=u(-6.0, -1.0),
            # The alert is specified at 14 dB above ambient; the ticks sit walk_offset above it.
            alert_gain_db=14.0 - walk_offset + u(-1.0, 1.0),
        )
    if profile == "us":
        walk_offset = u(3.0, 8.0)
        return ApsDevice(
            profile="us",
            locator_period_s=1.0,
            locator_duration_s=u(0.04, 0.15),
            locator_hz=u(860.0, 900.0),
            locator_glide=0.0,
            locator_partials=(1.0, u(0.2, 0.7), u(0.1, 0.5), u(0.0, 0.3)),
            locator_second_tone=float(rng.choice([0.0, u(1.3, 1.7)])),
            walk_period_s=1.0 / u(8.0, 10.0),
            tick_hz=u(860.0, 900.0),
            tock_ratio=1.0,
            tick_decay_s=u(0.004, 0.012),
            tick_click_mix=u(0.3, 0.8),
            tick_partials=(1.0, u(0.2, 0.7), u(0.1, 0.5), u(0.0, 0.3)),
            alert_duration_s=0.0,
            alert_start_hz=0.0,
            alert_end_hz=0.0,
            alert_glide_s=0.0,
            onset_delay_s=(0.05, 0.2),
            walk_offset_db=walk_offset,
            # Locator 2-5 dB above ambient.
            locator_gain_db=u(2.0, 5.0) - walk_offset,
            alert_gain_db=0.0,
        )
    raise ValueError(f"unknown APS profile {profile!r}; expected one of {', '.join(PROFILES)}")


def _partials(phase: np.ndarray, amps: tuple[float, ...], f0: float, sample_rate: int) -> np.ndarray:
    """Sum of harmonics of ``phase``, dropping any at or above 0.45 * sample_rate (no aliasing)."""
    out = np.zeros_like(phase)
    for k, a in enumerate(amps, start=1):
        if a > 0 and k * f0 < 0.45 * sample_rate:
            out += a * np.sin(k * phase)
    return out


def _unit_rms(x: np.ndarray, nominal_len: int) -> np.ndarray:
    rms = float(np.sqrt(np.mean(x[: max(1, nominal_len)] ** 2)))
    return (x / rms).astype(np.float32) if rms > 0 else x.astype(np.float32)


def _click(n: int, sample_rate: int, rng: np.random.Generator, decay_s: float) -> np.ndarray:
    """A broadband transient: differentiated noise (a bright hiss) under a fast exponential decay."""
    t = np.arange(n) / sample_rate
    noise = np.diff(rng.standard_normal(n + 1))
    return noise * np.exp(-t / decay_s)


def render_locator(device: ApsDevice, sample_rate: int, rng: np.random.Generator) -> np.ndarray:
    """One locator pip (AU) or locator tone (US), unit RMS over its nominal duration."""
    n = int(round(device.locator_duration_s * sample_rate))
    tail = int(0.01 * sample_rate)
    t = np.arange(n + tail) / sample_rate
    f = device.locator_hz * (1.0 + device.locator_glide * np.clip(t / device.locator_duration_s, 0, 1))
    phase = 2 * np.pi * np.cumsum(f) / sample_rate
    x = _partials(phase, device.locator_partials, float(f.max()), sample_rate)
    if device.locator_second_tone > 0 and device.locator_hz * device.locator_second_tone < 0.45 * sample_rate:
        x += 0.6 * np.sin(device.locator_second_tone * phase)
    attack = min(0.003, device.locator_duration_s / 4)
    env = np.clip(t / attack, 0, 1)
    release = np.exp(-np.clip(t - device.locator_duration_s, 0, None) / 0.003)
    x = x * env * release
    x += 0.05 * _click(len(t), sample_rate, rng, 0.002) * np.abs(x).max()
    return _unit_rms(x, n)


def render_alert(device: ApsDevice, sample_rate: int) -> np.ndarray:
    """The WALK alert: a high burst whose pitch falls exponentially to ``alert_end_hz``; empty if none."""
    if device.alert_duration_s <= 0:
        return np.zeros(0, np.float32)
    n = int(round(device.alert_duration_s * sample_rate))
    t = np.arange(n) / sample_rate
    start = min(device.alert_start_hz, 0.42 * sample_rate)
    f = device.alert_end_hz + (start - device.alert_end_hz) * np.exp(-t / device.alert_glide_s)
    phase = 2 * np.pi * np.cumsum(f) / sample_rate
    # Square-ish timbre (odd harmonics) like a piezo sounder, limited below Nyquist sample by sample.
    x = np.zeros(n)
    for k, a in ((1, 1.0), (3, 0.33), (5, 0.2)):
        x += a * np.sin(k * phase) * (k * f < 0.45 * sample_rate)
    env = np.clip(t / 0.002, 0, 1) * np.clip((device.alert_duration_s - t) / 0.015, 0, 1)
    # The burst at the start is louder than the tone it decays to.
    env *= 1.0 + 1.5 * np.exp(-t / (2 * device.alert_glide_s))
    return _unit_rms(x * env, n)


def render_tick(
    device: ApsDevice, sample_rate: int, rng: np.random.Generator, which: int = TICK
) -> np.ndarray:
    """One WALK tick (``TICK``) or the lower "tock" of a tick-tock pattern (``TOCK``)."""
    decay = device.tick_decay_s
    n = int(round(min(device.walk_period_s * 0.8, 6 * decay + 0.004) * sample_rate))
    t = np.arange(n) / sample_rate
    f0 = device.tick_hz * (device.tock_ratio if which == TOCK else 1.0)
    phase = 2 * np.pi * f0 * t
    body = _partials(phase, device.tick_partials, f0, sample_rate) * np.exp(-t / decay)
    body *= np.clip(t / 0.0005, 0, 1)
    click = _click(n, sample_rate, rng, 0.0015)
    body /= np.sqrt(np.mean(body**2)) + 1e-12
    click /= np.sqrt(np.mean(click**2)) + 1e-12
    x = (1 - device.tick_click_mix) * body + device.tick_click_mix * click
    return _unit_rms(x, int(round(3 * decay * sample_rate)))


# ------------------------------------------------------------------------------------------------------------
# Levels and band-split mixing shared by the APS, street and robot sounds.

#: Sound level (dB) that maps to RMS 1.0 in the float track: a phone microphone clips somewhere above 100 dB
#: SPL, so a 60 dB street sits near RMS 0.01 before the recorder's gain stage.
DB_FULL_SCALE = 100.0

#: Components are synthesised in three bands and upsampled once: ``low`` (~4 kHz: rumble, engines, wind,
#: footstep thumps), ``mid`` (~16 kHz: voices, tyre noise, horns, motor whine) and ``full`` (the output rate:
#: the signal's clicks and bursts). That keeps a minute of 48 kHz audio well under a second to make.
LOW_BAND_HZ = 4000
MID_BAND_HZ = 16000


def db_to_rms(level_db: float | np.ndarray) -> float | np.ndarray:
    return 10.0 ** ((np.asarray(level_db, dtype=np.float64) - DB_FULL_SCALE) / 20.0)


def rms_to_db(rms: float | np.ndarray) -> float | np.ndarray:
    return DB_FULL_SCALE + 20.0 * np.log10(np.maximum(np.asarray(rms, dtype=np.float64), 1e-12))


@lru_cache(maxsize=16)
def _upsampling_fir(factor: int) -> np.ndarray:
    from scipy.signal import firwin

    # Short interpolation filter: the bands are already band-limited well below their Nyquist.
    return firwin(2 * 6 * factor + 1, 0.9 / factor, window=("kaiser", 7.0)).astype(np.float32)


def upsample(x: np.ndarray, factor: int, n_out: int) -> np.ndarray:
    """Integer-factor upsampling with a short polyphase FIR, cropped or zero-padded to ``n_out`` samples."""
    if factor == 1:
        y = x.astype(np.float32)
    else:
        from scipy.signal import resample_poly

        y = resample_poly(x.astype(np.float32), factor, 1, window=_upsampling_fir(factor).copy())
    if len(y) < n_out:
        y = np.pad(y, (0, n_out - len(y)))
    return y[:n_out].astype(np.float32)


class Bands:
    """A track being built in three bands: ``full`` at the output rate, ``mid`` at ``mid_sr`` (~16 kHz) and
    ``low`` at ``low_sr`` (~4 kHz). ``mixdown()`` upsamples the slower bands and adds everything up.
    """

    def __init__(self, n_samples: int, sample_rate: int):
        self.n = int(n_samples)
        self.sample_rate = int(sample_rate)
        self.mid_factor = max(1, self.sample_rate // MID_BAND_HZ)
        self.mid_sr = self.sample_rate / self.mid_factor
        self.n_mid = -(-self.n // self.mid_factor) + 1
        self.low_factor = max(1, int(self.mid_sr // LOW_BAND_HZ))
        self.low_sr = self.mid_sr / self.low_factor
        self.n_low = -(-self.n_mid // self.low_factor) + 1
        self.full = np.zeros(self.n, np.float32)
        self.mid = np.zeros(self.n_mid, np.float32)
        self.low = np.zeros(self.n_low, np.float32)

    @property
    def duration_s(self) -> float:
        return self.n / self.sample_rate

    def mixdown(self) -> np.ndarray:
        mid = self.mid + upsample(self.low, self.low_factor, self.n_mid)
        return self.full + upsample(mid, self.mid_factor, self.n)


def add_at(track: np.ndarray, template: np.ndarray, start: int, gain: float) -> None:
    """Add ``gain * template`` into ``track`` starting at sample ``start``, cropped to the track."""
    n = len(track)
    if start >= n or start + len(template) <= 0:
        return
    a, b = max(0, start), min(n, start + len(template))
    track[a:b] += gain * template[a - start : b - start]


def smooth_noise(n: int, sample_rate: float, rate_hz: float, rng: np.random.Generator) -> np.ndarray:
    """Slowly varying random curve: unit variance at its control points, ``rate_hz`` of them a second."""
    n_ctrl = max(2, int(np.ceil(n / sample_rate * rate_hz)) + 2)
    ctrl = rng.standard_normal(n_ctrl)
    x = np.arange(n) / sample_rate * rate_hz
    return np.interp(x, np.arange(n_ctrl), ctrl)


def butter_sos(order: int, cutoff_hz, btype: str, sample_rate: float) -> np.ndarray:
    """Butterworth SOS with cut-offs clipped inside (0, Nyquist); designs are cached (rounded to 1 Hz)."""
    nyq = sample_rate / 2
    c = np.clip(np.atleast_1d(np.asarray(cutoff_hz, dtype=np.float64)), 1.0, 0.95 * nyq)
    return _butter_cached(int(order), tuple(float(round(v)) for v in c), btype, float(sample_rate)).copy()


@lru_cache(maxsize=512)
def _butter_cached(order: int, cutoffs: tuple[float, ...], btype: str, sample_rate: float) -> np.ndarray:
    from scipy.signal import butter

    sos = butter(
        order, cutoffs if len(cutoffs) > 1 else cutoffs[0], btype=btype, fs=sample_rate, output="sos"
    )
    sos.setflags(write=False)
    return sos


def formant_sos(formants_hz, bandwidths_hz, sample_rate: float) -> np.ndarray:
    """Cascade of Klatt formant resonators (unity gain at DC, a peak at each formant) as SOS rows."""
    rows = []
    for f, bw in zip(formants_hz, bandwidths_hz, strict=True):
        if f + bw >= 0.45 * sample_rate:
            continue
        c = -np.exp(-2 * np.pi * bw / sample_rate)
        b = 2 * np.exp(-np.pi * bw / sample_rate) * np.cos(2 * np.pi * f / sample_rate)
        rows.append([1 - b - c, 0.0, 0.0, 1.0, -b, -c])
    return np.array(rows if rows else [[1.0, 0, 0, 1.0, 0, 0]])


def filtered_noise(n: int, rng: np.random.Generator, sos: np.ndarray) -> np.ndarray:
    """Unit-RMS noise through ``sos``."""
    from scipy.signal import sosfilt

    x = sosfilt(sos, rng.standard_normal(n))
    return x / (np.sqrt(np.mean(x**2)) + 1e-12)
