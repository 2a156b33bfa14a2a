"""Noise made by the recorder itself: a walking quadruped robot, or a hand holding a phone.

The robot trots: diagonal leg pairs strike alternately, each pair at the gait frequency (2-3 Hz, rising with
walking speed), so the microphone hears 4-6 impacts a second, often as a double hit because the two feet of a
pair land a few milliseconds apart. Each impact is a low thump plus a scuff/clack on pavement, which sits in
the same band and near the same rate as the Australian WALK ticks, the reason the paper's green accuracy drops
while moving. Twelve joint motors add a whine whose pitch follows walking speed and the gait cycle.
"""

from __future__ import annotations

import numpy as np

from avtl.synth.sounds import Bands, add_at, butter_sos, db_to_rms, filtered_noise, smooth_noise


def robot_speed(n: int, sample_rate: float, rng: np.random.Generator) -> np.ndarray:
    """Normalised walking speed in [0.3, 1], drifting over a few seconds (1 = fastest trot)."""
    return np.clip(0.65 + 0.25 * smooth_noise(n, sample_rate, 0.25, rng), 0.3, 1.0)


def _impact_templates(sample_rate: int, rng: np.random.Generator, count: int = 6) -> list[np.ndarray]:
    """Scuffs/clacks of a foot on pavement: band-passed noise under a fast decay, unit RMS."""
    out = []
    for _ in range(count):
        n = int(rng.uniform(0.025, 0.06) * sample_rate)
        lo = rng.uniform(500, 1500)
        sos = butter_sos(2, (lo, lo * rng.uniform(2.5, 5.0)), "bandpass", sample_rate)
        t = np.arange(n) / sample_rate
        x = filtered_noise(n, rng, sos) * np.exp(-t / rng.uniform(0.006, 0.02))
        out.append((x / (np.sqrt(np.mean(x[: n // 3] ** 2)) + 1e-12)).astype(np.float32))
    return out


def add_robot(bands: Bands, rng: np.random.Generator, events: list, ambient_db: float) -> None:
    """Footstep impacts and motor whine of a trotting quadruped, levels relative to ``ambient_db``."""
    sr = bands.sample_rate
    ctrl_hz = 1000.0
    n_ctrl = int(bands.duration_s * ctrl_hz) + 2
    speed = robot_speed(n_ctrl, ctrl_hz, rng)
    gait_hz = rng.uniform(1.9, 2.2) + rng.uniform(0.7, 0.9) * speed  # per leg pair
    gait_phase = np.cumsum(gait_hz) / ctrl_hz + rng.uniform(0, 1)
    # Each half cycle one diagonal pair lands.
    strikes = np.nonzero(np.diff(np.floor(2 * gait_phase)))[0] + 1
    clacks = _impact_templates(sr, rng)
    thump_hz = rng.uniform(60, 140)
    thump_decay = rng.uniform(0.02, 0.05)
    t_thump = np.arange(int(6 * thump_decay * bands.low_sr)) / bands.low_sr
    thump = np.sin(2 * np.pi * thump_hz * t_thump) * np.exp(-t_thump / thump_decay)
    thump /= np.sqrt(np.mean(thump[: len(thump) // 3] ** 2))
    foot_db = ambient_db + rng.uniform(4, 12)
    clack_share_db = rng.uniform(-10, 0)  # rubber feet thud; on hard paving they also clack
    for idx in strikes:
        t = idx / ctrl_hz + rng.normal(0, 0.006)
        if t < 0 or t >= bands.duration_s:
            continue
        events.append((float(t), "footstep"))
        step_db = foot_db + 4 * (speed[idx] - 0.65) + rng.normal(0, 2.0)
        for foot in range(2):
            tf = t + (rng.uniform(0.003, 0.025) if foot else 0.0)
            g = float(db_to_rms(step_db - 3 * foot))
            add_at(bands.low, thump, int(tf * bands.low_sr), g)
            clack = clacks[int(rng.integers(len(clacks)))]
            add_at(bands.full, clack, int(tf * sr), g * 10 ** (clack_share_db / 20))
    _add_motor_whine(bands, rng, speed, gait_phase, ctrl_hz, ambient_db + rng.uniform(-8, 4))


def _add_motor_whine(
    bands: Bands,
    rng: np.random.Generator,
    speed: np.ndarray,
    gait_phase: np.ndarray,
    ctrl_hz: float,
    level_db: float,
) -> None:
    """Harmonic whine: pitch rises with speed and swings with each stride; a faint PWM tone if it fits."""
    sr = bands.mid_sr
    t = np.arange(bands.n_mid) / sr
    t_ctrl = np.arange(len(speed)) / ctrl_hz
    spd = np.interp(t, t_ctrl, speed)
    swing = np.sin(2 * np.pi * np.interp(t, t_ctrl, gait_phase))
    f = rng.uniform(180, 400) * (0.6 + 0.8 * spd) * (1 + 0.15 * swing)
    theta = 2 * np.pi * np.cumsum(f) / sr
    # sin(k*theta) by the Chebyshev recurrence: one sin and one cos for all harmonics.
    s_prev, s_k = np.zeros_like(theta), np.sin(theta)
    two_cos = 2 * np.cos(theta)
    whine = np.zeros_like(theta)
    f_max = float(f.max())
    for k, amp in enumerate((1.0, 0.5, 0.35, 0.2, 0.15), start=1):
        if k * f_max >= 0.45 * sr:
            break
        whine += amp * s_k
        s_prev, s_k = s_k, two_cos * s_k - s_prev
    whine *= 0.5 + 0.5 * spd
    whine /= np.sqrt(np.mean(whine**2)) + 1e-12
    pwm_hz = rng.uniform(6000, 16000)
    if pwm_hz < 0.45 * sr:
        whine += 0.1 * np.sin(2 * np.pi * pwm_hz * t)
    bands.mid += (db_to_rms(level_db) * whine).astype(np.float32)


def add_handling(
    bands: Bands, rng: np.random.Generator, events: list, ambient_db: float, rate_hz: float
) -> None:
    """A hand on a phone: occasional rubs (low-passed noise, up to a second) and thumps."""
    sr = bands.mid_sr
    for _ in range(int(rng.poisson(rate_hz * bands.duration_s))):
        t0 = rng.uniform(0, bands.duration_s)
        events.append((float(t0), "handling"))
        if rng.random() < 0.6:
            n = int(rng.uniform(0.2, 0.9) * sr)
            x = filtered_noise(n, rng, butter_sos(2, rng.uniform(600, 2000), "lowpass", sr))
            x *= np.sin(np.linspace(0, np.pi, n)) ** 2
            add_at(
                bands.mid,
                x.astype(np.float32),
                int(t0 * sr),
                float(db_to_rms(ambient_db + rng.uniform(-6, 4))),
            )
        else:
            n = int(0.12 * bands.low_sr)
            tt = np.arange(n) / bands.low_sr
            x = np.sin(2 * np.pi * rng.uniform(50, 120) * tt) * np.exp(-tt / 0.025)
            x /= np.sqrt(np.mean(x[: n // 3] ** 2))
            add_at(bands.low, x, int(t0 * bands.low_sr), float(db_to_rms(ambient_db + rng.uniform(0, 10))))
