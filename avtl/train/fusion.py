"""Training the feature-level fusion model: a Random Forest on ``[avg P_red, avg P_green] ‖ 24 MFCC``.

As the paper ("Feature Level Fusion") there is no audio-visual training video: the model is trained on
*pairs* of an audio window from the handheld recordings and vision features from the ImVisible-like image
set, paired by class, with the images that hold no PTL included as ``[0, 0]`` so that the forest learns to
rely on the audio when nothing is seen.

Pairing (documented in docs/fusion.md):

1. Audio: every recording is cut into non-overlapping 250 ms windows and split 70/30 by contiguous blocks
   with guard gaps (``avtl.train.audio.split_windows``: no window of one stretch on both sides). MFCC as the
   run time computes them (``MfccConfig``, 24 coefficients, mean over the frame).
2. Vision, per image: the run-time vision path on the image (detector -> most confident box -> HSV pixel
   percentages), or with ``detector="gt"`` the ground-truth housing box (the largest one) -> HSV. No box, or
   no red/green pixel in it: ``[0, 0]``. The image's class is its (largest) labelled box's class, ``none``
   without a box. Image splits are the dataset's own (train for fitting, val for the held-out metrics).
3. Each audio window of class ``c`` is paired with ``pairs_per_window`` vision features, each drawn at random
   from the images of class ``c`` or, with the share the no-PTL images have in the set (412 of 3192 in the
   paper), from the no-PTL images.
4. Averaging like the run time. At run time a data point's vision feature is the mean over its 4 analysed
   frames, zeros for frames without a detection. The 4 frames of one point (133 ms) show nearly the same
   image, so a per-image feature stands for a fully detected point; what averaging changes is the partially
   detected point (the light lost in some frames: occlusion, blur), whose feature is ``k/4`` of a full one.
   So each paired feature is, with probability ``partial_fraction``, scaled by ``k/4`` with ``k`` drawn from
   1..3. (Averaging 4 *different* images of a class instead would shrink the spread of the features below
   what one point's near-identical frames show.)

The forest is exported with skl2onnx (``zipmap=False``; outputs ``label`` and ``probabilities`` in (red,
green) order) and a manifest; the run time never unpickles it.
"""

from __future__ import annotations

import logging
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from avtl.core.mfcc import MfccConfig
from avtl.core.types import BINARY_CLASSES

log = logging.getLogger(__name__)

NONE = "none"


@dataclass
class ImageFeatures:
    """Vision features of every image of one split."""

    paths: list[str]
    labels: np.ndarray  # 0 red, 1 green, 2 none
    features: np.ndarray  # (N, 2) P_red, P_green (0, 0 without a detection)
    detected: np.ndarray  # bool

    def pool(self, label: int) -> np.ndarray:
        return np.flatnonzero(self.labels == label)


def find_image_dataset(images_dir: str | Path) -> Path:
    """The two-class (red/green) YOLO data.yaml of an image set: ``DIR/multi/data.yaml`` (avtl synth images),
    ``DIR/data.yaml`` or DIR itself when it is a yaml file."""
    p = Path(images_dir)
    if p.is_file():
        return p
    for cand in (p / "multi" / "data.yaml", p / "data.yaml"):
        if cand.is_file():
            return cand
    raise FileNotFoundError(f"{p}: no two-class YOLO dataset (expected multi/data.yaml or data.yaml)")


def image_features(
    data_yaml: Path,
    split: str,
    detector=None,
    max_images: int | None = None,
    seed: int = 0,
    progress=None,
) -> ImageFeatures:
    """Vision features of one split; ``detector=None`` uses the ground-truth boxes."""
    import cv2

    from avtl.core.hsv import HSVStateClassifier
    from avtl.datasets.yolo import read_yolo_dataset

    names, samples = read_yolo_dataset(data_yaml, split)
    names = [str(n) for n in names]
    for cls in BINARY_CLASSES:
        if cls not in names:
            raise ValueError(f"{data_yaml}: classes {names} do not include {cls!r} (need the two-class set)")
    if max_images is not None and len(samples) > max_images:
        keep = np.sort(np.random.default_rng(seed).choice(len(samples), max_images, replace=False))
        samples = [samples[i] for i in keep]
    hsv = HSVStateClassifier()
    labels = np.zeros(len(samples), np.int64)
    feats = np.zeros((len(samples), 2), np.float32)
    detected = np.zeros(len(samples), bool)
    bar = progress(total=len(samples), desc=f"vision features ({split})") if progress else None
    for i, s in enumerate(samples):
        if len(s.class_ids):
            largest = int(
                np.argmax(
                    (s.boxes_xyxy[:, 2] - s.boxes_xyxy[:, 0]) * (s.boxes_xyxy[:, 3] - s.boxes_xyxy[:, 1])
                )
            )
            labels[i] = BINARY_CLASSES.index(names[int(s.class_ids[largest])])
        else:
            largest = None
            labels[i] = 2
        image = cv2.imread(str(s.image_path), cv2.IMREAD_COLOR)
        if image is None:
            raise ValueError(f"cannot read image {s.image_path}")
        if detector is not None:
            dets = detector.detect(image)
            box = dets.best().xyxy[0] if len(dets) else None
        else:
            box = s.boxes_xyxy[largest] if largest is not None else None
        if box is not None:
            res = hsv.classify_box(image, box)
            feats[i] = (res.p_red, res.p_green)
            detected[i] = True
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return ImageFeatures([str(s.image_path) for s in samples], labels, feats, detected)


