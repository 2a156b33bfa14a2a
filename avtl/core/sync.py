"""Audio-visual synchronisation: cutting a stream into fixed-length data points.

A *data point* (the paper's unit of evaluation, section "Audio-Visual Fusion") covers ``point_s`` seconds
(250 ms by default, the audio frame length) of audio together with the video frames whose presentation
timestamps fall inside it. Point ``i`` spans ``[origin_s + i * point_s, origin_s + (i + 1) * point_s)``.

Frames are assigned by timestamp, never by count, so any frame rate, variable frame rates and dropped frames
are handled: at 30 FPS the points alternately receive 8 and 7 frames (7.5 on average); a dropped frame simply
leaves its point one frame short.

Frame selection decides, *as each frame arrives*, whether it is analysed (detector + HSV). Deciding on arrival
keeps the per-frame work on the hot path and lets the detector run on a frame before its point is complete.

- ``paper``: of the first ``floor(point_s * fps)`` frames of the point, every ``stride``-th one starting with
  the first (stride 2 by default). At 30 FPS and 250 ms: frames 0, 2, 4, 6 of the first 7, i.e. 4 frames, as
  the paper. At 24 FPS: 0, 2, 4 (3 frames); at 60 FPS: 0, 2, ..., 14 (8 frames); at 29.97 FPS: 4 frames.
- ``all``: every ``stride``-th frame of the point (stride 1 by default: every frame).

"The first frames of the point" counts the frames that actually arrived in the point, so a dropped frame
shifts the selection to the next one that arrived rather than losing an analysed frame.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from avtl.core.types import AudioChunk

#: Timestamps within this many seconds below a point boundary are treated as on it (PTS rounding).
BOUNDARY_TOLERANCE_S = 1e-6

POLICIES = ("paper", "all")


@dataclass(frozen=True)
class SelectionPolicy:
    """Which frames of a data point are analysed.

    name: ``paper`` or ``all`` (see the module docstring).
    stride: analyse every ``stride``-th frame; ``None`` means the policy's default (2 for ``paper``, 1 for
    ``all``).
    """

    name: str = "paper"
    stride: int | None = None

    def __post_init__(self) -> None:
        if self.name not in POLICIES:
            raise ValueError(
                f"unknown frame-selection policy {self.name!r}; choose from {', '.join(POLICIES)}"
            )
        if self.stride is not None and self.stride < 1:
            raise ValueError(f"frame stride must be at least 1, got {self.stride}")

    @property
    def effective_stride(self) -> int:
        if self.stride is not None:
            return int(self.stride)
        return 2 if self.name == "paper" else 1

    def window(self, point_s: float, fps: float) -> int | None:
        """How many leading frames of a point are eligible (``None``: all of them)."""
        if self.name == "all":
            return None
        return max(1, int(math.floor(point_s * fps + 1e-9)))

    def selects(self, position: int, point_s: float, fps: float) -> bool:
        """Whether the ``position``-th frame (0-based, in arrival order) of a point is analysed."""
        window = self.window(point_s, fps)
        if window is not None and position >= window:
            return False
        return position % self.effective_stride == 0

    def to_dict(self) -> dict:
        return {"name": self.name, "stride": self.effective_stride}


def point_index(time_s: float, point_s: float, origin_s: float = 0.0) -> int:
    """Index of the data point holding timestamp ``time_s`` (may be negative before ``origin_s``)."""
    return int(math.floor((time_s - origin_s) / point_s + BOUNDARY_TOLERANCE_S / point_s))


def point_span(index: int, point_s: float, origin_s: float = 0.0) -> tuple[float, float]:
    """``(start_s, end_s)`` of data point ``index``."""
    return origin_s + index * point_s, origin_s + (index + 1) * point_s


def assign_frames(frame_times: Iterable[float], point_s: float = 0.25, origin_s: float = 0.0) -> np.ndarray:
    """Data-point index of every frame timestamp (vectorised :func:`point_index`)."""
    t = np.asarray(list(frame_times), dtype=np.float64)
    return np.floor((t - origin_s) / point_s + BOUNDARY_TOLERANCE_S / point_s).astype(np.int64)


def select_frames(
    frame_times: Iterable[float],
    point_s: float = 0.25,
    fps: float = 30.0,
    policy: SelectionPolicy | str = "paper",
    origin_s: float = 0.0,
) -> dict[int, list[int]]:
    """Offline helper: ``{point index: [positions in frame_times of the selected frames]}``.

    ``frame_times`` must be in presentation order. Gives exactly what :class:`DataPointAssembler` selects.
    """
    pol = SelectionPolicy(policy) if isinstance(policy, str) else policy
    out: dict[int, list[int]] = {}
    counts: dict[int, int] = {}
    for k, idx in enumerate(assign_frames(frame_times, point_s, origin_s)):
        idx = int(idx)
        pos = counts.get(idx, 0)
        counts[idx] = pos + 1
        out.setdefault(idx, [])
        if pol.selects(pos, point_s, fps):
            out[idx].append(k)
    return out


class FrameRateEstimator:
    """Frame rate from the timestamps seen so far: the median of the last ``window`` frame intervals.

    Used when a live source does not declare its rate. Deterministic in the frame sequence, so an offline and
    a live run over the same frames estimate the same rates.
    """

    def __init__(self, nominal_fps: float | None = None, window: int = 31, default_fps: float = 30.0):
        self.nominal_fps = nominal_fps
        self.default_fps = default_fps
        self._intervals: list[float] = []
        self._last: float | None = None
        self.window = window

    def update(self, time_s: float) -> None:
        if self._last is not None and time_s > self._last:
            self._intervals.append(time_s - self._last)
            if len(self._intervals) > self.window:
                self._intervals.pop(0)
        self._last = time_s

    @property
    def fps(self) -> float:
        if self.nominal_fps:
            return float(self.nominal_fps)
        if not self._intervals:
            return self.default_fps
        return 1.0 / float(np.median(self._intervals))


@dataclass
class FrameSlot:
    """Where an arriving frame goes: its data point, its position in that point and whether it is analysed."""

    point: int
    position: int
    selected: bool


@dataclass
class DataPoint:
    """A completed data point: its span, the audio samples over the span and the per-frame payloads.

    ``frames`` holds ``(time_s, payload)`` for every *selected* frame in arrival order; ``n_frames`` counts
    all frames that arrived in the span (selected or not). ``audio_coverage`` is the fraction of the span's
    samples that came from the stream (the rest, lost or missing audio, is zero-filled).
    """

    index: int
    start_s: float
    end_s: float
    audio: np.ndarray
    sample_rate: int
    frames: list[tuple[float, object]] = field(default_factory=list)
    n_frames: int = 0
    audio_coverage: float = 1.0


class _AudioBuffer:
    """Mono samples on an absolute sample clock; gaps are zero-filled, overlaps keep the first copy."""

    def __init__(self, sample_rate: int):
        self.sample_rate = sample_rate
        self.base = 0  # absolute index of buffer[0]
        self.buffer = np.zeros(0, np.float32)
        self.valid = np.zeros(0, bool)
        self.end = None  # absolute index one past the last received sample

    def push(self, chunk: AudioChunk) -> None:
        if chunk.sample_rate != self.sample_rate:
            raise ValueError(f"audio chunk at {chunk.sample_rate} Hz, pipeline expects {self.sample_rate} Hz")
        samples = np.asarray(chunk.samples, dtype=np.float32).reshape(-1)
        start = int(round(chunk.start_s * self.sample_rate))
        if self.end is None:
            self.base = min(start, 0) if start < 0 else 0
            self.end = self.base
        if start < self.end:  # overlap with what we have: drop the repeated head
            samples = samples[self.end - start :]
            start = self.end
        if len(samples) == 0:
            return
        gap = start - self.end
        self.buffer = np.concatenate([self.buffer, np.zeros(gap, np.float32), samples])
        self.valid = np.concatenate([self.valid, np.zeros(gap, bool), np.ones(len(samples), bool)])
        self.end = start + len(samples)

    def covers(self, abs_end: int) -> bool:
        return self.end is not None and self.end >= abs_end

    def take(self, abs_start: int, abs_end: int) -> tuple[np.ndarray, float]:
        n = abs_end - abs_start
        out = np.zeros(n, np.float32)
        ok = np.zeros(n, bool)
        lo, hi = max(abs_start, self.base), min(abs_end, self.base + len(self.buffer))
        if hi > lo:
            out[lo - abs_start : hi - abs_start] = self.buffer[lo - self.base : hi - self.base]
            ok[lo - abs_start : hi - abs_start] = self.valid[lo - self.base : hi - self.base]
        return out, float(ok.mean()) if n else 1.0

    def discard_before(self, abs_index: int) -> None:
        drop = abs_index - self.base
        if drop > 0:
            drop = min(drop, len(self.buffer))
            self.buffer = self.buffer[drop:]
            self.valid = self.valid[drop:]
            self.base += drop


class DataPointAssembler:
    """Streaming assignment of frames and audio to data points.

    Feed it frames (:meth:`frame_slot` on arrival, then :meth:`add_frame` with whatever per-frame result
    the caller computed) and audio (:meth:`add_audio`) in any interleaving; :meth:`pop_complete` returns the
    points that are complete, in order. A point is complete when the audio has reached its end and a frame at
    or after its end has arrived (so no more frames can belong to it). With ``has_video=False`` (or
    ``has_audio=False``) only the other stream gates completion. ``max_video_lag_s``: a live camera that
    stalls must not block decisions forever, so a point is also closed when the audio is that far past its end
    (``None`` waits for the video however long it takes).
    :meth:`finish` closes everything that is left at the end of the stream.

    The result depends only on the timestamps and samples fed in, not on how the audio was chunked or how
    the streams were interleaved (within ``max_video_lag_s``), which makes offline and live runs identical.
    """

    def __init__(
        self,
        point_s: float = 0.25,
        sample_rate: int = 16000,
        policy: SelectionPolicy | str = "paper",
        fps: float | None = None,
        origin_s: float = 0.0,
        has_video: bool = True,
        has_audio: bool = True,
        max_video_lag_s: float | None = 2.0,
    ):
        if point_s <= 0:
            raise ValueError(f"data point length must be positive, got {point_s}")
        self.point_s = float(point_s)
        self.sample_rate = int(sample_rate)
        self.policy = SelectionPolicy(policy) if isinstance(policy, str) else policy
        self.fps_estimator = FrameRateEstimator(fps)
        self.origin_s = float(origin_s)
        self.has_video = has_video
        self.has_audio = has_audio
        self.max_video_lag_s = max_video_lag_s
        self._audio = _AudioBuffer(self.sample_rate)
        self._frames: dict[int, list[tuple[float, object]]] = {}
        self._counts: dict[int, int] = {}
        self._next = 0  # first point not yet emitted
        self._latest_frame_point = -1  # highest point index any frame has reached
        self._last_frame_time: float | None = None
        self._max_point_seen = -1

    # --- frames -------------------------------------------------------------------------------------------
    def frame_slot(self, time_s: float, register: bool = True) -> FrameSlot:
        """Say where an arriving frame goes and whether to analyse it.

        Frames must arrive in presentation order; a frame older than one already seen, or belonging to a point
        already emitted, gets ``selected=False`` and a negative position and is ignored by :meth:`add_frame`.
        ``register=False`` defers telling the assembler that the video has reached this frame (which lets
        earlier points complete) to :meth:`register_frame`: a caller that analyses frames asynchronously
        registers each frame only once the results of the frames before it were added.
        """
        idx = point_index(time_s, self.point_s, self.origin_s)
        if idx < self._next or (self._last_frame_time is not None and time_s <= self._last_frame_time):
            return FrameSlot(idx, -1, False)
        self.fps_estimator.update(time_s)
        self._last_frame_time = time_s
        pos = self._counts.get(idx, 0)
        self._counts[idx] = pos + 1
        slot = FrameSlot(idx, pos, self.policy.selects(pos, self.point_s, self.fps_estimator.fps))
        if register:
            self.register_frame(slot)
        return slot

    def register_frame(self, slot: FrameSlot) -> None:
        """Record that the video reached ``slot``'s point (see :meth:`frame_slot`)."""
        if slot.position < 0:
            return
        self._latest_frame_point = max(self._latest_frame_point, slot.point)
        self._max_point_seen = max(self._max_point_seen, slot.point)

    def add_frame(self, slot: FrameSlot, time_s: float, payload: object) -> None:
        """Attach the analysis result of a selected frame to its point."""
        if slot.position < 0 or slot.point < self._next:
            return
        self._frames.setdefault(slot.point, []).append((time_s, payload))

    # --- audio --------------------------------------------------------------------------------------------
    def add_audio(self, chunk: AudioChunk) -> None:
        self._audio.push(chunk)
        if self._audio.end is not None and self._audio.end > 0:
            last = point_index(self._audio.end / self.sample_rate - 1e-9, self.point_s, self.origin_s)
            self._max_point_seen = max(self._max_point_seen, last)

    # --- output -------------------------------------------------------------------------------------------
    def _sample(self, t: float) -> int:
        return int(round(t * self.sample_rate))

    def _ready(self, index: int) -> bool:
        start, end = point_span(index, self.point_s, self.origin_s)
        audio_done = (not self.has_audio) or self._audio.covers(self._sample(end))
        video_done = (not self.has_video) or self._latest_frame_point > index
        if audio_done and not video_done and self.max_video_lag_s is not None and self._audio.end is not None:
            if self._audio.end / self.sample_rate >= end + self.max_video_lag_s:
                video_done = True
        return audio_done and video_done

    def _emit(self, index: int) -> DataPoint:
        start, end = point_span(index, self.point_s, self.origin_s)
        a0, a1 = self._sample(start), self._sample(end)
        if self.has_audio:
            audio, coverage = self._audio.take(a0, a1)
        else:
            audio, coverage = np.zeros(a1 - a0, np.float32), 0.0
        self._audio.discard_before(a1)
        point = DataPoint(
            index=index,
            start_s=start,
            end_s=end,
            audio=audio,
            sample_rate=self.sample_rate,
            frames=self._frames.pop(index, []),
            n_frames=self._counts.pop(index, 0),
            audio_coverage=coverage,
        )
        self._next = index + 1
        return point

    def pop_complete(self) -> list[DataPoint]:
        out = []
        while self._next <= self._max_point_seen and self._ready(self._next):
            out.append(self._emit(self._next))
        return out

    def finish(self) -> list[DataPoint]:
        """Emit every remaining point up to the last one any stream reached.

        A trailing point is only emitted if the audio covers at least half of it (or there is no audio and a
        frame reached it), so the ragged end of a file does not produce a mostly-empty decision.
        """
        out = self.pop_complete()
        while self._next <= self._max_point_seen:
            start, end = point_span(self._next, self.point_s, self.origin_s)
            if self.has_audio:
                enough = self._audio.end is not None and self._audio.end >= self._sample(
                    start + self.point_s / 2
                )
            else:
                enough = self._next in self._counts
            if not enough:
                self._frames.pop(self._next, None)
                self._counts.pop(self._next, None)
                self._next += 1
                continue
            out.append(self._emit(self._next))
        return out


def chunk_audio(
    samples: np.ndarray, sample_rate: int, chunk_samples: int, start_s: float = 0.0
) -> list[AudioChunk]:
    """Split a signal into :class:`AudioChunk` pieces (testing and replay helper)."""
    out = []
    for k in range(0, len(samples), chunk_samples):
        out.append(AudioChunk(samples[k : k + chunk_samples], sample_rate, start_s + k / sample_rate))
    return out
