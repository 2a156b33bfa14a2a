"""Training entry points: ``train_detector``, ``train_audio``, ``train_fusion``.

Each writes its outputs complete or absent (:mod:`avtl.app.outputs`) and returns the trainer's typed result
with the final paths. torch / Ultralytics / scikit-learn are imported inside the functions, so importing this
module costs nothing at run time.

- ``train_audio`` and ``train_fusion`` write exactly one model, ``--out MODEL.onnx`` (+ ``MODEL.json``
  beside it); ``out`` is required (no default that could overwrite a shipped model) and an existing model is
  replaced only with ``overwrite``. ``train_fusion`` never writes inside the shipped models folder
  (:func:`avtl.models.registry.models_dir`).
- ``train_detector`` writes a folder (ONNX, manifest, ``.pt`` weights, ``results/``).

Recipes (``recipe=``): ``shipped`` (default) reproduces the shipped models (docs/model-card-audio.md,
docs/fusion.md: 24 MFCC, mean and standard deviation over the frame's windows = 48 audio features);
``paper`` uses the paper's 24 MFCC means. An explicit ``summary`` overrides the recipe's.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from avtl.app.outputs import OutputError, OutputFolder, StagedModel, check_not_inside

log = logging.getLogger(__name__)

#: Named training recipes: the MFCC summary of the audio features.
RECIPES: dict[str, dict] = {
    "shipped": {"summary": "mean+std", "n_mfcc": 24, "deltas": 0, "frame_ms": 250.0},
    "paper": {"summary": "mean", "n_mfcc": 24, "deltas": 0, "frame_ms": 250.0},
}


def recipe_summary(recipe: str, summary: str | None) -> str:
    if recipe not in RECIPES:
        raise ValueError(f"unknown recipe {recipe!r}; choose from {', '.join(RECIPES)}")
    return summary or RECIPES[recipe]["summary"]


def check_model_out(
    out: str | os.PathLike | None, overwrite: bool = False, outside_shipped: bool = True
) -> StagedModel:
    """``--out MODEL.onnx`` for a trainer: required, not existing unless ``overwrite`` and, with
    ``outside_shipped``, not in the shipped models folder (nor ``AVTL_MODELS_DIR``)."""
    from avtl.models.registry import models_dir, shipped_models_dir

    if out is None:
        raise OutputError("--out is required: name the new MODEL.onnx (outside the shipped models folder)")
    staged = StagedModel(out, overwrite=overwrite)
    if outside_shipped:
        check_not_inside(staged.final, shipped_models_dir(), "the shipped models folder")
        check_not_inside(staged.final, models_dir(), "the models folder (AVTL_MODELS_DIR)")
    return staged


def train_fusion(
    images: str | os.PathLike,
    audio: str | os.PathLike,
    out: str | os.PathLike | None,
    *,
    recipe: str = "shipped",
    summary: str | None = None,
    n_mfcc: int = 24,
    detector: str = "ptl-detector-single",
    detector_conf: float | None = None,
    trees: int = 100,
    max_depth: int | None = 20,
    min_samples_leaf: int = 2,
    pairs_per_window: int = 2,
    partial_fraction: float = 0.25,
    max_images: int | None = None,
    max_audio_seconds: float | None = None,
    jobs: int = 2,
    seed: int = 0,
    overwrite: bool = False,
    progress: Callable | None = None,
    command: str | None = None,
):
    """Train the feature-level fusion forest into ``out`` (MODEL.onnx + MODEL.json); returns
    :class:`avtl.train.fusion.FusionTrainResult` with the final paths."""
    from avtl.core.constants import DEFAULT_DETECTOR_CONF
    from avtl.core.mfcc import MfccConfig

    staged = check_model_out(out, overwrite)
    for what, p in (("--images", images), ("--audio", audio)):
        if not Path(p).exists():
            raise FileNotFoundError(f"{what} {p}: no such file or folder")
    mfcc = MfccConfig(n_mfcc=n_mfcc, summary=recipe_summary(recipe, summary))
    from avtl.train.fusion import train_fusion_model

    with staged:
        result = train_fusion_model(
            images,
            audio,
            staged.path,
            seed=seed,
            detector=detector,
            detector_conf=DEFAULT_DETECTOR_CONF if detector_conf is None else detector_conf,
            n_estimators=trees,
            max_depth=max_depth,
            min_samples_leaf=min_samples_leaf,
            pairs_per_window=pairs_per_window,
            partial_fraction=partial_fraction,
            max_images=max_images,
            max_audio_seconds=max_audio_seconds,
            mfcc=mfcc,
            n_jobs=jobs,
            progress=progress,
            command=command,
        )
    return replace(
        result,
        onnx_path=staged.relocate(result.onnx_path),
        manifest_path=staged.relocate(result.manifest_path),
    )


def train_audio(
    out: str | os.PathLike | None,
    *,
    red: str | os.PathLike | None = None,
    green: str | os.PathLike | None = None,
    data: str | os.PathLike | None = None,
    recipe: str = "shipped",
    summary: str | None = None,
    classifier: str = "rf",
    frame_ms: float = 250.0,
    n_mfcc: int = 24,
    deltas: int = 0,
    include_c0: bool = False,
    n_mels: int = 40,
    sample_rate: int = 16000,
    max_seconds: float | None = None,
    trees: int = 100,
    max_depth: int | None = 16,
    min_samples_leaf: int = 2,
    neighbors: int = 5,
    jobs: int = 2,
    split: str = "blocks",
    test_fraction: float = 0.3,
    blocks: int = 10,
    guard_s: float = 1.0,
    seed: int = 0,
    overwrite: bool = False,
    progress=None,
    command: str | None = None,
    augment: int = 0,
    augment_snr: tuple[float, float] = (-10.0, 10.0),
    test_data: str | os.PathLike | None = None,
):
    """Train the MFCC audio classifier into ``out`` (MODEL.onnx + MODEL.json); returns
    :class:`avtl.train.audio.TrainResult` with the final paths. ``progress``: an open bar. ``augment``: that
    many augmented copies per training frame (:mod:`avtl.train.augment`, noise at ``augment_snr`` dB);
    ``test_data``: another folder to evaluate on (per SNR bucket with its segments.csv)."""
    from avtl.core.mfcc import MfccConfig
    from avtl.train.audio import load_recordings, read_crossing_groups, train_audio_model

    # The audio models are retrained into models/ by their documented recipe (docs/model-card-audio.md), so
    # only an existing file is protected (--overwrite), not the folder.
    staged = check_model_out(out, overwrite, outside_shipped=False)
    config = MfccConfig(
        sample_rate=sample_rate,
        n_mfcc=n_mfcc,
        include_c0=include_c0,
        n_mels=n_mels,
        deltas=deltas,
        summary=recipe_summary(recipe, summary),
    )
    recordings = load_recordings(red, green, data, sample_rate, max_seconds)
    if classifier == "rf":
        params = {
            "n_estimators": trees,
            "max_depth": max_depth,
            "min_samples_leaf": min_samples_leaf,
            "n_jobs": jobs,
        }
    else:
        params = {"n_neighbors": neighbors, "n_jobs": jobs}
    groups = None
    if split == "crossings":
        folder = Path(data) if data is not None else Path(red).parent
        groups = read_crossing_groups(recordings, folder / "segments.csv")
    description = {
        "red": str(red) if red else None,
        "green": str(green) if green else None,
        "data": str(data) if data else None,
        "recipe": recipe,
        "max_seconds_per_class": max_seconds,
        "seconds": {
            c: round(sum(r.duration_s for r in recordings if r.label == c), 3) for c in ("red", "green")
        },
        "recordings": [r.source for r in recordings],
    }
    with staged:
        result = train_audio_model(
            recordings,
            config,
            frame_s=frame_ms / 1000.0,
            classifier=classifier,
            seed=seed,
            out=staged.path,
            test_fraction=test_fraction,
            n_blocks=blocks,
            guard_s=guard_s,
            classifier_params=params,
            groups=groups,
            data_description=description,
            command=command,
            progress=progress,
            **_audio_extras(data, recordings, sample_rate, seed, augment, augment_snr, test_data),
        )
    result.onnx_path = staged.relocate(result.onnx_path)
    result.manifest_path = staged.relocate(result.manifest_path)
    return result


def _audio_extras(data, recordings, sample_rate, seed, augment, augment_snr, test_data) -> dict:
    from avtl.train.audio import load_test_set, snr_groups_for
    from avtl.train.augment import AugmentConfig

    return {
        "augment": AugmentConfig(augment, tuple(augment_snr), seed=seed) if augment else None,
        "snr_groups": snr_groups_for(data, recordings),
        "test_set": load_test_set(test_data, sample_rate) if test_data else None,
    }


class TrainingInterrupted(KeyboardInterrupt):
    """Ctrl-C during a detector training; ``staging`` is kept for ``--resume``."""

    def __init__(self, staging: Path):
        super().__init__("interrupted")
        self.staging = staging


#: Ultralytics' checkpoint of the last finished epoch, inside a (kept) training folder.
LAST_CHECKPOINT = Path("results") / "weights" / "last.pt"


def train_detector(
    config, *, overwrite: bool = False, command: str | None = None, progress=None, resume: bool = False
):
    """Train a YOLOv8 detector (:class:`avtl.train.detector.DetectorTrainConfig`) into the folder
    ``config.out``, complete or absent; returns :class:`avtl.train.detector.DetectorTrainResult`.

    The training is built in a temporary folder beside ``config.out``. If it stops part-way (Ctrl-C, which
    raises :class:`TrainingInterrupted`, or the process being killed) after at least one epoch, that folder
    stays; ``resume=True`` finds it and continues from its last epoch (Ultralytics' resume), then validates,
    exports and renames it into place as usual.
    """
    from avtl.datasets.yolo import check_yolo_dataset
    from avtl.train.detector import train_detector as _train

    datas = [m.data for m in config.mix] if config.mix else [config.data]
    inputs = datas + ([config.weights] if config.weights else [])
    for what, p in [("--data", d) for d in datas] + [("--weights", config.weights)]:
        if p is not None and not Path(p).is_file():
            raise FileNotFoundError(f"{what} {p}: no such file")
    folder = OutputFolder(config.out, overwrite=overwrite, inputs=inputs)
    # Every label checked before Ultralytics starts: a bad yaml or box is one line naming its file.
    for d in datas:
        check_yolo_dataset(d, splits=("train", "val", "test"))
    last = None
    if resume:
        kept = [p for p in folder.leftovers() if (p / LAST_CHECKPOINT).is_file()]
        if not kept:
            raise FileNotFoundError(
                f"--resume: no interrupted training of --out {config.out} to continue (looked for "
                f"{folder.final.parent}/.{folder.final.name}.tmp-*/{LAST_CHECKPOINT}); drop --resume to start"
            )
        folder.adopt(kept[0])
        last = kept[0] / LAST_CHECKPOINT
    elif any((p / LAST_CHECKPOINT).is_file() for p in folder.leftovers()):
        log.warning(
            "an interrupted training of --out %s is kept beside it; this run starts afresh (--resume would "
            "continue that one)",
            config.out,
        )
    with folder:
        tmp = folder.path
        try:
            result = _train(replace(config, out=tmp, resume=last), command=command, progress=progress)
        except KeyboardInterrupt:
            if (tmp / LAST_CHECKPOINT).is_file():
                folder.keep()
                raise TrainingInterrupted(tmp) from None
            raise
    final = folder.final

    def moved(p):
        p = Path(p)
        try:
            return final / p.resolve().relative_to(tmp.resolve())
        except ValueError:
            return p

    return replace(
        result,
        onnx=moved(result.onnx),
        manifest=moved(result.manifest),
        weights=moved(result.weights),
        results_dir=moved(result.results_dir),
    )