def pair_features(
    audio_features: np.ndarray,
    audio_labels: np.ndarray,
    images: ImageFeatures,
    rng: np.random.Generator,
    pairs_per_window: int = 1,
    partial_fraction: float = 0.0,
    none_share: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows ``[P_red, P_green] ‖ MFCC`` and labels, pairing each window with vision features of its class
    (or of a no-PTL image, with probability ``none_share``; default: the share of such images in the set).

    Returns ``(X, y, vision_was_none)``.
    """
    pools = {c: images.pool(c) for c in (0, 1, 2)}
    for c in (0, 1):
        if len(pools[c]) == 0:
            raise ValueError(f"no {BINARY_CLASSES[c]!r} images to pair with")
    if none_share is None:
        none_share = len(pools[2]) / max(1, len(images.labels))
    if len(pools[2]) == 0:
        none_share = 0.0
    rows, ys, nones = [], [], []
    for _ in range(pairs_per_window):
        n = len(audio_labels)
        use_none = rng.random(n) < none_share
        vis = np.zeros((n, 2), np.float32)
        for c in (0, 1):
            mask = (audio_labels == c) & ~use_none
            vis[mask] = images.features[rng.choice(pools[c], int(mask.sum()))]
        if use_none.any():
            vis[use_none] = images.features[rng.choice(pools[2], int(use_none.sum()))]
        if partial_fraction > 0:
            partial = rng.random(n) < partial_fraction
            k = rng.integers(1, 4, size=n)
            vis[partial] *= (k[partial] / 4.0)[:, None]
        rows.append(np.concatenate([vis, audio_features.astype(np.float32)], axis=1))
        ys.append(audio_labels)
        nones.append(use_none)
    return np.concatenate(rows), np.concatenate(ys), np.concatenate(nones)


def _accuracy_block(y: np.ndarray, pred: np.ndarray) -> dict:
    out = {"n": int(len(y)), "accuracy": float(np.mean(pred == y)) if len(y) else None}
    for c, name in enumerate(BINARY_CLASSES):
        m = y == c
        out[f"{name}_accuracy"] = float(np.mean(pred[m] == c)) if m.any() else None
        out[f"{name}_n"] = int(m.sum())
    return out


@dataclass
class FusionTrainResult:
    onnx_path: Path
    manifest_path: Path
    metrics: dict
    n_train: int


def train_fusion_model(
    images_dir: str | Path,
    audio_dir: str | Path,
    out: str | Path,
    seed: int = 0,
    detector: str | None = "ptl-detector-single",
    detector_conf: float = 0.25,
    n_estimators: int = 100,
    max_depth: int | None = 20,
    min_samples_leaf: int = 2,
    pairs_per_window: int = 2,
    partial_fraction: float = 0.25,
    max_images: int | None = None,
    max_audio_seconds: float | None = None,
    mfcc: MfccConfig | None = None,
    frame_s: float = 0.25,
    n_jobs: int = 2,
    progress=None,
    command: str | None = None,
) -> FusionTrainResult:
    """Train, export ONNX + manifest and return held-out metrics (see the module docstring).

    ``detector``: a detector name or path for the run-time vision path, or ``"gt"``/``None`` for the
    ground-truth boxes (a provisional model before a detector exists).
    """
    from sklearn.ensemble import RandomForestClassifier

    from avtl.models.manifest import Manifest, write_manifest
    from avtl.train.audio import (
        export_onnx,
        library_versions,
        load_recordings,
        onnx_probabilities,
        split_windows,
        window_features,
    )

    t0 = time.time()
    mfcc = mfcc or MfccConfig()
    rng = np.random.default_rng(seed)
    data_yaml = find_image_dataset(images_dir)

    det = None
    det_name = "gt"
    if detector not in (None, "gt", "ground-truth"):
        from avtl.models.detector import OnnxDetector

        det = OnnxDetector.load(detector, conf=detector_conf)
        det_name = str(detector)
    log.info("vision features from %s with %s boxes", data_yaml, det_name)
    img_train = image_features(data_yaml, "train", det, max_images, seed, progress)
    img_val = image_features(data_yaml, "val", det, max_images, seed + 1, progress)

    recordings = load_recordings(data=audio_dir, sample_rate=mfcc.sample_rate, max_seconds=max_audio_seconds)
    split = split_windows(recordings, frame_s, test_fraction=0.3, seed=seed)
    bar = progress(total=len(split), desc="MFCC windows") if progress else None
    feats = window_features(recordings, split, mfcc, progress=bar)
    if bar is not None:
        bar.close()
    labels = np.asarray(split.label, np.int64)
    tr, te = ~split.is_test, split.is_test

    X_tr, y_tr, none_tr = pair_features(
        feats[tr], labels[tr], img_train, rng, pairs_per_window, partial_fraction
    )
    X_te, y_te, none_te = pair_features(feats[te], labels[te], img_val, rng, 1, 0.0)
    log.info("fitting a %d-tree forest on %d rows (%d features)", n_estimators, len(y_tr), X_tr.shape[1])
    forest = RandomForestClassifier(
        n_estimators=n_estimators,
        max_depth=max_depth,
        min_samples_leaf=min_samples_leaf,
        class_weight="balanced",
        n_jobs=n_jobs,
        random_state=seed,
    )
    forest.fit(X_tr, y_tr)
    if list(forest.classes_) != [0, 1]:
        raise ValueError(f"training data hold classes {list(forest.classes_)}, need both red and green")

    out = Path(out)
    export_onnx(forest, X_tr.shape[1], out)
    probs = onnx_probabilities(out, X_te)
    skl = forest.predict_proba(X_te)
    max_diff = float(np.max(np.abs(probs - skl))) if len(X_te) else 0.0
    pred = np.argmax(probs, axis=1)
    has_vision = np.abs(X_te[:, :2]).sum(axis=1) > 0
    audio_only_X = X_te.copy()
    audio_only_X[:, :2] = 0
    pred_audio_only = np.argmax(onnx_probabilities(out, audio_only_X), axis=1)
    metrics = {
        "val": _accuracy_block(y_te, pred),
        "val_with_vision": _accuracy_block(y_te[has_vision], pred[has_vision]),
        "val_vision_zero": _accuracy_block(y_te[~has_vision], pred[~has_vision]),
        "val_audio_only_input": _accuracy_block(y_te, pred_audio_only),
        "onnx_vs_sklearn_max_abs_diff": max_diff,
        "train_rows": int(len(y_tr)),
        "val_rows": int(len(y_te)),
        "val_rows_paired_with_no_ptl_image": int(none_te.sum()),
        "images": {
            "train": {n: int((img_train.labels == i).sum()) for i, n in enumerate((*BINARY_CLASSES, NONE))},
            "val": {n: int((img_val.labels == i).sum()) for i, n in enumerate((*BINARY_CLASSES, NONE))},
            "train_detected_fraction": float(img_train.detected.mean()) if len(img_train.detected) else None,
        },
        "audio_windows": split.summary(mfcc.sample_rate),
    }
    manifest = Manifest(
        name=out.stem,
        kind="fusion",
        classes=list(BINARY_CLASSES),
        onnx=out.name,
        input={"features": int(X_tr.shape[1])},
        feature_config={
            "vision": ["p_red", "p_green"],
            "vision_averaging": "mean over the analysed frames of a data point, [0, 0] for frames without "
            "a detection",
            "mfcc": mfcc.to_dict(),
            "frame_s": frame_s,
            "layout": "[avg P_red, avg P_green] + MFCC",
        },
        metrics=metrics,
        training={
            "images": str(images_dir),
            "audio": str(audio_dir),
            "boxes": det_name,
            "detector_conf": detector_conf,
            "pairing": {
                "pairs_per_window": pairs_per_window,
                "partial_fraction": partial_fraction,
                "none_share": "share of no-PTL images in the set",
            },
            "forest": {
                "n_estimators": n_estimators,
                "max_depth": max_depth,
                "min_samples_leaf": min_samples_leaf,
                "class_weight": "balanced",
            },
            "seed": seed,
            "command": command or " ".join(sys.argv),
            "seconds": round(time.time() - t0, 1),
            "versions": library_versions(),
        },
    )
    manifest_path = write_manifest(out, manifest)
    return FusionTrainResult(out, manifest_path, metrics, int(len(y_tr)))
