"""Synthetic crossing audio: accessible-signal sounds following a light cycle, in street ambience, as heard by
a robot (stationary, occluded or walking) or by a person holding a phone.

Two entry points:

- :func:`crossing_track` renders the soundtrack of one light-cycle schedule (the video generator calls it);
  :func:`render_crossing` is the same with everything it drew (device, scene, SNR, events).
- :func:`generate_handheld` writes the paper's handheld training layout (``red.wav`` + ``green.wav``, or
  ``red/*.wav`` + ``green/*.wav`` clips), stitched from recordings at several crossings in several street
  scenes.

Level model. Everything is in dB on :data:`avtl.synth.sounds.DB_FULL_SCALE` (roughly dB SPL at the
microphone). The street's ambient level emerges from the scene; the push-button device tracks it (measured
over a few seconds, clipped to 35-75 dB as in NSW ATS/2) and plays its WALK ticks ``walk_offset_db`` above it
at 1 m; the sound falls by 20 log10(distance) on its way to the microphone. ``snr_db``, when given, replaces
that chain: the WALK ticks are then exactly ``snr_db`` above the locally measured ambient (pulse RMS against
ambient RMS), and the locator and alert keep their device-relative gains. Finally a phone-like recorder
high-passes the mix, sets its gain and soft-limits it into [-1, 1].
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from avtl.core.types import Condition
from avtl.media import write_audio
from avtl.synth.sounds import (
    PROFILES,
    TICK,
    TOCK,
    ApsDevice,
    Bands,
    add_at,
    butter_sos,
    db_to_rms,
    draw_device,
    render_alert,
    render_locator,
    render_tick,
    rms_to_db,
    smooth_noise,
    upsample,
)
from avtl.synth.sounds_robot import add_handling, add_robot
from avtl.synth.sounds_street import SCENES, Scene, add_street, add_voices
from avtl.synth.timeline import WALK, CycleTiming, Phase, make_cycle

#: The paper's three robot conditions, plus ``handheld`` (the phone recordings the audio model learns from).
CONDITIONS: tuple[str, ...] = (*(c.value for c in Condition), "handheld")
#: The conditions a robot records in (``generate_handheld(robot_share=...)`` draws among them).
ROBOT_CONDITIONS: tuple[str, ...] = tuple(c.value for c in Condition)
LAYOUTS: tuple[str, str] = ("two-file", "folders")

#: Event kinds reported with ``return_events=True``. ``footstep`` marks the first foot of each diagonal pair.
EVENT_KINDS: tuple[str, ...] = (
    "locator",
    "alert",
    "walk_tick",
    "footstep",
    "vehicle",
    "horn",
    "voice",
    "handling",
)

_TEMPLATE_VARIANTS = 3


@dataclass
class CrossingAudio:
    """A rendered soundtrack and what was drawn to make it."""

    samples: np.ndarray
    sample_rate: int
    events: list[tuple[float, str]]
    device: ApsDevice
    scene: str
    condition: str
    distance_m: float
    ambient_db: float
    snr_db: float  # WALK-tick level above the tracked ambient (median over the track)
    walk_onsets: list[tuple[float, float]] = field(default_factory=list)  # (phase start, first tick time)


def _ambient_tracker(ambient: np.ndarray, sample_rate: float, window_s: float = 3.0):
    """The ambient level (dB) a device measures at time t: block RMS smoothed over ``window_s``."""
    block = max(1, min(len(ambient), int(0.25 * sample_rate)))
    nb = max(1, len(ambient) // block)
    power = np.mean(ambient[: nb * block].reshape(nb, block).astype(np.float64) ** 2, axis=1)
    k = max(1, int(round(window_s / 0.25)))
    smoothed = np.convolve(np.pad(power, (k // 2, k - 1 - k // 2), mode="edge"), np.ones(k) / k, mode="valid")
    centres = (np.arange(nb) + 0.5) * block / sample_rate
    level_db = rms_to_db(np.sqrt(smoothed))
    return lambda t: np.interp(t, centres, level_db)


def _distance_track(condition: str, rng: np.random.Generator, duration_s: float):
    """Microphone-to-speaker distance over time: a phone held near the button (0.3-1.5 m), or a robot waiting
    at the kerb beside the pole (0.5-1.5 m; moving: wandering between about 0.5 and 3 m). With the device
    offsets this puts the median WALK-tick SNR near 7 dB for the robot, where an MFCC random forest trained on
    the handheld set scores close to the paper's stationary audio accuracy."""
    if condition == "handheld":
        d = rng.uniform(0.3, 1.5)
        return d, lambda t: np.full(np.shape(t), d)
    d = rng.uniform(0.5, 1.5)
    if condition != "moving":
        return d, lambda t: np.full(np.shape(t), d)
    ctrl_hz = 10.0
    wander = np.exp(0.35 * smooth_noise(int(duration_s * ctrl_hz) + 2, ctrl_hz, 0.1, rng))
    track = np.clip(d * wander, 0.5, 3.0)
    grid = np.arange(len(track)) / ctrl_hz
    return d, lambda t: np.interp(t, grid, track)


