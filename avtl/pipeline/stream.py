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

import math
import queue
import threading
import time
from collections import deque
from collections.abc import Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path

from avtl.core.constants import (
    DEFAULT_AUDIO_MODEL,
    DEFAULT_COLOUR_PROFILE,
    DEFAULT_DETECTOR,
    DEFAULT_DETECTOR_BACKEND,
    DEFAULT_DETECTOR_CONF,
    DEFAULT_FUSION_MODEL,
    DEFAULT_MIN_PIXELS,
    DEFAULT_NMS_IOU,
    DEFAULT_POINT_S,
    DETECTOR_BACKENDS,
)
from avtl.core.decision import (
    DEFAULT_PRIMARY,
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
from avtl.core.flashing import FlashingConfig, FlashingDetector
from avtl.core.fusion import (
    AbstainRule,
    decision_level,
    feature_vector,
    state_from_probabilities,
    summarize_vision,
)
from avtl.core.onset import GreenClock, OnsetConfig, OnsetDetector
from avtl.core.sync import POLICIES, DataPoint, DataPointAssembler, SelectionPolicy
from avtl.core.temporal import LightCycleFilter, TemporalConfig
from avtl.core.types import AudioChunk, LightState, VideoFrame
from avtl.pipeline.analyzers import AudioAnalyzer

PRIMARY_METHODS = (
    METHOD_FEATURE,
    METHOD_DECISION,
    METHOD_VISION,
    METHOD_AUDIO,
    METHOD_FEATURE_TEMPORAL,
    METHOD_DECISION_TEMPORAL,
    METHOD_FEATURE_ABSTAIN,
    METHOD_DECISION_ABSTAIN,
)


@dataclass
class PipelineConfig:
    """Every setting of one pipeline run: what ``pipeline.yaml`` holds (``--config``; docs/config.md).

    point_s: data point length (the audio frame, 250 ms as the paper).
    policy / stride: frame selection (:class:`avtl.core.sync.SelectionPolicy`).
    primary: the method whose answer is :attr:`Decision.state` (default: decision-level + temporal filter,
    the best on the benchmark). Switching off the stage a primary needs (``temporal.enabled: false`` with
    the default ``decision+temporal``) moves the primary to the method under it (``decision``) when the same
    change does not name a primary; a primary naming a switched-off stage explicitly is refused.
    temporal / abstain / onset / flashing: switch the beyond-paper stages on or off (the temporal filter and
    the abstain rule are reported as their own methods, onset and flashing as fields of the decision; a
    point where the flashing stage sees the clearance phase gets ``state`` ``flashing``);
    temporal_config / abstain_rule / onset_config / flashing_config hold their thresholds.
    max_video_lag_s: close a point without waiting for frames once the audio is this far ahead (live
    cameras that stall); ``None`` waits forever.
    detector / audio_model / fusion_model: model names or paths (``None`` leaves a model out; detector
    ``"gt"``: ground-truth boxes); backend: the detector's runtime; detector_conf / nms_iou: its thresholds.
    profile / min_pixels: the HSV step's colour profile (shipped name or file) and its pixel floor.
    keep_frames: attach the per-frame observations to each decision (for drawing boxes on every frame); a
    property of the caller, not of the file.

    The file form is nested (``temporal.p_switch``); :meth:`from_dict` refuses unknown keys and bad values
    with one ``ValueError`` line naming the source and the dotted key.
    """

    point_s: float = DEFAULT_POINT_S
    policy: str = "paper"
    stride: int | None = None
    primary: str = DEFAULT_PRIMARY
    temporal: bool = True
    temporal_config: TemporalConfig = field(default_factory=TemporalConfig)
    abstain: bool = True
    abstain_rule: AbstainRule = field(default_factory=AbstainRule)
    onset: bool = True
    onset_config: OnsetConfig = field(default_factory=OnsetConfig)
    flashing: bool = True
    flashing_config: FlashingConfig = field(default_factory=FlashingConfig)
    max_video_lag_s: float | None = 2.0
    keep_frames: bool = False
    detector: str | None = DEFAULT_DETECTOR
    audio_model: str | None = DEFAULT_AUDIO_MODEL
    fusion_model: str | None = DEFAULT_FUSION_MODEL
    backend: str = DEFAULT_DETECTOR_BACKEND
    detector_conf: float = DEFAULT_DETECTOR_CONF
    nms_iou: float = DEFAULT_NMS_IOU
    profile: str = DEFAULT_COLOUR_PROFILE
    min_pixels: int = DEFAULT_MIN_PIXELS

    def __post_init__(self) -> None:
        # the default primary needs the temporal filter: without it the default answer is decision-level
        stage = _stage_of(self.primary)
        if self.primary == DEFAULT_PRIMARY and stage is not None and getattr(self, stage) is False:
            self.primary = self.primary.split("+")[0]

    # --- file form ----------------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """The nested file form (every key, so a printed config is complete)."""
        return {
            "point_s": self.point_s,
            "primary": self.primary,
            "max_video_lag_s": self.max_video_lag_s,
            "frames": {"policy": self.policy, "stride": self.stride},
            "models": {
                "detector": self.detector,
                "audio": self.audio_model,
                "fusion": self.fusion_model,
                "backend": self.backend,
            },
            "detector": {"conf": self.detector_conf, "nms_iou": self.nms_iou},
            "hsv": {"profile": self.profile, "min_pixels": self.min_pixels},
            "temporal": {"enabled": self.temporal, **self.temporal_config.to_dict()},
            "abstain": {"enabled": self.abstain, **self.abstain_rule.to_dict()},
            "onset": {"enabled": self.onset, **self.onset_config.to_dict()},
            "flashing": {"enabled": self.flashing, **self.flashing_config.to_dict()},
        }

    @classmethod
    def from_dict(cls, data: dict, source: str = "pipeline config") -> PipelineConfig:
        """A config from the nested form; keys left out keep their defaults."""
        return cls().updated(flatten(data, source), source)

    @classmethod
    def from_yaml(cls, path: str | Path) -> PipelineConfig:
        """Read ``pipeline.yaml``; errors name the file (and the dotted key)."""
        import yaml

        p = Path(path)
        if not p.is_file():
            raise FileNotFoundError(
                f"{p}: no such pipeline config file" if not p.exists() else f"{p}: not a file"
            )
        try:
            data = yaml.safe_load(p.read_text(encoding="utf-8"))
        except UnicodeDecodeError as exc:
            raise ValueError(f"{p}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
        except yaml.YAMLError as exc:
            where = getattr(exc, "problem_mark", None)
            at = f":{where.line + 1}" if where is not None else ""
            raise ValueError(f"{p}{at}: not valid YAML ({getattr(exc, 'problem', None) or exc})") from None
        if data is None:
            data = {}
        return cls.from_dict(data, str(p))

    def to_yaml(self, path: str | Path | None = None) -> str:
        """The YAML text (and write it to ``path`` when given)."""
        import yaml

        text = yaml.safe_dump(self.to_dict(), sort_keys=False)
        if path is not None:
            Path(path).write_text(text)
        return text

    def updated(self, changes: dict, source: str = "command line") -> PipelineConfig:
        """A copy with ``{"dotted.key": value}`` changes applied, each validated (see :data:`CONFIG_KEYS`)."""
        values = {key: get(self) for key, (get, _set, _check) in CONFIG_KEYS.items()}
        for key, value in changes.items():
            if key not in CONFIG_KEYS:
                raise ValueError(f"{source}: unknown key {key!r} (known: {', '.join(CONFIG_KEYS)})")
            values[key] = CONFIG_KEYS[key][2](value, f"{source}: {key}")
        if "primary" not in changes:
            # switching off the stage the (unnamed) primary needs moves it to the method under that stage
            stage = _stage_of(values["primary"])
            if stage is not None and values[f"{stage}.enabled"] is False:
                values["primary"] = values["primary"].split("+")[0]
        cfg = replace(self)
        for key, value in values.items():
            CONFIG_KEYS[key][1](cfg, value)
        cfg.validate(source)
        return cfg

    def validate(self, source: str = "pipeline config") -> PipelineConfig:
        """Check every value and the rules between them; returns ``self``."""
        for key, (get, _set, check) in CONFIG_KEYS.items():
            check(get(self), f"{source}: {key}")
        if self.onset_config.tone_hi_hz <= self.onset_config.tone_lo_hz:
            raise ValueError(f"{source}: onset.tone_hi_hz: must be above onset.tone_lo_hz")
        if self.onset_config.hop > self.onset_config.frame_length:
            raise ValueError(f"{source}: onset.hop: must be at most onset.frame_length")
        self.flashing_config.check(f"{source}: flashing")
        stage = _stage_of(self.primary)
        if stage is not None and not getattr(self, stage):
            raise ValueError(
                f"{source}: primary: {self.primary} needs the {stage} stage, which is switched off "
                f"({stage}.enabled: false); choose --primary {self.primary.split('+')[0]} or switch it on"
            )
        return self


def _stage_of(method: str) -> str | None:
    """The beyond-paper stage a method needs (``decision+temporal`` -> ``temporal``), None for the paper's."""
    stage = method.partition("+")[2]
    return stage or None


# --- the keys of pipeline.yaml: dotted key -> (getter, setter, checker) -----------------------------------


def _number(lo=None, hi=None, *, lo_open=False, hi_open=False, integer=False, optional=False):
    noun = "an integer" if integer else "a number"
    if lo is not None and hi is not None:
        text = f"{noun} in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    elif lo is not None:
        text = f"{noun} {'>' if lo_open else '>='} {lo:g}"
    else:
        text = f"a finite {'integer' if integer else 'number'}"
    if optional:
        text += " or null"

    def check(value, where):
        if value is None and optional:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{where}: must be {text}, got {value!r}")
        if integer and not float(value).is_integer():
            raise ValueError(f"{where}: must be {text}, got {value!r}")
        v = int(value) if integer else float(value)
        if not math.isfinite(v):
            raise ValueError(f"{where}: must be {text}, got {value!r}")
        if lo is not None and (v < lo or (lo_open and v == lo)):
            raise ValueError(f"{where}: must be {text}, got {value!r}")
        if hi is not None and (v > hi or (hi_open and v == hi)):
            raise ValueError(f"{where}: must be {text}, got {value!r}")
        return v

    return check


def _boolean(value, where):
    if not isinstance(value, bool):
        raise ValueError(f"{where}: must be true or false, got {value!r}")
    return value


def _choice(options):
    def check(value, where):
        if value not in options:
            raise ValueError(f"{where}: must be one of {', '.join(options)}, got {value!r}")
        return value

    return check


def _name(optional: bool):
    def check(value, where):
        if value is None and optional:
            return None
        if not isinstance(value, str) or not value.strip():
            what = "a model name or path, or null" if optional else "a name or a file path"
            raise ValueError(f"{where}: must be {what}, got {value!r}")
        if optional and value.strip().lower() == "none":
            return None
        return value

    return check


def _attr(name, check):
    return (lambda c: getattr(c, name), lambda c, v: setattr(c, name, v), check)


def _sub(owner, name, check):
    # The stage configs are frozen dataclasses: replace them whole.
    def get(c):
        return getattr(getattr(c, owner), name)

    def put(c, v):
        setattr(c, owner, replace(getattr(c, owner), **{name: v}))

    return (get, put, check)


_POS = _number(0, lo_open=True)
_UNIT = _number(0, 1)

CONFIG_KEYS: dict = {
    "point_s": _attr("point_s", _number(0, 60, lo_open=True)),
    "primary": _attr("primary", _choice(PRIMARY_METHODS)),
    "max_video_lag_s": _attr("max_video_lag_s", _number(0, lo_open=True, optional=True)),
    "frames.policy": _attr("policy", _choice(POLICIES)),
    "frames.stride": _attr("stride", _number(1, integer=True, optional=True)),
    "models.detector": _attr("detector", _name(True)),
    "models.audio": _attr("audio_model", _name(True)),
    "models.fusion": _attr("fusion_model", _name(True)),
    "models.backend": _attr("backend", _choice(DETECTOR_BACKENDS)),
    "detector.conf": _attr("detector_conf", _UNIT),
    "detector.nms_iou": _attr("nms_iou", _UNIT),
    "hsv.profile": _attr("profile", _name(False)),
    "hsv.min_pixels": _attr("min_pixels", _number(1, integer=True)),
    "temporal.enabled": _attr("temporal", _boolean),
    "temporal.p_switch": _sub("temporal_config", "p_switch", _number(0, 0.5, lo_open=True, hi_open=True)),
    "temporal.p_switch_on_alert": _sub("temporal_config", "p_switch_on_alert", _UNIT),
    "temporal.floor": _sub("temporal_config", "floor", _number(0, 0.5, hi_open=True)),
    "abstain.enabled": _attr("abstain", _boolean),
    "abstain.vision_min": _sub("abstain_rule", "vision_min", _UNIT),
    "abstain.audio_min": _sub("abstain_rule", "audio_min", _UNIT),
    "onset.enabled": _attr("onset", _boolean),
    "onset.sample_rate": _sub("onset_config", "sample_rate", _number(1000, integer=True)),
    "onset.floor_hz": _sub("onset_config", "floor_hz", _number(0)),
    "onset.frame_length": _sub("onset_config", "frame_length", _number(16, integer=True)),
    "onset.hop": _sub("onset_config", "hop", _number(1, integer=True)),
    "onset.high_hz": _sub("onset_config", "high_hz", _POS),
    "onset.tone_lo_hz": _sub("onset_config", "tone_lo_hz", _POS),
    "onset.tone_hi_hz": _sub("onset_config", "tone_hi_hz", _POS),
    "onset.burst_db": _sub("onset_config", "burst_db", _number()),
    "onset.high_ratio": _sub("onset_config", "high_ratio", _UNIT),
    "onset.tone_db": _sub("onset_config", "tone_db", _number()),
    "onset.tone_ratio": _sub("onset_config", "tone_ratio", _UNIT),
    "onset.min_tone_s": _sub("onset_config", "min_tone_s", _number(0)),
    "onset.max_tone_gap": _sub("onset_config", "max_tone_gap", _number(0, integer=True)),
    "onset.decay_s": _sub("onset_config", "decay_s", _POS),
    "onset.background_s": _sub("onset_config", "background_s", _POS),
    "onset.refractory_s": _sub("onset_config", "refractory_s", _number(0)),
    "flashing.enabled": _attr("flashing", _boolean),
    "flashing.min_hz": _sub("flashing_config", "min_hz", _POS),
    "flashing.max_hz": _sub("flashing_config", "max_hz", _POS),
    "flashing.tolerance_s": _sub("flashing_config", "tolerance_s", _number(0, 1)),
    "flashing.min_run_samples": _sub("flashing_config", "min_run_samples", _number(1, integer=True)),
    "flashing.lit_min_percent": _sub("flashing_config", "lit_min_percent", _number(0, 100, lo_open=True)),
    "flashing.missing_box_is_dark": _sub("flashing_config", "missing_box_is_dark", _boolean),
    "flashing.max_gap_s": _sub("flashing_config", "max_gap_s", _number(0, 10, lo_open=True)),
    "flashing.max_half_ratio": _sub("flashing_config", "max_half_ratio", _number(1)),
    "flashing.window_s": _sub("flashing_config", "window_s", _number(0, 60, lo_open=True)),
    "flashing.flashes_without_order": _sub(
        "flashing_config", "flashes_without_order", _number(1, integer=True)
    ),
    "flashing.order_window_s": _sub("flashing_config", "order_window_s", _number(0)),
    "flashing.audio_min": _sub("flashing_config", "audio_min", _number(0.5, 1)),
    "flashing.audio_walk_points": _sub("flashing_config", "audio_walk_points", _number(1, integer=True)),
    "flashing.audio_pips_points": _sub("flashing_config", "audio_pips_points", _number(1, integer=True)),
    "flashing.audio_clearance_s": _sub("flashing_config", "audio_clearance_s", _number(0)),
}


def flatten(data, source: str = "pipeline config", prefix: str = "") -> dict:
    """``{"temporal": {"p_switch": 0.1}}`` -> ``{"temporal.p_switch": 0.1}``; sections must be mappings."""
    if not isinstance(data, dict):
        where = f"{source}: {prefix[:-1]}" if prefix else source
        raise ValueError(f"{where}: must be a mapping of keys to values, got {type(data).__name__}")
    flat = {}
    sections = {k.split(".")[0] for k in CONFIG_KEYS if "." in k}
    for key, value in data.items():
        dotted = f"{prefix}{key}"
        if not isinstance(key, str):
            raise ValueError(f"{source}: key {key!r} is not a name")
        if dotted in sections and not prefix:
            if not isinstance(value, dict):
                raise ValueError(f"{source}: {dotted}: must be a section (mapping), got {value!r}")
            flat.update(flatten(value, source, dotted + "."))
        elif dotted in CONFIG_KEYS:
            flat[dotted] = value
        else:
            raise ValueError(f"{source}: unknown key {dotted!r} (docs/config.md lists every key)")
    return flat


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
        self.config = (config or PipelineConfig()).validate("pipeline config")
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
        self._flashing = FlashingDetector(c.flashing_config) if c.flashing else None
        self._onset_origin: float | None = None
        self._clock = GreenClock()

    def push(self, item: VideoFrame | AudioChunk) -> list[Decision]:
        """Feed one frame or audio chunk; returns the decisions of the data points it completed."""
        if isinstance(item, VideoFrame):
            if self.has_video:
                slot = self.assembler.frame_slot(item.time_s)
                if slot.selected:
                    # This frame may close the previous point: decide that one first, so its decision
                    # does not wait for this frame's detector (decision latency; same decisions).
                    ready = [self.decide(p) for p in self.assembler.pop_complete()]
                    self.assembler.add_frame(slot, item.time_s, self.vision.analyze(item))
                    return ready + [self.decide(p) for p in self.assembler.pop_complete()]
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
        state, confidence = primary.state, primary.confidence
        flash = None
        if self._flashing is not None:
            flash = self._flashing.update(point.start_s, point.end_s, observations, probs)
            if flash.flashing:
                state, confidence = LightState.FLASHING, flash.confidence
        # the clearance ends the walk: the green clock restarts as on red
        clock_state = LightState.RED if state == LightState.FLASHING else state
        green_for, green_source = self._clock.update(str(clock_state), point.start_s, point.end_s, alerts)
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
            state=state,
            confidence=confidence,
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
            flashing=bool(flash is not None and flash.flashing),
            flashing_confidence=flash.confidence if flash is not None else 0.0,
            flashing_cue=flash.cue if flash is not None else None,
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
