"""Building a pipeline from model names and running it over a media file.

Everything here is run-time only (ONNX Runtime, PyAV): no torch, no scikit-learn unpickling.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from avtl.core.constants import (
    DEFAULT_DETECTOR_BACKEND,
    DEFAULT_DETECTOR_CONF,
    DEFAULT_MIN_PIXELS,
    DEFAULT_NMS_IOU,
)
from avtl.core.decision import Decision
from avtl.models.registry import DEFAULT_AUDIO, DEFAULT_DETECTOR, DEFAULT_FUSION
from avtl.pipeline.stream import Pipeline, PipelineConfig

log = logging.getLogger(__name__)


@dataclass
class Models:
    """The run-time models, loaded once and shared by every pipeline built from them."""

    detector: object | None
    audio: object | None
    fusion: object | None
    hsv: object
    names: dict

    @classmethod
    def load(
        cls,
        detector: str | None = DEFAULT_DETECTOR,
        audio: str | None = DEFAULT_AUDIO,
        fusion: str | None = DEFAULT_FUSION,
        detector_conf: float = DEFAULT_DETECTOR_CONF,
        detector_backend: str = DEFAULT_DETECTOR_BACKEND,
        hsv_profile: str | None = None,
        threads: int | None = None,
        nms_iou: float = DEFAULT_NMS_IOU,
        min_pixels: int = DEFAULT_MIN_PIXELS,
    ) -> Models:
        """Load by shipped name or path; ``None`` (or ``"none"``) leaves a model out. ``detector="gt"``
        means ground-truth boxes (resolved per video by :func:`make_pipeline`). ``hsv_profile``: a shipped
        profile name or a JSON/YAML file, read by :func:`avtl.models.colour_profile.load_profile` (the one
        loader every command uses)."""
        from avtl.core.hsv import HSVStateClassifier
        from avtl.models.colour_profile import load_profile

        det = aud = fus = None
        if detector not in (None, "none", "gt"):
            from avtl.models.detector import OnnxDetector

            det = OnnxDetector.load(
                detector, conf=detector_conf, iou=nms_iou, backend=detector_backend, threads=threads
            )
        if audio not in (None, "none"):
            from avtl.models.audio_classifier import AudioClassifier

            aud = AudioClassifier.load(audio)
        if fusion not in (None, "none"):
            from avtl.pipeline.models import FusionClassifier

            fus = FusionClassifier.load(fusion)
        profile = load_profile(hsv_profile) if hsv_profile else None
        hsv = (
            HSVStateClassifier(profile, min_pixels)
            if profile is not None
            else HSVStateClassifier(min_pixels=min_pixels)
        )
        names = {"detector": detector, "audio": audio, "fusion": fusion, "hsv_profile": hsv_profile}
        if det is not None:
            names["detector_backend"] = det.backend  # what "auto" chose on this machine
        return cls(det, aud, fus, hsv, names)

    @classmethod
    def from_config(cls, config: PipelineConfig, threads: int | None = None) -> Models:
        """The models a :class:`PipelineConfig` names (``models.*``, ``detector.*``, ``hsv.*``)."""
        return cls.load(**model_kwargs(config, threads))


def model_kwargs(config: PipelineConfig, threads: int | None = None) -> dict:
    """The keyword arguments of :meth:`Models.load` for ``config`` (picklable, for worker processes)."""
    return {
        "detector": config.detector,
        "audio": config.audio_model,
        "fusion": config.fusion_model,
        "detector_conf": config.detector_conf,
        "detector_backend": config.backend,
        "hsv_profile": config.profile,
        "threads": threads,
        "nms_iou": config.nms_iou,
        "min_pixels": config.min_pixels,
    }


def make_pipeline(
    models: Models,
    config: PipelineConfig | None = None,
    fps: float | None = None,
    has_video: bool = True,
    has_audio: bool = True,
    boxes=None,
    vision_mode: str = "full",
) -> Pipeline:
    """A fresh pipeline (own filters and buffers) over shared models. ``boxes``: ground-truth boxes for
    ``detector="gt"``. ``vision_mode``: ``full`` (detector on every analysed frame) or ``tracked``
    (:class:`avtl.pipeline.tracked.TrackedVision`)."""
    from avtl.pipeline.analyzers import DetectorVision, GroundTruthVision

    vision = None
    if models.detector is not None and vision_mode == "tracked":
        from avtl.pipeline.tracked import tracked_vision

        vision = tracked_vision(models.detector, models.hsv)
    elif models.detector is not None:
        vision = DetectorVision(models.detector, models.hsv)
    elif models.names.get("detector") == "gt":
        if boxes is None:
            raise ValueError("detector 'gt' needs ground-truth boxes (NAME.boxes.csv beside the video)")
        vision = GroundTruthVision(boxes, models.hsv)
    return Pipeline(
        vision, models.audio, models.fusion, config, fps=fps, has_video=has_video, has_audio=has_audio
    )


def run_file(
    path: str | Path,
    models: Models,
    config: PipelineConfig | None = None,
    overlapped: bool = True,
    workers: int = 1,
    boxes=None,
    on_decision: Callable[[Decision], None] | None = None,
    vision_mode: str = "full",
) -> list[Decision]:
    """Stream a media file through a new pipeline; returns every decision in order."""
    from avtl.media import iter_media, probe

    info = probe(path)
    pipeline = make_pipeline(
        models,
        config,
        fps=info.fps if info.has_video else None,
        has_video=info.has_video,
        has_audio=info.has_audio,
        boxes=boxes,
        vision_mode=vision_mode,
    )
    source = iter_media(path, sample_rate=pipeline.sample_rate)
    stream = pipeline.run_overlapped(source, workers=workers) if overlapped else pipeline.run(source)
    out = []
    for decision in stream:
        out.append(decision)
        if on_decision is not None:
            on_decision(decision)
    return out