def _signal_schedule(
    phases: Sequence[Phase], duration_s: float, device: ApsDevice, rng: np.random.Generator
) -> tuple[list[tuple[float, str, int]], list[tuple[float, float]]]:
    """When each sound of the device plays: (time, kind, timbre) and the WALK onsets (phase start, first
    tick)."""
    out: list[tuple[float, str, int]] = []
    onsets: list[tuple[float, float]] = []
    loc_offset = rng.uniform(0, device.locator_period_s)
    for p in phases:
        start, end = max(0.0, p.start_s), min(duration_s, p.end_s)
        if end <= start:
            continue
        if p.kind == WALK:
            if p.start_s > 1e-6:
                # A real change to green: alert (if the device has one), then ticks after the onset delay.
                if device.alert_duration_s > 0:
                    out.append((start + rng.uniform(0.0, 0.03), "alert", 0))
                first = start + rng.uniform(*device.onset_delay_s)
                onsets.append((start, first))
            else:
                # The clip begins part-way through WALK: ticks already running.
                first = start + rng.uniform(0, device.walk_period_s)
            n_ticks = max(0, int(np.ceil((end - first) / device.walk_period_s)))
            for i in range(n_ticks):
                t = first + i * device.walk_period_s + rng.normal(0, 0.0003)
                if t < end:
                    out.append((t, "walk_tick", TOCK if i % 2 else TICK))
        else:
            k0 = int(np.ceil((start - loc_offset) / device.locator_period_s))
            t = loc_offset + k0 * device.locator_period_s
            while t + device.locator_duration_s <= end:
                out.append((t, "locator", 0))
                t += device.locator_period_s
    out.sort()
    return out, onsets


