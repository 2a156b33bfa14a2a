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
    close_mosaic: int = 5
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


def train_detector(cfg: DetectorTrainConfig, command: str | None = None) -> DetectorTrainResult:
    """Train, validate, export to ONNX and write the manifest; returns where everything went."""
    if cfg.kind not in KINDS:
        raise ValueError(f"--classes must be one of {KINDS}, got {cfg.kind!r}")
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

    out = Path(cfg.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    name = cfg.resolved_name()
    train_data = data
    if cfg.kind == "single" and len(names) > 1:
        train_data = single_class_yaml(data, out / "data-single.yaml")
    model = YOLO(str(cfg.weights)) if cfg.weights else YOLO(cfg.model_yaml)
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
        pretrained=bool(cfg.weights),
        fraction=cfg.fraction,
        val=cfg.val_each_epoch,
        patience=cfg.patience,
        plots=True,
        cache=cfg.cache,
        mosaic=cfg.mosaic,
        close_mosaic=cfg.close_mosaic,
        amp=False,
        verbose=True,
    )
    train_args.update(cfg.extra)
    model.train(**train_args)
    train_s = time.time() - t0
    results_dir = out / "results"
    best = results_dir / "weights" / "best.pt"
    if not best.is_file():
        best = results_dir / "weights" / "last.pt"

    trained = YOLO(str(best))
    metrics: dict = {}
    for split in dataset_splits(data):
        if split == "train":
            continue
        r = trained.val(
            data=str(train_data),
            split=split,
            imgsz=cfg.imgsz,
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
            "metrics_note": f"Ultralytics val at imgsz {cfg.imgsz}, IoU 0.5 for mAP50; before ONNX export",
        },
        training={
            "data": str(data),
            "dataset_classes": names,
            "kind": cfg.kind,
            "command": command or " ".join(sys.argv),
            "seed": cfg.seed,
            "epochs": cfg.epochs,
            "imgsz": cfg.imgsz,
            "batch": cfg.batch,
            "fraction": cfg.fraction,
            "weights": str(cfg.weights) if cfg.weights else None,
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
