"""Train the PTL detectors with Ultralytics YOLOv8 and export them for the ONNX runtime.

Two kinds, as in the paper's table vision_methods:

* ``single``: one class, the PTL housing (``ptl``); the light state then comes from HSV pixel counting.
  Any YOLO dataset works: with several classes they are merged (Ultralytics' ``single_cls``).
* ``multi``: the dataset's own classes (``red``, ``green``), the single-shot baseline.

Without ``weights`` the network is built from ``yolov8n.yaml`` (random initialisation), since no pretrained
weights can be downloaded here; with ``weights`` (a ``.pt`` the user has) it is fine-tuned, as the paper
did. After training the best checkpoint is validated (val, and test when the dataset has one) and exported
to ONNX with a fixed rectangular input, next to a manifest with classes, input size, data, command, seed
and metrics.

Heavy: imports torch and Ultralytics. Never imported on the runtime path.
"""

from __future__ import annotations

import logging
import os
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from avtl.models.manifest import Manifest, write_manifest
from avtl.train import configure_offline_ultralytics

log = logging.getLogger(__name__)

KINDS = ("single", "multi")
SINGLE_CLASS_NAME = "ptl"


@dataclass
class DetectorTrainConfig:
    """Parameters of one detector training (defaults are CPU-friendly)."""

    data: Path
    kind: str = "single"
    out: Path = Path("runs/detector")
    name: str | None = None
    weights: Path | None = None
    model_yaml: str = "yolov8n.yaml"
    epochs: int = 20
    imgsz: int = 320
    batch: int = 16
    seed: int = 0
    workers: int = 2
    threads: int | None = None
    device: str = "cpu"
    fraction: float | int = 1.0
    val_each_epoch: bool = True
    patience: int = 100
    export_height: int = 384
    export_width: int = 640
    opset: int = 17
    simplify: bool = True
    cache: bool | str = False
    mosaic: float = 1.0
    scale_matched: bool = False
    time_hours: float | None = None
    final_val_splits: tuple[str, ...] = ("val", "test")
    max_val_windows: int = 100
    close_mosaic: int = 5
    #: Several data sets mixed into one (``avtl.train.mix``); ``data`` is then only a label for the mix.
    mix: tuple = ()
    #: ``ultralytics``: Ultralytics' own augmentation; ``street``: also blur, noise, JPEG and contrast,
    #: so synthetic renders and real phone photos look alike to the network (see STREET_AUGMENTATIONS).
    augment: str = "ultralytics"
    #: ``last.pt`` of an interrupted run in ``out`` to continue (Ultralytics' resume: its saved arguments,
    #: optimizer and epoch count); everything else of this config must be the run's own.
    resume: Path | None = None
    extra: dict = field(default_factory=dict)

    def resolved_name(self) -> str:
        return self.name or f"ptl-detector-{self.kind}"


@dataclass
class DetectorTrainResult:
    onnx: Path
    manifest: Path
    weights: Path
    results_dir: Path
    metrics: dict


AUGMENT_CHOICES = ("ultralytics", "street")


def street_augmentations() -> list:
    """Albumentations transforms for ``--augment street``, applied after Ultralytics' mosaic, scale and HSV.

    Real photos are blurred by motion and focus, noisy at night and JPEG-compressed by phones and uploads;
    the synthetic renders are sharp and clean. Each transform fires on a share of the images only, so the
    network still sees clean ones.
    """
    import albumentations as A

    return [
        A.OneOf(
            [A.MotionBlur(blur_limit=(3, 7)), A.GaussianBlur(blur_limit=(3, 5)), A.Defocus(radius=(1, 3))],
            p=0.25,
        ),
        A.GaussNoise(std_range=(0.02, 0.08), p=0.2),
        A.ImageCompression(quality_range=(35, 95), p=0.3),
        A.RandomBrightnessContrast(brightness_limit=0.25, contrast_limit=0.25, p=0.3),
        A.RandomGamma(gamma_limit=(70, 150), p=0.15),
        A.ToGray(p=0.02),
        A.CLAHE(p=0.02),
    ]