def render_crossing(
    phases: Sequence[Phase],
    duration_s: float,
    sample_rate: int,
    seed: int,
    profile: str = "au",
    condition: str = "stationary",
    snr_db: float | None = None,
    *,
    device: ApsDevice | None = None,
    scene: str | Scene | None = None,
) -> CrossingAudio:
    """Render ``duration_s`` of crossing audio following ``phases``; see the module docstring for the level
    model.

    ``device`` and ``scene`` (a name in :data:`SCENES` or a :class:`Scene`) are drawn from ``seed`` when not
    given. ``condition`` is one of :data:`CONDITIONS`: the robot conditions differ in distance and, for
    ``moving``, the robot's own footsteps and motor whine; ``handheld`` is a phone held near the button, with
    handling noise.
    """
    if profile not in PROFILES:
        raise ValueError(f"unknown profile {profile!r}; expected one of {', '.join(PROFILES)}")
    if condition not in CONDITIONS:
        raise ValueError(f"unknown condition {condition!r}; expected one of {', '.join(CONDITIONS)}")
    if duration_s <= 0 or sample_rate < 4000:
        raise ValueError(f"need duration_s > 0 and sample_rate >= 4000, got {duration_s}, {sample_rate}")
    sr = int(sample_rate)
    n = int(round(duration_s * sr))
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(6)]
    dev_rng, sig_rng, amb_rng, robot_rng, mic_rng, dist_rng = rngs
    if device is None:
        device = draw_device(profile, dev_rng)
    if scene is None:
        scene = SCENES[list(SCENES)[int(amb_rng.integers(len(SCENES)))]]
    elif isinstance(scene, str):
        if scene not in SCENES:
            raise ValueError(f"unknown scene {scene!r}; expected one of {', '.join(SCENES)}")
        scene = SCENES[scene]
    events: list[tuple[float, str]] = []

    street = Bands(n, sr)
    add_street(street, amb_rng, scene, events)
    if condition == "occluded":
        # Occluders are mostly people and vehicles close to the robot: more nearby talk.
        add_voices(street, amb_rng, 0.1, events)
    # The street has nothing above the mid band, so its level can be measured there before upsampling.
    ambient_mid = street.mid + upsample(street.low, street.low_factor, street.n_mid)
    ambient_db = float(rms_to_db(np.sqrt(np.mean(ambient_mid.astype(np.float64) ** 2))))
    ambient_at = _ambient_tracker(ambient_mid, street.mid_sr)

    # The device's sounds, each placed at its own level.
    distance_m, distance_at = _distance_track(condition, dist_rng, duration_s)
    locators = [render_locator(device, sr, sig_rng) for _ in range(_TEMPLATE_VARIANTS)]
    ticks = [[render_tick(device, sr, sig_rng, w) for _ in range(_TEMPLATE_VARIANTS)] for w in (TICK, TOCK)]
    alert = render_alert(device, sr)
    schedule, onsets = _signal_schedule(phases, duration_s, device, sig_rng)
    times = np.array([s[0] for s in schedule])

    def tick_level(t):
        amb = ambient_at(t)
        if snr_db is not None:
            return amb + snr_db
        return np.clip(amb, 35.0, 75.0) + device.walk_offset_db - 20 * np.log10(distance_at(t))

    signal = np.zeros(n, np.float32)
    if len(schedule):
        base = tick_level(times)
        jitter = sig_rng.normal(0, 0.7, len(schedule))
        for (t, kind, timbre), lvl, jit in zip(schedule, base, jitter, strict=True):
            if kind == "walk_tick":
                tpl, gain_db = ticks[timbre][int(sig_rng.integers(_TEMPLATE_VARIANTS))], 0.0
            elif kind == "locator":
                tpl, gain_db = locators[int(sig_rng.integers(_TEMPLATE_VARIANTS))], device.locator_gain_db
            else:
                tpl, gain_db, jit = alert, device.alert_gain_db, 0.0
            add_at(signal, tpl, int(round(t * sr)), float(db_to_rms(lvl + gain_db + jit)))
            events.append((float(t), kind))
    grid = np.linspace(0, duration_s, 64)
    nominal_snr = float(np.median(tick_level(grid) - ambient_at(grid)))

    # Street reflections and the far-side button of the same crossing: delayed, quieter copies.
    mix = signal.copy()
    for delay_ms, gain_db in (
        (sig_rng.uniform(4, 25), sig_rng.uniform(-14, -8)),
        (sig_rng.uniform(20, 60), sig_rng.uniform(-18, -12)),
        (sig_rng.uniform(40, 90), sig_rng.uniform(-22, -14)),
    ):
        d = int(delay_ms * sr / 1000)
        if d < n:
            mix[d:] += signal[: n - d] * np.float32(10 ** (gain_db / 20))

    # The recorder's own noise goes into the street's bands so that one upsampling serves all of it.
    street.mid = ambient_mid
    street.low[:] = 0.0
    if condition == "moving":
        add_robot(street, robot_rng, events, ambient_db)
        # The phone in its mount knocks and rubs now and then as the body sways.
        add_handling(street, robot_rng, events, ambient_db - 10, rate_hz=0.05)
    elif condition == "handheld":
        add_handling(street, robot_rng, events, ambient_db - 6, rate_hz=0.04)
    street.full += mix
    mix = street.mixdown()

    samples = _record(mix, sr, mic_rng)
    events.sort()
    return CrossingAudio(
        samples=samples,
        sample_rate=sr,
        events=events,
        device=device,
        scene=scene.name,
        condition=condition,
        distance_m=float(distance_m),
        ambient_db=ambient_db,
        snr_db=float(snr_db) if snr_db is not None else nominal_snr,
        walk_onsets=onsets,
    )


def _record(mix: np.ndarray, sample_rate: int, rng: np.random.Generator) -> np.ndarray:
    """A phone recorder: high-pass (small MEMS capsule), automatic gain, soft limiting to [-1, 1]."""
    from scipy.signal import sosfilt

    x = sosfilt(butter_sos(2, rng.uniform(70, 130), "highpass", sample_rate).astype(np.float32), mix)
    x = x.astype(np.float32)
    x += np.float32(db_to_rms(18.0)) * rng.standard_normal(len(x), dtype=np.float32)  # self-noise, ~18 dB
    peak = float(np.percentile(np.abs(x[::7]), 99.9)) if len(x) >= 7 else float(np.abs(x).max())
    x *= np.float32(rng.uniform(0.25, 0.6) / max(peak, 1e-9))
    return (0.98 * np.tanh(x / 0.98)).astype(np.float32)


