"""The streaming pipeline: frames and audio in, one :class:`~avtl.core.decision.Decision` per data point out.

One class serves every source: a file (:func:`avtl.media.iter_media`), a live camera and microphone, the
server, the ROS node. The caller pushes items as they arrive (:meth:`Pipeline.push`) and receives the
decisions of the data points that became complete; :meth:`Pipeline.finish` closes the stream. Offline runs
use exactly the same calls, so offline and live decisions are identical for the same input.

Hot path. On arrival each frame is either dropped at once (not selected) or analysed once (detector + HSV in
its box); only the small :class:`~avtl.core.fusion.FrameObservation` is kept, never the image. All the rest
(MFCC, audio classifier, fusion, temporal filter, onset detector) runs once per data point on 250 ms of
audio. Models are loaded once by the caller.

Overlap. :meth:`Pipeline.run` processes a source in the calling thread; :meth:`Pipeline.run_overlapped`
decodes in a background thread and analyses frames in a worker pool (ONNX Runtime and PyAV release the GIL),
while keeping every result in stream order, so its decisions equal :meth:`run`'s.
"""

from __future__ import annotations

import queue
import threading
import time
from collections import deque
from collections.abc import Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

from avtl.core.decision import (
    METHOD_AUDIO,
    METHOD_DECISION,
    METHOD_DECISION_ABSTAIN,
    METHOD_DECISION_TEMPORAL,
    METHOD_FEATURE,
    METHOD_FEATURE_ABSTAIN,
    METHOD_FEATURE_TEMPORAL,
    METHOD_VISION,
    Decision,
    MethodResult,
)
from avtl.core.fusion import (
    AbstainRule,
    decision_level,
    feature_vector,
    state_from_probabilities,
    summarize_vision,
)
from avtl.core.onset import GreenClock, OnsetConfig, OnsetDetector
from avtl.core.sync import DataPoint, DataPointAssembler, SelectionPolicy
from avtl.core.temporal import LightCycleFilter, TemporalConfig
from avtl.core.types import AudioChunk, LightState, VideoFrame
from avtl.pipeline.analyzers import AudioAnalyzer


@dataclass
class PipelineConfig:
    """Settings of one pipeline run.

    point_s: data point length (the audio frame, 250 ms as the paper).
    policy / stride: frame selection (:class:`avtl.core.sync.SelectionPolicy`).
    primary: the method whose answer is :attr:`Decision.state`.
    temporal / abstain / onset: switch the beyond-paper stages on or off (each is reported as its own method).
    max_video_lag_s: close a point without waiting for frames once the audio is this far ahead (live
    cameras that stall); ``None`` waits forever.
    keep_frames: attach the per-frame observations to each decision (for drawing boxes on every frame).
    """

    point_s: float = 0.25
    policy: str = "paper"
    stride: int | None = None
    primary: str = METHOD_FEATURE
    temporal: bool = True
    temporal_config: TemporalConfig = field(default_factory=TemporalConfig)
    abstain: bool = True
    abstain_rule: AbstainRule = field(default_factory=AbstainRule)
    onset: bool = True
    onset_config: OnsetConfig = field(default_factory=OnsetConfig)
    max_video_lag_s: float | None = 2.0
    keep_frames: bool = False

    def to_dict(self) -> dict:
        return {
            "point_s": self.point_s,
            "policy": SelectionPolicy(self.policy, self.stride).to_dict(),
            "primary": self.primary,
            "temporal": self.temporal_config.to_dict() if self.temporal else None,
            "abstain": self.abstain_rule.to_dict() if self.abstain else None,
            "onset": self.onset,
        }