def _manifest_classes(onnx_path: Path) -> list[str] | None:
    """The class names of an exported detector's manifest, or None for an ONNX file without one."""
    from avtl.models.manifest import manifest_path_for, read_manifest

    path = manifest_path_for(onnx_path)
    return list(read_manifest(path).classes) if path.is_file() else None


def read_class_names(data_yaml: Path) -> list[str]:
    d = yaml.safe_load(Path(data_yaml).read_text())
    names = d.get("names")
    if isinstance(names, dict):
        return [str(names[k]) for k in sorted(names, key=int)]
    if isinstance(names, list):
        return [str(n) for n in names]
    raise ValueError(f"{data_yaml}: no 'names' in the data YAML")


def dataset_splits(data_yaml: Path) -> list[str]:
    d = yaml.safe_load(Path(data_yaml).read_text())
    return [s for s in ("train", "val", "test") if d.get(s)]


def single_class_yaml(data_yaml: Path, out_path: Path) -> Path:
    """A copy of ``data_yaml`` naming one class, ``ptl``, with an absolute ``path``.

    Ultralytics' standalone validation drops the labels of classes a one-class model "cannot predict"
    before ``single_cls`` merges them, so a red/green dataset is re-described as one class.
    """
    d = yaml.safe_load(Path(data_yaml).read_text())
    root = Path(d["path"]) if d.get("path") else Path(data_yaml).parent
    if not root.is_absolute():
        beside = (Path(data_yaml).parent / root).resolve()
        root = beside if beside.exists() else root.resolve()
    d["path"] = str(root)
    d["names"] = {0: SINGLE_CLASS_NAME}
    d.pop("nc", None)
    out_path.write_text(yaml.safe_dump(d, sort_keys=False))
    return out_path


def _window_for(box, w: int, h: int, win_w: int, win_h: int, rng) -> tuple[int, int]:
    """Top-left corner of a ``win_w x win_h`` window containing ``box`` (centred on it if it cannot)."""
    x1, y1, x2, y2 = box
    out = []
    for lo_edge, hi_edge, size, full in ((x1, x2, win_w, w), (y1, y2, win_h, h)):
        lo = max(0.0, hi_edge - size)
        hi = min(lo_edge, full - size)
        if hi < lo:
            start = (lo_edge + hi_edge) / 2 - size / 2
        else:
            start = rng.uniform(lo, hi)
        out.append(int(np.clip(round(start), 0, full - size)))
    return out[0], out[1]