def crossing_track(
    phases: Sequence[Phase],
    duration_s: float,
    sample_rate: int,
    seed: int,
    profile: str = "au",
    condition: str = "stationary",
    snr_db: float | None = None,
    return_events: bool = False,
):
    """Crossing audio for a light-cycle schedule: float32 mono in [-1, 1], ``round(duration_s * sample_rate)``
    samples; with ``return_events=True`` also the sorted list of ``(time_s, kind)`` events
    (:data:`EVENT_KINDS`).

    See :func:`render_crossing` for the options and everything that was drawn.
    """
    track = render_crossing(phases, duration_s, sample_rate, seed, profile, condition, snr_db)
    return (track.samples, track.events) if return_events else track.samples


# ------------------------------------------------------------------------------------------------------------
# The handheld training layout.

#: Phase lengths of the handheld sessions: longer WALK phases than a robot clip so green fills as fast as red.
HANDHELD_TIMING = CycleTiming(red_s=(8.0, 20.0), walk_s=(8.0, 18.0), clearance_s=(2.0, 5.0))
_SESSION_S = 60.0
_FADE_S = 0.01
_MIN_SEGMENT_S = 1.0


@dataclass
class Segment:
    """One stretch of a session's audio placed in a class stream."""

    label: str  # "red" | "green"
    start_s: float  # in the class stream
    duration_s: float
    crossing: int
    scene: str
    snr_db: float
    session: int
    source_start_s: float
    file: str = ""
    condition: str = "handheld"  # where the session was recorded from: handheld, or a robot condition


@dataclass
class HandheldResult:
    out_dir: Path
    files: list[Path]
    segments: list[Segment]
    devices: list[ApsDevice]


def _class_segments(phases: Sequence[Phase]) -> list[tuple[str, float, float]]:
    """Contiguous red (DON'T WALK + clearance) and green (WALK) stretches of a session."""
    out: list[tuple[str, float, float]] = []
    for p in phases:
        label = "green" if p.kind == WALK else "red"
        if out and out[-1][0] == label and abs(out[-1][2] - p.start_s) < 1e-6:
            out[-1] = (label, out[-1][1], p.end_s)
        else:
            out.append((label, p.start_s, p.end_s))
    return out


