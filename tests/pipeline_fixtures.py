"""Shared, session-scoped fixtures for the pipeline tests: a small labelled clip, an audio model and a fusion
model trained by ``avtl.train.fusion`` on a tiny synthetic image set (ground-truth boxes) and handheld audio.

All generated once per session in a temporary folder (about half a minute on two cores)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest


@dataclass
class PipelineAssets:
    root: Path
    clip: Path
    clip_labels: Path
    clip_boxes: Path
    audio_model: Path
    fusion_model: Path


def _train_audio_model(audio_dir: Path, out: Path, seed: int = 0) -> Path:
    from sklearn.ensemble import RandomForestClassifier

    from avtl.core.mfcc import MfccConfig, mfcc_features_batch
    from avtl.media import read_audio
    from avtl.models.manifest import Manifest, write_manifest
    from avtl.train.audio import export_onnx

    cfg = MfccConfig()
    X, y = [], []
    for label, name in enumerate(("red", "green")):
        x = read_audio(audio_dir / f"{name}.wav", sample_rate=16000)
        n = len(x) // 4000
        X.append(mfcc_features_batch(x[: n * 4000].reshape(n, 4000), cfg))
        y.append(np.full(n, label))
    forest = RandomForestClassifier(n_estimators=30, max_depth=12, random_state=seed, n_jobs=1)
    forest.fit(np.concatenate(X), np.concatenate(y))
    export_onnx(forest, cfg.n_features, out)
    write_manifest(
        out,
        Manifest(
            name=out.stem,
            kind="audio",
            classes=["red", "green"],
            onnx=out.name,
            input={"features": cfg.n_features},
            feature_config={**cfg.to_dict(), "frame_s": 0.25},
        ),
    )
    return out


@pytest.fixture(scope="session")
def pipeline_assets(tmp_path_factory) -> PipelineAssets:
    from avtl.synth.audio import generate_handheld
    from avtl.synth.images import ImageSetOptions, generate_images
    from avtl.synth.video import generate_video
    from avtl.train.fusion import train_fusion_model

    root = tmp_path_factory.mktemp("pipeline")
    generate_handheld(root / "audio", 40, 0)
    generate_images(root / "images", ImageSetOptions(n=60, seed=0, width=320, height=180))
    audio_model = _train_audio_model(root / "audio", root / "audio-rf.onnx")
    fusion = train_fusion_model(
        root / "images",
        root / "audio",
        root / "fusion-rf.onnx",
        seed=0,
        detector="gt",
        n_estimators=20,
        max_depth=10,
        n_jobs=1,
    )
    clip = generate_video(
        root / "clips" / "clip.mp4", "stationary", 6.0, 2, width=480, height=270, housing_px=120
    )
    return PipelineAssets(
        root, clip.video_path, clip.labels_path, clip.boxes_path, audio_model, fusion.onnx_path
    )