def scale_matched_dataset(
    data_yaml: Path,
    out_root: Path,
    export_hw: tuple[int, int],
    imgsz: int,
    seed: int = 0,
    fraction: float | int = 1.0,
    max_val: int | None = 100,
    negatives: float = 0.1,
    min_kept: float = 0.5,
    progress=None,
) -> Path:
    """Crops of the dataset at the pixel scale the exported detector sees, ``imgsz`` on the long side.

    At run time a whole frame is letterboxed into ``export_hw`` (1080p into 384x640: scale 1/3), so a 40 px
    housing is 13 px to the network. Training the whole frame at ``imgsz`` 320 would shrink it to 7 px; a
    window of ``imgsz / scale`` pixels (960x540 of a 1080p frame) around a housing, reduced by the run-time
    scale, keeps the run-time pixel scale at the cost of training at 320. One window per image, around a
    random object (a random window for a ``negatives`` share); boxes under ``min_kept`` inside are dropped.
    The first ``max_val`` images of ``val`` are cropped the same way for the per-epoch validation.
    """
    import cv2

    from avtl.datasets.yolo import read_yolo_dataset, write_data_yaml, write_yolo_sample

    rng = np.random.default_rng(seed)
    names = read_class_names(data_yaml)
    splits = {}
    for split in ("train", "val"):
        if split not in dataset_splits(data_yaml):
            continue
        _, samples = read_yolo_dataset(data_yaml, split=split)
        if split == "train" and fraction != 1.0:
            count = int(fraction) if fraction > 1 else max(1, round(len(samples) * float(fraction)))
            samples = samples[:count]
        if split == "val" and max_val:
            samples = samples[:max_val]
        it = progress(samples, desc=f"scale-matched {split}", unit="img") if progress else samples
        for sample in it:
            img = cv2.imread(str(sample.image_path), cv2.IMREAD_COLOR)
            if img is None:
                raise ValueError(f"cannot read image {sample.image_path}")
            h, w = img.shape[:2]
            scale = min(export_hw[0] / h, export_hw[1] / w)
            win_long = min(max(h, w), round(imgsz / scale))
            win_w, win_h = (
                (win_long, round(win_long * h / w)) if w >= h else (round(win_long * w / h), win_long)
            )
            win_w, win_h = min(win_w, w), min(win_h, h)
            boxes = np.asarray(sample.boxes_xyxy, np.float64).reshape(-1, 4)
            if len(boxes) and rng.random() >= negatives:
                x0, y0 = _window_for(boxes[rng.integers(len(boxes))], w, h, win_w, win_h, rng)
            else:
                x0, y0 = int(rng.integers(0, w - win_w + 1)), int(rng.integers(0, h - win_h + 1))
            crop = img[y0 : y0 + win_h, x0 : x0 + win_w]
            out_w, out_h = max(1, round(win_w * scale)), max(1, round(win_h * scale))
            crop = cv2.resize(crop, (out_w, out_h), interpolation=cv2.INTER_AREA)
            kept_boxes, kept_ids = [], []
            for b, c in zip(boxes, sample.class_ids, strict=True):
                cb = np.clip(b - [x0, y0, x0, y0], 0, [win_w, win_h, win_w, win_h])
                area = max(0.0, b[2] - b[0]) * max(0.0, b[3] - b[1])
                inside = max(0.0, cb[2] - cb[0]) * max(0.0, cb[3] - cb[1])
                if area > 0 and inside / area >= min_kept:
                    kept_boxes.append(cb * scale)
                    kept_ids.append(int(c))
            write_yolo_sample(
                out_root,
                split,
                Path(sample.image_path).stem,
                crop,
                np.asarray(kept_boxes, np.float32).reshape(-1, 4),
                np.asarray(kept_ids, np.int64),
            )
        splits[split] = f"images/{split}"
    return write_data_yaml(out_root, names, splits)


def _calibration_images(data_yaml: Path, seed: int, count: int = 64) -> list[np.ndarray]:
    """A seeded sample of training images, for the batch-norm statistics of a rebuilt checkpoint."""
    import cv2

    from avtl.datasets.yolo import read_yolo_dataset

    _, samples = read_yolo_dataset(data_yaml, split="train")
    rng = np.random.default_rng(seed)
    chosen = rng.choice(len(samples), size=min(count, len(samples)), replace=False) if samples else []
    images = [cv2.imread(str(samples[int(i)].image_path), cv2.IMREAD_COLOR) for i in chosen]
    return [img for img in images if img is not None]


def _mix_record(data_yaml: Path) -> dict | None:
    import json

    record = Path(data_yaml).parent / "mix.json"
    return json.loads(record.read_text()) if record.is_file() else None


def _epochs_completed(results_dir: Path) -> int | None:
    csv_path = results_dir / "results.csv"
    if not csv_path.is_file():
        return None
    return max(0, len(csv_path.read_text().strip().splitlines()) - 1)


def _box_metrics(results) -> dict:
    box = results.box
    return {
        "precision": round(float(box.mp), 4),
        "recall": round(float(box.mr), 4),
        "mAP50": round(float(box.map50), 4),
        "mAP50-95": round(float(box.map), 4),
    }