def _fade(x: np.ndarray, n_fade: int) -> np.ndarray:
    x = x.copy()
    n_fade = min(n_fade, len(x) // 2)
    if n_fade > 0:
        ramp = (0.5 - 0.5 * np.cos(np.linspace(0, np.pi, n_fade))).astype(np.float32)
        x[:n_fade] *= ramp
        x[-n_fade:] *= ramp[::-1]
    return x


def generate_handheld(
    out_dir: str | Path,
    seconds: float,
    seed: int,
    profile: str = "au",
    sample_rate: int = 16000,
    layout: str = "two-file",
    clip_s: float = 10.0,
    n_crossings: int = 5,
    snr_db_range: tuple[float, float] | None = None,
    on_progress: Callable[[float], None] | None = None,
    robot_share: float = 0.0,
) -> HandheldResult:
    """Write ``seconds`` of red and ``seconds`` of green handheld audio under ``out_dir``.

    The audio is stitched from 60 s recording sessions at ``n_crossings`` crossings (one APS device each, a
    usual street scene each, sometimes a different one, as on another day), recorded with a phone held near
    the button: no robot, slight handling noise. Stretches are cut at phase boundaries (green includes the
    WALK onset: alert and delay) and joined with 10 ms fades.

    ``layout="two-file"`` writes ``red.wav`` and ``green.wav`` (the paper's layout); ``"folders"`` writes
    ``red/*.wav`` and ``green/*.wav`` clips of at most ``clip_s`` seconds, never spanning two sessions. Both
    write ``segments.csv`` (where every stretch came from: crossing, scene, SNR; use it for crossing-wise
    splits) and ``handheld.json`` (the options and the devices). ``snr_db_range`` fixes each session's
    WALK-tick SNR to a uniform draw instead of the distance-and-level model. ``on_progress(seconds_added)`` is
    called per session.

    ``robot_share`` of the sessions are recorded from the robot instead of by hand, in one of the robot
    conditions drawn evenly (stationary, occluded, moving: the distance model of each and, moving, the
    robot's own footsteps and motor whine), so that models trained on it have heard the robot; the
    ``condition`` column of ``segments.csv`` says which. At 0 (the default) the output is the plain
    handheld set, unchanged.
    """
    if not 0.0 <= robot_share <= 1.0:
        raise ValueError(f"robot_share must be within 0..1, got {robot_share}")
    if layout not in LAYOUTS:
        raise ValueError(f"unknown layout {layout!r}; expected one of {', '.join(LAYOUTS)}")
    if seconds <= 0 or clip_s <= 0 or n_crossings < 1:
        raise ValueError("seconds, clip_s and n_crossings must be positive")
    if profile not in PROFILES:
        raise ValueError(f"unknown profile {profile!r}; expected one of {', '.join(PROFILES)}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    sr = int(sample_rate)
    target = int(round(seconds * sr))
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x4A4E]))
    # A stream of its own, so that robot_share=0 draws nothing and leaves the handheld set unchanged.
    robot_rng = np.random.default_rng(np.random.SeedSequence([seed, 0x524F]))
    devices = [draw_device(profile, rng) for _ in range(n_crossings)]
    scene_names = list(SCENES)
    home_scene = [scene_names[int(rng.integers(len(scene_names)))] for _ in range(n_crossings)]

    streams: dict[str, list[np.ndarray]] = {"red": [], "green": []}
    filled = {"red": 0, "green": 0}
    segments: list[Segment] = []
    session = 0
    n_fade = int(_FADE_S * sr)
    while min(filled.values()) < target:
        crossing = session % n_crossings
        scene = (
            home_scene[crossing] if rng.random() < 0.7 else scene_names[int(rng.integers(len(scene_names)))]
        )
        session_seed = int(rng.integers(2**31))
        snr = float(rng.uniform(*snr_db_range)) if snr_db_range is not None else None
        timing = HANDHELD_TIMING
        if filled["red"] >= target:
            timing = CycleTiming(red_s=(2.0, 4.0), walk_s=(10.0, 20.0), clearance_s=(2.0, 3.0))
        elif filled["green"] >= target:
            timing = CycleTiming(red_s=(15.0, 30.0), walk_s=(3.0, 5.0), clearance_s=(2.0, 5.0))
        phases = make_cycle(_SESSION_S, session_seed, timing)
        condition = "handheld"
        if robot_share > 0 and robot_rng.random() < robot_share:
            condition = ROBOT_CONDITIONS[int(robot_rng.integers(len(ROBOT_CONDITIONS)))]
        track = render_crossing(
            phases,
            _SESSION_S,
            sr,
            session_seed,
            profile,
            condition,
            snr,
            device=devices[crossing],
            scene=scene,
        )
        added = 0
        for label, a, b in _class_segments(phases):
            i0, i1 = int(round(a * sr)), int(round(b * sr))
            need = target - filled[label]
            if need <= 0 or (i1 - i0) < _MIN_SEGMENT_S * sr:
                continue
            piece = _fade(track.samples[i0 : min(i1, i0 + need)], n_fade)
            segments.append(
                Segment(
                    label,
                    filled[label] / sr,
                    len(piece) / sr,
                    crossing,
                    scene,
                    track.snr_db,
                    session,
                    a,
                    condition=condition,
                )
            )
            streams[label].append(piece)
            filled[label] += len(piece)
            added += len(piece)
        if on_progress is not None:
            on_progress(added / sr)
        session += 1

    files: list[Path] = []
    if layout == "two-file":
        for label in ("red", "green"):
            path = out_dir / f"{label}.wav"
            write_audio(path, np.concatenate(streams[label]), sr)
            files.append(path)
            for s in segments:
                if s.label == label:
                    s.file = path.name
    else:
        segments = _write_clips(out_dir, streams, segments, sr, clip_s, files)
    _write_segments_csv(out_dir / "segments.csv", segments)
    meta = {
        "generator": "avtl synth audio",
        "profile": profile,
        "seed": seed,
        "seconds_per_class": seconds,
        "sample_rate": sr,
        "layout": layout,
        "clip_s": clip_s if layout == "folders" else None,
        "sessions": session,
        "snr_db_range": list(snr_db_range) if snr_db_range is not None else None,
        "robot_share": robot_share,
        "crossings": [dict(d.to_dict(), home_scene=s) for d, s in zip(devices, home_scene, strict=True)],
    }
    (out_dir / "handheld.json").write_text(json.dumps(meta, indent=2) + "\n")
    return HandheldResult(out_dir, files, segments, devices)