class Pipeline:
    """Streaming audio-visual PTL state detection.

    Parameters
    ----------
    vision : a frame analyser (:class:`avtl.pipeline.analyzers.DetectorVision` or ``GroundTruthVision``),
        or ``None`` for audio only.
    audio_classifier : :class:`avtl.models.audio_classifier.AudioClassifier` or ``None``.
    fusion : :class:`avtl.pipeline.models.FusionClassifier` or ``None`` (feature-level methods unavailable).
    config : :class:`PipelineConfig`.
    fps : the source's nominal frame rate (``None``: estimated from the timestamps).
    has_video / has_audio : which streams the source carries (a missing one never gates a data point).
    """

    def __init__(
        self,
        vision=None,
        audio_classifier=None,
        fusion=None,
        config: PipelineConfig | None = None,
        fps: float | None = None,
        has_video: bool = True,
        has_audio: bool = True,
    ):
        self.vision = vision
        self.fusion = fusion
        self.config = config or PipelineConfig()
        self.audio = AudioAnalyzer(audio_classifier, fusion.mfcc_config if fusion is not None else None)
        self.sample_rate = self.audio.sample_rate
        self.fps = fps
        self.has_video = has_video and vision is not None
        self.has_audio = has_audio
        self.reset()

    # --- stream control -----------------------------------------------------------------------------------
    def reset(self, origin_s: float = 0.0) -> None:
        """Start a new stream (clears the temporal filter, the onset detector and all buffers)."""
        c = self.config
        self.assembler = DataPointAssembler(
            c.point_s,
            self.sample_rate,
            SelectionPolicy(c.policy, c.stride),
            fps=self.fps,
            origin_s=origin_s,
            has_video=self.has_video,
            has_audio=self.has_audio,
            max_video_lag_s=c.max_video_lag_s,
        )
        self._filters = {
            METHOD_FEATURE_TEMPORAL: LightCycleFilter(c.temporal_config),
            METHOD_DECISION_TEMPORAL: LightCycleFilter(c.temporal_config),
        }
        self._onset = OnsetDetector(c.onset_config) if c.onset else None
        self._onset_origin: float | None = None
        self._clock = GreenClock()

    def push(self, item: VideoFrame | AudioChunk) -> list[Decision]:
        """Feed one frame or audio chunk; returns the decisions of the data points it completed."""
        if isinstance(item, VideoFrame):
            if self.has_video:
                slot = self.assembler.frame_slot(item.time_s)
                if slot.selected:
                    self.assembler.add_frame(slot, item.time_s, self.vision.analyze(item))
        elif isinstance(item, AudioChunk):
            if self.has_audio:
                if item.sample_rate != self.sample_rate:
                    raise ValueError(
                        f"audio at {item.sample_rate} Hz; the models expect {self.sample_rate} Hz"
                    )
                self.assembler.add_audio(item)
        else:
            raise TypeError(f"pipeline accepts VideoFrame or AudioChunk, got {type(item).__name__}")
        return [self.decide(p) for p in self.assembler.pop_complete()]

    def finish(self) -> list[Decision]:
        """End of stream: decisions for the remaining data points."""
        return [self.decide(p) for p in self.assembler.finish()]

    def run(self, source: Iterable[VideoFrame | AudioChunk]) -> Iterator[Decision]:
        """Process a whole source in this thread, yielding decisions as they become available."""
        for item in source:
            yield from self.push(item)
        yield from self.finish()

    def run_overlapped(
        self, source: Iterable[VideoFrame | AudioChunk], workers: int = 1, prefetch: int = 32
    ) -> Iterator[Decision]:
        """Like :meth:`run`, with decoding in a background thread and frame analysis in ``workers`` threads.

        Items are still folded into data points in stream order, so the decisions are identical to
        :meth:`run`'s; only the waiting overlaps.
        """
        items: queue.Queue = queue.Queue(maxsize=prefetch)
        done = object()
        failure: list[BaseException] = []
        stop = threading.Event()

        def decode() -> None:
            try:
                for it in source:
                    while not stop.is_set():
                        try:
                            items.put(it, timeout=0.1)
                            break
                        except queue.Full:
                            continue
                    if stop.is_set():
                        return
            except BaseException as exc:  # re-raised in the consumer
                failure.append(exc)
            finally:
                while not stop.is_set():
                    try:
                        items.put(done, timeout=0.1)
                        break
                    except queue.Full:
                        continue

        reader = threading.Thread(target=decode, name="avtl-decode", daemon=True)
        reader.start()
        pending: deque = deque()
        max_pending = max(2, 4 * workers)
        try:
            with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="avtl-vision") as pool:
                while True:
                    it = items.get()
                    if it is done:
                        break
                    if isinstance(it, VideoFrame) and self.has_video:
                        # selection is decided now; the frame counts as arrived when it is settled in order
                        slot = self.assembler.frame_slot(it.time_s, register=False)
                        job = pool.submit(self.vision.analyze, it) if slot.selected else None
                        pending.append(("frame", slot, it.time_s, job))
                    else:
                        pending.append(("item", None, None, it))
                    while pending and (len(pending) > max_pending or _ready(pending[0])):
                        yield from self._settle(pending.popleft())
                while pending:
                    yield from self._settle(pending.popleft())
            if failure:
                raise failure[0]
            yield from self.finish()
        finally:
            stop.set()

    def _settle(self, entry) -> list[Decision]:
        kind, slot, t, payload = entry
        if kind == "frame":
            if payload is not None:
                self.assembler.add_frame(slot, t, payload.result())
            self.assembler.register_frame(slot)
            return [self.decide(p) for p in self.assembler.pop_complete()]
        if isinstance(payload, AudioChunk) and self.has_audio:
            if payload.sample_rate != self.sample_rate:
                raise ValueError(
                    f"audio at {payload.sample_rate} Hz; the models expect {self.sample_rate} Hz"
                )
            self.assembler.add_audio(payload)
            return [self.decide(p) for p in self.assembler.pop_complete()]
        return []

    # --- one data point -----------------------------------------------------------------------------------
    def decide(self, point: DataPoint) -> Decision:
        """All methods' answers for one completed data point (also advances the causal stages)."""
        c = self.config
        t_start = time.perf_counter()
        observations = [obs for _, obs in point.frames]
        vision = summarize_vision(observations)
        vision_seconds = float(sum(o.seconds for o in observations))

        has_audio = self.has_audio and point.audio_coverage > 0
        audio = self.audio.analyze(point.audio) if has_audio else None
        probs = audio.probabilities if audio is not None else None
        methods: dict[str, MethodResult] = {}
        scores: dict[str, tuple[float, float]] = {}

        methods[METHOD_VISION] = MethodResult(
            vision.state, vision.confidence if vision.state != LightState.UNAVAILABLE else 0.0
        )
        scores[METHOD_VISION] = (vision.p_red, vision.p_green)
        if probs is not None:
            methods[METHOD_AUDIO] = MethodResult(audio.state, audio.confidence)
            scores[METHOD_AUDIO] = probs
        else:
            methods[METHOD_AUDIO] = MethodResult(LightState.UNAVAILABLE, 0.0)

        t_fusion = time.perf_counter()
        feature_probs = None
        if self.fusion is not None and audio is not None and audio.fusion_mfcc is not None:
            feature_probs = self.fusion.predict_proba(feature_vector(vision, audio.fusion_mfcc)[None, :])[0]
            state, conf = state_from_probabilities(feature_probs)
            methods[METHOD_FEATURE] = MethodResult(state, conf)
            scores[METHOD_FEATURE] = (float(feature_probs[0]), float(feature_probs[1]))
        else:
            methods[METHOD_FEATURE] = MethodResult(LightState.UNAVAILABLE, 0.0)
        d_state, d_conf, d_scores = decision_level(probs, vision.state, vision.confidence)
        methods[METHOD_DECISION] = MethodResult(d_state, d_conf)
        scores[METHOD_DECISION] = (float(d_scores[0]), float(d_scores[1]))
        fusion_seconds = time.perf_counter() - t_fusion

        # beyond the paper
        t_extra = time.perf_counter()
        alerts: list[float] = []
        if self._onset is not None and self.has_audio:
            # the detector sees every point's audio once, in order; its clock starts at the first point
            if self._onset_origin is None:
                self._onset_origin = point.start_s
            alerts = [self._onset_origin + t for t in self._onset.push(point.audio)]
        alert_here = bool(alerts)
        if c.temporal:
            for name, source, src_scores in (
                (METHOD_FEATURE_TEMPORAL, METHOD_FEATURE, scores.get(METHOD_FEATURE)),
                (METHOD_DECISION_TEMPORAL, METHOD_DECISION, scores.get(METHOD_DECISION)),
            ):
                ev = None
                if methods[source].state != LightState.UNAVAILABLE and src_scores is not None:
                    ev = src_scores
                state, conf = self._filters[name].update(ev, alert=alert_here)
                methods[name] = MethodResult(state, conf)
        if c.abstain:
            audio_state = audio.state if audio is not None else LightState.UNAVAILABLE
            audio_conf = audio.confidence if audio is not None else 0.0
            for name, source in (
                (METHOD_FEATURE_ABSTAIN, METHOD_FEATURE),
                (METHOD_DECISION_ABSTAIN, METHOD_DECISION),
            ):
                state, conf = c.abstain_rule.apply(
                    methods[source].state,
                    methods[source].confidence,
                    vision.state,
                    vision.confidence,
                    audio_state,
                    audio_conf,
                )
                methods[name] = MethodResult(state, conf)

        primary = methods.get(c.primary, MethodResult(LightState.UNAVAILABLE, 0.0))
        green_for, green_source = self._clock.update(str(primary.state), point.start_s, point.end_s, alerts)
        extra_seconds = time.perf_counter() - t_extra

        timings = {
            "vision": vision_seconds,
            "audio_mfcc": audio.seconds_mfcc if audio is not None else 0.0,
            "audio_classifier": audio.seconds_classifier if audio is not None else 0.0,
            "fusion": fusion_seconds,
            "extra": extra_seconds,
        }
        timings["total"] = vision_seconds + (time.perf_counter() - t_start)
        return Decision(
            start_s=point.start_s,
            end_s=point.end_s,
            state=primary.state,
            confidence=primary.confidence,
            primary=c.primary,
            vision_state=vision.state,
            vision_confidence=vision.confidence,
            p_red=vision.p_red,
            p_green=vision.p_green,
            audio_state=audio.state if audio is not None else LightState.UNAVAILABLE,
            audio_probabilities=probs,
            methods=methods,
            fused_scores=scores,
            best_box=vision.best_box,
            best_box_confidence=vision.best_box_confidence,
            n_frames=point.n_frames,
            n_selected=vision.n_selected,
            n_detected=vision.n_detected,
            audio_coverage=point.audio_coverage,
            onset_detected=alert_here,
            onset_time_s=alerts[-1] if alerts else None,
            green_for_s=green_for,
            green_since_source=green_source,
            timings=timings,
            index=point.index,
            frames=observations if c.keep_frames else [],
        )


def _ready(entry) -> bool:
    kind, _, _, payload = entry
    return kind != "frame" or payload is None or payload.done()


def decisions_equal(a: list[Decision], b: list[Decision]) -> bool:
    """Same data points with the same answers (timings ignored)."""
    if len(a) != len(b):
        return False
    for x, y in zip(a, b, strict=True):
        dx, dy = x.to_dict(), y.to_dict()
        for d in (dx, dy):
            for k in [k for k in d if k.startswith("time_")]:
                d.pop(k)
        if dx != dy:
            return False
    return True