def _set_cpu_threads(threads: int | None) -> int:
    import torch
    import ultralytics.utils as uu
    import ultralytics.utils.torch_utils as tu

    n = int(threads or os.environ.get("AVTL_THREADS") or os.cpu_count() or 1)
    # Ultralytics resets torch to NUM_THREADS (cpu_count - 1) when it selects the CPU; on a 2-core machine
    # that is 1 thread, half the machine.
    tu.NUM_THREADS = n
    uu.NUM_THREADS = n
    torch.set_num_threads(n)
    return n


def train_detector(
    cfg: DetectorTrainConfig, command: str | None = None, progress=None
) -> DetectorTrainResult:
    """Train, validate, export to ONNX and write the manifest; returns where everything went."""
    if cfg.kind not in KINDS:
        raise ValueError(f"--classes must be one of {KINDS}, got {cfg.kind!r}")
    if cfg.augment not in AUGMENT_CHOICES:
        raise ValueError(f"--augment must be one of {AUGMENT_CHOICES}, got {cfg.augment!r}")
    out = Path(cfg.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    if cfg.mix:
        from avtl.train.mix import mix_detector_datasets

        data = mix_detector_datasets(list(cfg.mix), out / "mixed", cfg.kind, cfg.seed).resolve()
    else:
        data = Path(cfg.data).resolve()
    if not data.is_file():
        raise FileNotFoundError(f"no dataset YAML at {data}")
    names = read_class_names(data)
    if cfg.kind == "multi" and len(names) < 2:
        raise ValueError(f"{data} has classes {names}: a multi-class detector needs at least two")
    classes = [SINGLE_CLASS_NAME] if cfg.kind == "single" else names
    if cfg.weights is not None and not Path(cfg.weights).is_file():
        raise FileNotFoundError(f"no weights at {cfg.weights}")

    configure_offline_ultralytics()
    threads = _set_cpu_threads(cfg.threads) if cfg.device == "cpu" else None
    from ultralytics import YOLO

    name = cfg.resolved_name()
    export_hw = (cfg.export_height, cfg.export_width)
    source = data
    if cfg.scale_matched:
        source = scale_matched_dataset(
            data,
            out / "scale-matched",
            export_hw,
            cfg.imgsz,
            cfg.seed,
            cfg.fraction,
            max_val=cfg.max_val_windows,
            progress=progress,
        )
    weights = Path(cfg.weights) if cfg.weights else None
    if cfg.resume is not None:
        weights = None  # the checkpoint being resumed holds the weights
    elif weights is not None and weights.suffix.lower() == ".onnx":
        # Our own exported detector: its weights are rebuilt into a checkpoint Ultralytics fine-tunes, the
        # batch norms measured on the images it trains on.
        from avtl.train.onnx_checkpoint import checkpoint_from_onnx

        weights = checkpoint_from_onnx(
            weights,
            out / f"{weights.stem}-rebuilt.pt",
            names=_manifest_classes(weights),
            calibration_images=_calibration_images(source, cfg.seed),
            imgsz=cfg.imgsz,
        )
    train_data, val_data = source, data
    if cfg.kind == "single" and len(names) > 1:
        train_data = single_class_yaml(source, out / "data-train-single.yaml")
        val_data = single_class_yaml(data, out / "data-single.yaml")
    # Scale-matched models are validated as they run: whole frames letterboxed to the export size.
    val_imgsz = max(export_hw) if cfg.scale_matched else cfg.imgsz
    model = YOLO(str(cfg.resume or weights or cfg.model_yaml))
    t0 = time.time()
    train_args = dict(
        data=str(train_data),
        epochs=cfg.epochs,
        imgsz=cfg.imgsz,
        batch=cfg.batch,
        seed=cfg.seed,
        deterministic=True,
        workers=cfg.workers,
        device=cfg.device,
        project=str(out),
        name="results",
        exist_ok=True,
        single_cls=cfg.kind == "single",
        pretrained=bool(weights),
        fraction=1.0 if cfg.scale_matched else cfg.fraction,
        val=cfg.val_each_epoch,
        patience=cfg.patience,
        plots=True,
        cache=cfg.cache,
        mosaic=cfg.mosaic,
        close_mosaic=cfg.close_mosaic,
        time=cfg.time_hours,
        amp=False,
        verbose=True,
    )
    if cfg.augment == "street":
        train_args["augmentations"] = street_augmentations()
    train_args.update(cfg.extra)
    if cfg.resume is not None:
        # Ultralytics takes the run's own arguments from the checkpoint; only the thread setting is ours.
        train_args = {"resume": str(cfg.resume)}
    model.train(**train_args)
    train_s = time.time() - t0
    results_dir = out / "results"
    best = results_dir / "weights" / "best.pt"
    if not best.is_file():
        best = results_dir / "weights" / "last.pt"

    epochs_run = _epochs_completed(results_dir)
    trained = YOLO(str(best))
    metrics: dict = {}
    for split in dataset_splits(data):
        if split not in cfg.final_val_splits:
            continue
        r = trained.val(
            data=str(val_data),
            split=split,
            imgsz=val_imgsz,
            batch=cfg.batch,
            device=cfg.device,
            single_cls=cfg.kind == "single",
            project=str(out),
            name=f"val-{split}",
            exist_ok=True,
            plots=True,
            verbose=False,
        )
        metrics[split] = _box_metrics(r)
        log.info("%s %s: %s", name, split, metrics[split])

    exported = Path(
        trained.export(
            format="onnx",
            imgsz=(cfg.export_height, cfg.export_width),
            opset=cfg.opset,
            simplify=cfg.simplify,
            dynamic=False,
            device=cfg.device,
        )
    )
    onnx_path = out / f"{name}.onnx"
    shutil.copyfile(exported, onnx_path)
    weights_copy = out / f"{name}.pt"
    shutil.copyfile(best, weights_copy)

    import torch
    import ultralytics

    manifest = Manifest(
        name=name,
        kind="detector",
        classes=classes,
        onnx=onnx_path.name,
        input={
            "height": cfg.export_height,
            "width": cfg.export_width,
            "layout": "NCHW RGB float32 0-1 letterbox 114",
        },
        feature_config={
            "architecture": Path(cfg.model_yaml).stem if not cfg.weights else "fine-tuned",
            "output": "yolov8",
        },
        metrics={
            **metrics,
            "metrics_note": (
                f"Ultralytics val of the .pt on whole images at imgsz {val_imgsz} (rect), before ONNX export"
            ),
        },
        training={
            "data": " + ".join(f"{m.data}:{m.take:g}" for m in cfg.mix) if cfg.mix else str(data),
            "dataset_classes": names,
            "kind": cfg.kind,
            "command": command or " ".join(sys.argv),
            "seed": cfg.seed,
            "epochs": epochs_run if cfg.time_hours else cfg.epochs,
            "time_hours": cfg.time_hours,
            "imgsz": cfg.imgsz,
            "batch": cfg.batch,
            "fraction": cfg.fraction,
            "scale_matched_crops": cfg.scale_matched,
            "weights": str(cfg.weights) if cfg.weights else None,
            "augment": cfg.augment,
            "mix": _mix_record(data) if cfg.mix else None,
            "model_yaml": cfg.model_yaml if not cfg.weights else None,
            "device": cfg.device,
            "threads": threads,
            "train_seconds": round(train_s, 1),
            "ultralytics": ultralytics.__version__,
            "torch": torch.__version__,
            "opset": cfg.opset,
        },
    )
    manifest_path = write_manifest(onnx_path, manifest)
    return DetectorTrainResult(onnx_path, manifest_path, weights_copy, results_dir, metrics)