def _write_clips(
    out_dir: Path,
    streams: dict[str, list[np.ndarray]],
    segments: list[Segment],
    sample_rate: int,
    clip_s: float,
    files: list[Path],
) -> list[Segment]:
    """Cut every stretch into clips of at most ``clip_s`` (a short tail joins the clip before it)."""
    out: list[Segment] = []
    clip_n = int(round(clip_s * sample_rate))
    min_tail = int(0.25 * sample_rate)
    counters = {"red": 0, "green": 0}
    pieces = {"red": iter(streams["red"]), "green": iter(streams["green"])}
    for label in ("red", "green"):
        (out_dir / label).mkdir(parents=True, exist_ok=True)
    for seg in segments:
        x = next(pieces[seg.label])
        bounds = list(range(0, len(x), clip_n)) + [len(x)]
        if len(bounds) > 2 and bounds[-1] - bounds[-2] < min_tail:
            del bounds[-2]
        for a, b in zip(bounds[:-1], bounds[1:], strict=True):
            name = f"{seg.label}/{seg.label}_{counters[seg.label]:05d}.wav"
            counters[seg.label] += 1
            write_audio(out_dir / name, x[a:b], sample_rate)
            files.append(out_dir / name)
            out.append(
                Segment(
                    seg.label,
                    seg.start_s + a / sample_rate,
                    (b - a) / sample_rate,
                    seg.crossing,
                    seg.scene,
                    seg.snr_db,
                    seg.session,
                    seg.source_start_s + a / sample_rate,
                    name,
                )
            )
    return out


def _write_segments_csv(path: Path, segments: list[Segment]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            [
                "class",
                "file",
                "start_s",
                "duration_s",
                "crossing",
                "scene",
                "snr_db",
                "session",
                "source_start_s",
                "condition",
            ]
        )
        for s in segments:
            w.writerow(
                [
                    s.label,
                    s.file,
                    f"{s.start_s:.4f}",
                    f"{s.duration_s:.4f}",
                    s.crossing,
                    s.scene,
                    f"{s.snr_db:.2f}",
                    s.session,
                    f"{s.source_start_s:.4f}",
                    s.condition,
                ]
            )


def walk_onset_delays(track: CrossingAudio) -> list[float]:
    """Seconds from each light change to green to its first WALK tick (for reports and tests)."""
    return [first - start for start, first in track.walk_onsets]


