"""Small synthetic red/green recordings for the audio tests (no dependency on the synth-audio generator).

Red: a short 1 kHz chirp once a second (a locator tone); green: 500 Hz ticks about eight times a second
(a WALK pattern); both over slowly varying noise, so the classes are learnable but not identical windows.
"""

from __future__ import annotations

import numpy as np

SR = 16000


def synth_class(label: str, seconds: float, seed: int, sample_rate: int = SR) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * sample_rate)) / sample_rate
    if label == "red":
        period, length, freq = 1.0 + 0.1 * rng.random(), 0.03, 1000.0
    else:
        period, length, freq = 0.12 + 0.02 * rng.random(), 0.02, 500.0
    gate = (t % period) < length
    tone = np.sin(2 * np.pi * freq * t) * gate
    noise = rng.standard_normal(len(t)) * (1.0 + 0.5 * np.sin(2 * np.pi * t / 7.0))
    return (0.2 * tone + 0.05 * noise).astype(np.float32)


def write_two_file_layout(folder, seconds: float = 40.0, seed: int = 0):
    from avtl.media import write_audio

    folder.mkdir(parents=True, exist_ok=True)
    for i, label in enumerate(("red", "green")):
        write_audio(folder / f"{label}.wav", synth_class(label, seconds, seed + i), SR)
    return folder
