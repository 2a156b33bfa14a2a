"""``avtl train detector``: YOLOv8 PTL detector (single class + HSV, or red/green), exported to ONNX."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from avtl.cli.options import add_json, add_out, add_overwrite, add_seed, add_threads, progress, ranged


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "detector",
        help="train a YOLOv8 PTL detector (Ultralytics) and export ONNX + manifest",
        description=(
            "Train YOLOv8 on a YOLO dataset and export it to ONNX with a fixed rectangular input plus a JSON "
            "manifest. --classes single merges every class into one 'ptl' (housing) class, the paper's "
            "single-class detector whose boxes HSV pixel counting classifies; --classes multi keeps the "
            "dataset's classes (red, green), the single-shot baseline. Without --weights the network is "
            "built from yolov8n.yaml (random init; nothing is downloaded)."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    add_out(p, contents="MODEL.onnx, MODEL.json, MODEL.pt, results/ (complete or not at all)")
    add_overwrite(p)
    add_json(p)
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue an interrupted training of the same --out (Ctrl-C or a killed process leaves its "
        "temporary folder .OUT.tmp-* beside --out, with the last finished epoch); give the same options",
    )
    p.add_argument(
        "--data",
        action="append",
        required=True,
        metavar="YAML[:TAKE]",
        help="Ultralytics data YAML (train/val[/test], names). Repeat it to train on a mix, e.g. real photos "
        "and the synthetic world: --data real/data.yaml --data synth/single/data.yaml:800; TAKE is the "
        "number (> 1) or share (0-1] of that set's train images, a seeded sample. Light classes of any "
        "naming (redlight, walk, ...) become ptl (single) or red/green (multi); others (crosswalk) are "
        "dropped. See docs/vision.md",
    )
    p.add_argument("--classes", choices=("single", "multi"), default="single", help="detector kind")
    p.add_argument(
        "--weights",
        type=Path,
        default=None,
        help="a checkpoint to fine-tune: a .pt, or an avtl detector .onnx (the shipped "
        "models/ptl-detector-single.onnx) whose weights are rebuilt into one (default: from scratch)",
    )
    p.add_argument(
        "--augment",
        choices=("ultralytics", "street"),
        default="ultralytics",
        help="ultralytics: its own mosaic, scale, flip and HSV jitter; street: also motion/defocus blur, "
        "noise, JPEG 35-95, contrast and gamma, so renders and phone photos look alike",
    )
    p.add_argument("--model", default="yolov8n.yaml", help="architecture YAML when training from scratch")
    p.add_argument("--epochs", type=ranged(int, 1, 10000), default=20, metavar="N", help="training epochs")
    p.add_argument(
        "--time",
        type=ranged(float, 0.0, 1000.0, lo_open=True),
        default=None,
        metavar="HOURS",
        help="train for this many hours instead of --epochs (Ultralytics re-plans epochs after the first); "
        "the manifest records the epochs run, which --epochs reproduces",
    )
    p.add_argument(
        "--imgsz",
        type=ranged(int, 32, 4096),
        default=320,
        metavar="PX",
        help="training image size (long side)",
    )
    p.add_argument("--batch", type=ranged(int, 1, 4096), default=16, metavar="N", help="batch size")
    p.add_argument(
        "--workers", type=ranged(int, 0, 256), default=2, metavar="N", help="data loader worker processes"
    )
    add_threads(p, help="torch CPU intra-op threads, >= 1 (default: all cores)")
    p.add_argument("--device", default="cpu", help="'cpu' or a CUDA device id such as 0")
    p.add_argument(
        "--fraction",
        type=ranged(float, 0.0, lo_open=True),
        default=1.0,
        help="part of the train split to use: a ratio (0-1] or, when > 1, a number of images (the first N)",
    )
    p.add_argument(
        "--scale-matched",
        action="store_true",
        help="train on windows of the images reduced to the run-time scale of --export-size (so small "
        "housings keep the size the exported detector sees while training at --imgsz); see docs/vision.md",
    )
    p.add_argument(
        "--final-val",
        default="val,test",
        help="splits to validate the best checkpoint on after training (comma-separated; '' for none)",
    )
    p.add_argument("--no-val", action="store_true", help="validate only after the last epoch (faster)")
    p.add_argument(
        "--export-size", default="384x640", help="ONNX input HEIGHTxWIDTH (16:9 video fits 384x640)"
    )
    p.add_argument("--opset", type=ranged(int, 7, 30), default=17, metavar="N", help="ONNX opset")
    p.add_argument(
        "--warmup-epochs",
        type=ranged(float, 0.0),
        default=3.0,
        metavar="N",
        help="learning-rate warm-up epochs",
    )
    p.add_argument(
        "--close-mosaic",
        type=ranged(int, 0),
        default=5,
        metavar="N",
        help="turn mosaic off for the last N epochs",
    )
    p.add_argument("--cache", action="store_true", help="cache decoded images in RAM")
    p.add_argument("--name", default=None, help="model name (default ptl-detector-single / -multi)")
    add_seed(p)
    p.set_defaults(func=run)


def _parse_size(text: str) -> tuple[int, int]:
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError as exc:
        raise ValueError(f"--export-size must look like 384x640, got {text!r}") from exc
    if h % 32 or w % 32:
        raise ValueError(f"--export-size {text}: both sides must be multiples of 32 (YOLOv8 stride)")
    return h, w


def run(args) -> int:
    from avtl.app.train import train_detector
    from avtl.train.detector import DetectorTrainConfig
    from avtl.train.mix import MixSource

    h, w = _parse_size(args.export_size)
    sources = [MixSource.parse(d) for d in args.data]
    mixed = len(sources) > 1 or sources[0].take != 1.0
    fraction: float | int = int(args.fraction) if args.fraction > 1 else float(args.fraction)
    cfg = DetectorTrainConfig(
        data=sources[0].data,
        mix=tuple(sources) if mixed else (),
        augment=args.augment,
        kind=args.classes,
        out=args.out,
        name=args.name,
        weights=args.weights,
        model_yaml=args.model,
        epochs=args.epochs,
        imgsz=args.imgsz,
        batch=args.batch,
        seed=args.seed,
        workers=args.workers,
        threads=args.threads,
        device=args.device,
        fraction=fraction,
        val_each_epoch=not args.no_val,
        export_height=h,
        export_width=w,
        opset=args.opset,
        close_mosaic=args.close_mosaic,
        cache="ram" if args.cache else False,
        scale_matched=args.scale_matched,
        time_hours=args.time,
        extra={"warmup_epochs": args.warmup_epochs},
        final_val_splits=tuple(x for x in args.final_val.split(",") if x),
    )
    command = "avtl " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    from avtl.app.train import TrainingInterrupted

    try:
        result = train_detector(
            cfg, overwrite=args.overwrite, command=command, progress=progress, resume=args.resume
        )
    except TrainingInterrupted as stop:
        print(
            f"avtl train detector: interrupted; the epochs done are kept in {stop.staging}: run the same "
            "command with --resume to continue",
            file=sys.stderr,
        )
        return 130
    if args.json:
        import json

        paths = {k: str(getattr(result, k)) for k in ("onnx", "manifest", "weights", "results_dir")}
        print(json.dumps({**paths, "metrics": result.metrics}, indent=2))
        return 0
    print(f"ONNX:      {result.onnx}")
    print(f"manifest:  {result.manifest}")
    print(f"weights:   {result.weights}")
    print(f"plots:     {result.results_dir}")
    for split, m in result.metrics.items():
        print(f"{split}: " + ", ".join(f"{k} {v:.3f}" for k, v in m.items()))
    return 0