def estimate_period(samples: np.ndarray, sample_rate: int, min_s: float, max_s: float) -> tuple[float, float]:
    """Repetition period in ``[min_s, max_s]`` of the onset strength (rises of the log energy envelope above
    300 Hz, 5 ms smoothing, 1 ms hops) and its normalised autocorrelation at that lag (near 1 = strongly
    periodic, near 0 = no repetition). Of autocorrelation peaks within 80 % of the highest, the shortest lag
    wins, so a tick-tock pattern reports its tick period rather than twice it. Used to check tick and locator
    rates."""
    from scipy.signal import sosfilt

    x = sosfilt(butter_sos(2, 300.0, "highpass", sample_rate), samples.astype(np.float64))
    hop = max(1, sample_rate // 1000)
    m = len(x) // hop
    env = np.sqrt(np.mean(x[: m * hop].reshape(m, hop) ** 2, axis=1))
    env = np.log(np.convolve(env, np.ones(5) / 5, mode="same") + 1e-6)
    onset = np.maximum(0.0, np.diff(env, prepend=env[0]))
    onset -= onset.mean()
    spec = np.fft.rfft(onset, 2 * m)
    ac = np.fft.irfft(np.abs(spec) ** 2)[:m]
    ac /= ac[0] + 1e-12
    lo = max(1, int(math.floor(min_s * sample_rate / hop)))
    hi = min(m - 2, int(math.ceil(max_s * sample_rate / hop)))
    if hi <= lo:
        return float("nan"), 0.0
    window = ac[lo : hi + 1]
    peaks = [i for i in range(len(window)) if ac[lo + i] >= ac[lo + i - 1] and ac[lo + i] >= ac[lo + i + 1]]
    best = float(window.max())
    lag = lo + (min(i for i in peaks if window[i] >= 0.8 * best) if peaks else int(np.argmax(window)))
    return lag * hop / sample_rate, float(ac[lag])


# ------------------------------------------------------------------------------------------------------------
# Preview sheet.

_MARKER_BGR = {
    "locator": (0, 220, 255),
    "alert": (255, 0, 255),
    "walk_tick": (80, 255, 80),
    "footstep": (255, 200, 0),
}


def _spectrogram_tile(
    x: np.ndarray, sample_rate: int, events=(), start_s: float = 0.0, width: int = 640, height: int = 240
) -> np.ndarray:
    """Spectrogram (0 to 8 kHz or Nyquist) with coloured ticks along the top at the events' times."""
    import cv2

    from avtl.synth.preview import spectrogram_image

    img = spectrogram_image(x, sample_rate, width=width, height=height, max_hz=min(8000.0, sample_rate / 2))
    dur = len(x) / sample_rate
    for t, kind in events:
        if kind in _MARKER_BGR and start_s <= t < start_s + dur:
            xpix = int((t - start_s) / dur * (width - 1))
            cv2.line(img, (xpix, 0), (xpix, 9), _MARKER_BGR[kind], 2)
    return img


def _excerpt(track: CrossingAudio, start_s: float, end_s: float) -> tuple[np.ndarray, list]:
    sr = track.sample_rate
    return track.samples[int(start_s * sr) : int(end_s * sr)], track.events


def make_preview(
    out_path: str | Path,
    profile: str = "au",
    seed: int = 0,
    sample_rate: int = 16000,
    red: np.ndarray | None = None,
    green: np.ndarray | None = None,
) -> Path:
    """Write a PNG contact sheet of spectrograms: excerpts of the generated ``red``/``green`` audio (if
    given), a WALK onset close-up (alert, then ticks after the onset delay), a full cycle for ``profile``
    and for the other profile, and a moving-robot excerpt. Coloured marks on top: locator yellow, alert
    magenta, WALK tick green, footstep blue."""
    import cv2

    from avtl.synth.preview import contact_sheet

    sr = int(sample_rate)
    tiles: list[tuple[str, np.ndarray]] = []
    if red is not None:
        tiles.append(("red (DON'T WALK + clearance), first 6 s", _spectrogram_tile(red[: 6 * sr], sr)))
    if green is not None:
        tiles.append(("green (WALK), first 6 s", _spectrogram_tile(green[: 6 * sr], sr)))
    cycle = [Phase(0.0, 4.0, "red"), Phase(4.0, 10.0, WALK), Phase(10.0, 14.0, "clearance")]
    onset = render_crossing(cycle, 14.0, sr, seed, profile, "handheld", 12.0, scene="quiet_street")
    delays = ", ".join(f"{d * 1000:.0f} ms" for d in walk_onset_delays(onset))
    x, ev = _excerpt(onset, 3.6, 5.6)
    tiles.append(
        (f"{profile.upper()} WALK onset at 4.0 s: ticks after {delays}", _spectrogram_tile(x, sr, ev, 3.6))
    )
    for prof in (profile, "us" if profile == "au" else "au"):
        track = render_crossing(cycle, 14.0, sr, seed + 1, prof, "stationary")
        caption = (
            f"{prof.upper()} red|WALK 4-10s|clear. {track.device.walk_rate_hz:.1f}/s SNR {track.snr_db:.0f}dB"
        )
        tiles.append((caption, _spectrogram_tile(track.samples, sr, track.events)))
    moving = render_crossing(cycle, 14.0, sr, seed + 2, profile, "moving")
    x, ev = _excerpt(moving, 3.0, 9.0)
    tiles.append(
        (
            f"{profile.upper()} moving robot 3-9 s, footsteps blue, SNR {moving.snr_db:.0f} dB",
            _spectrogram_tile(x, sr, ev, 3.0),
        )
    )
    sheet = contact_sheet(tiles, columns=2, tile_size=(640, 240))
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out_path), sheet):
        raise RuntimeError(f"could not write {out_path}")
    return out_path
