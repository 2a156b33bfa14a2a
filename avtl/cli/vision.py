"""``avtl vision evaluate | hue-histogram | classify-crops``: the vision path's evaluation and calibration."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from avtl.cli.common import progress

SOURCE_HELP = (
    "a YOLO data.yaml, a VOC folder (*.xml beside images) or a folder of labelled videos "
    "(NAME.mp4 + NAME.labels.csv + NAME.boxes.csv)"
)


def _add_profile_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--ranges",
        action="append",
        default=None,
        metavar="FILE|NAME",
        help="colour profile (JSON/YAML from hue-histogram --write-config, or a built-in name: paper-au, "
        "north-america); repeat to compare several (default: paper-au, the paper's hue-only ranges, and "
        "default, the same hues counting only pixels with S>=60 and V>=80)",
    )
    p.add_argument(
        "--floor",
        default=None,
        metavar="S,V",
        help="also evaluate each profile with saturation >= S and value >= V (e.g. 60,80)",
    )
    p.add_argument(
        "--min-pixels", type=int, default=1, help="fewest coloured pixels for a decision (paper: 1)"
    )


def _add_video_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--stride", type=int, default=1, help="labelled videos: every Nth frame")
    p.add_argument(
        "--condition",
        default="stationary",
        help="labelled videos: condition to keep (stationary, occluded, moving, or 'all')",
    )
    p.add_argument(
        "--min-visible",
        type=float,
        default=1.0,
        help="labelled videos: smallest unoccluded fraction of the housing box to keep a frame",
    )
    p.add_argument(
        "--skip-dark",
        action="store_true",
        help="labelled videos: leave out frames whose housing shows no lit aspect (clearance flash-off)",
    )


def register(subparsers) -> None:
    fmt = argparse.ArgumentDefaultsHelpFormatter
    ev = subparsers.add_parser(
        "evaluate",
        help="reproduce table vision_methods: single-class YOLO + HSV vs two-class YOLO, plus box metrics",
        description=(
            "Per-class and overall accuracy of single-class YOLO + HSV pixel counting and of the two-class "
            "(red/green) YOLO on every image or frame whose truth is red or green; no detection is "
            "'unavailable' and counts as wrong, as in the paper. Also each detector's precision, recall and "
            "mAP50 at IoU 0.5. Prints Markdown; --out writes report.json, table.md, accuracy.csv, "
            "detection.csv and items.csv (keys in docs/vision.md)."
        ),
        formatter_class=fmt,
    )
    ev.add_argument("sources", nargs="+", type=Path, metavar="SOURCE", help=SOURCE_HELP)
    ev.add_argument("--split", default="test", help="split of YOLO datasets")
    ev.add_argument("--single", default="ptl-detector-single", help="single-class detector (name or path)")
    ev.add_argument(
        "--multi", default="ptl-detector-multi", help="two-class detector (name or path; 'none' to skip)"
    )
    ev.add_argument("--conf", type=float, default=0.25, help="detector confidence threshold")
    ev.add_argument("--iou", type=float, default=0.45, help="NMS IoU threshold")
    ev.add_argument("--backend", choices=("onnxruntime", "openvino"), default="onnxruntime")
    ev.add_argument("--threads", type=int, default=None, help="inference threads")
    _add_profile_args(ev)
    _add_video_args(ev)
    ev.add_argument("--limit", type=int, default=None, help="at most N items per source")
    ev.add_argument("--no-box-metrics", action="store_true", help="skip precision/recall/mAP50")
    ev.add_argument("--out", type=Path, default=None, help="folder for report.json, table.md and CSVs")
    ev.set_defaults(func=run_evaluate)

    hh = subparsers.add_parser(
        "hue-histogram",
        help="averaged per-class hue histogram of PTL boxes (the paper's figure) and fitted hue ranges",
        description=(
            "Average the hue histograms of red and green PTL boxes (class-folder crops DIR/red, DIR/green, "
            "the labelled boxes of a YOLO/VOC dataset, or the ground-truth boxes of labelled videos), plot "
            "them and fit one hue range per class around its peak that excludes hues the other class has."
        ),
        formatter_class=fmt,
    )
    hh.add_argument("data", type=Path, help="class-folder crops, or " + SOURCE_HELP)
    hh.add_argument("--out", type=Path, required=True, help="PNG to write")
    hh.add_argument(
        "--write-config", type=Path, default=None, help="save the fitted profile (.json or .yaml)"
    )
    hh.add_argument("--split", default="train", help="split of YOLO datasets")
    hh.add_argument(
        "--detector",
        default=None,
        help="take the boxes from this single-class detector instead of the labels (as the paper did)",
    )
    hh.add_argument("--mass", type=float, default=0.9, help="share of a class's own hue mass a range holds")
    hh.add_argument("--s-min", type=int, default=0, help="count only pixels with saturation >= this")
    hh.add_argument("--v-min", type=int, default=0, help="count only pixels with value >= this")
    hh.add_argument(
        "--no-balance", action="store_true", help="do not truncate the larger class to the smaller"
    )
    hh.add_argument("--limit", type=int, default=None, help="at most N images / frames")
    _add_video_args(hh)
    hh.set_defaults(func=run_hue_histogram)

    cc = subparsers.add_parser(
        "classify-crops",
        help="HSV-classify class-folder crops (DIR/red, DIR/green) and print the accuracy",
        description="Classify every crop under DIR/red and DIR/green with HSV pixel counting.",
        formatter_class=fmt,
    )
    cc.add_argument("dir", type=Path, help="folder with red/ and green/ crop images")
    cc.add_argument("--ranges", default="default", metavar="FILE|NAME", help="colour profile")
    cc.add_argument("--min-pixels", type=int, default=1)
    cc.add_argument("--json", action="store_true", help="print JSON instead of a table")
    cc.set_defaults(func=run_classify_crops)


def _profiles(args) -> list:
    from avtl.core.hsv import DEFAULT_PROFILE
    from avtl.models.colour_profile import load_profile

    # Without --ranges: the paper's hue-only ranges and avtl's default (the same hues with a low S/V floor).
    specs = args.ranges or ["paper-au", "default"]
    profiles = []
    for spec in specs:
        p = DEFAULT_PROFILE if spec == "default" else load_profile(spec)
        profiles.append((Path(spec).stem if Path(spec).suffix else p.name, p))
    if args.floor:
        try:
            s_min, v_min = (int(v) for v in args.floor.split(","))
        except ValueError as exc:
            raise ValueError(f"--floor must be S,V such as 60,80, got {args.floor!r}") from exc
        profiles += [(f"{label}+S>={s_min},V>={v_min}", p.with_floor(s_min, v_min)) for label, p in profiles]
    return profiles


def _selection(args, limit=None):
    from avtl.evaluation.vision import VideoSelection

    if args.stride < 1:
        raise ValueError("--stride must be >= 1")
    return VideoSelection(
        stride=args.stride,
        condition=None if args.condition == "all" else args.condition,
        min_visible=args.min_visible,
        limit=limit,
        skip_dark=args.skip_dark,
    )


def run_evaluate(args) -> int:
    from avtl.evaluation.vision import (
        VisionMethods,
        evaluate_source,
        markdown_report,
        resolve_source,
        write_outputs,
    )
    from avtl.models.detector import OnnxDetector

    profiles = _profiles(args)
    single = OnnxDetector.load(
        args.single, conf=args.conf, iou=args.iou, backend=args.backend, threads=args.threads
    )
    multi = None
    if str(args.multi).lower() != "none":
        multi = OnnxDetector.load(
            args.multi, conf=args.conf, iou=args.iou, backend=args.backend, threads=args.threads
        )
    methods = VisionMethods(single, multi, profiles, args.min_pixels, not args.no_box_metrics)
    sel = _selection(args, args.limit)
    sections, all_rows = [], []
    for src in args.sources:
        name, kind, items, count = resolve_source(src, args.split, sel, args.limit)
        section, rows = evaluate_source(name, kind, items, count, methods, progress)
        section["path"] = str(src)
        sections.append(section)
        all_rows += rows
    report = {
        "sources": sections,
        "settings": {
            "single": str(single.onnx_path),
            "multi": str(multi.onnx_path) if multi else None,
            "single_input": list(single.input_size),
            "multi_input": list(multi.input_size) if multi else None,
            "conf": args.conf,
            "nms_iou": args.iou,
            "match_iou": 0.5,
            "backend": args.backend,
            "min_pixels": args.min_pixels,
            "profiles": {label: p.to_dict() for label, p in profiles},
            "split": args.split,
            "video": {
                "stride": sel.stride,
                "condition": sel.condition,
                "min_visible": sel.min_visible,
                "skip_dark": sel.skip_dark,
            },
            "limit": args.limit,
            "unavailable_counts_as_wrong": True,
        },
    }
    print(markdown_report(report))
    if args.out:
        paths = write_outputs(args.out, report, all_rows)
        print(f"wrote {', '.join(str(p) for p in paths.values())}", file=sys.stderr)
    return 0


def run_hue_histogram(args) -> int:
    from avtl.core.hsv import PAPER_PROFILE
    from avtl.core.hue import fit_profile
    from avtl.evaluation.vision import crops_from_source, plot_hue_histograms
    from avtl.models.colour_profile import save_profile
    from avtl.models.detector import OnnxDetector

    detector = OnnxDetector.load(args.detector, classes=None) if args.detector else None
    crops = crops_from_source(args.data, args.split, _selection(args), detector, args.limit, progress)
    profile, hists, used = fit_profile(
        crops, mass=args.mass, s_min=args.s_min, v_min=args.v_min, balance=not args.no_balance
    )
    title = f"Averaged hue histogram of red and green PTL boxes: {args.data.name}"
    plot_hue_histograms(hists, args.out, profile, used, title=title, reference=PAPER_PROFILE)
    for c, ranges in profile.classes.items():
        print(f"{c}: " + ", ".join(f"hue {r.lo}-{r.hi}" for r in ranges) + f"  ({used[c]} boxes)")
    print(f"figure: {args.out}")
    if args.write_config:
        save_profile(args.write_config, profile)
        print(f"profile: {args.write_config}")
    return 0


def run_classify_crops(args) -> int:
    import cv2

    from avtl.core.hsv import DEFAULT_PROFILE, HSVStateClassifier
    from avtl.core.types import LightState
    from avtl.evaluation.vision import StateTally, class_folder_files
    from avtl.models.colour_profile import load_profile

    profile = DEFAULT_PROFILE if args.ranges == "default" else load_profile(args.ranges)
    clf = HSVStateClassifier(profile, args.min_pixels)
    files = [(p, c) for p, c in class_folder_files(args.dir) if c in ("red", "green")]
    if not files:
        raise FileNotFoundError(f"no images under {args.dir}/red or {args.dir}/green")
    tally = StateTally()
    for path, cls in progress(files, desc="crops", unit="img"):
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if img is None:
            raise ValueError(f"cannot read image {path}")
        tally.add(LightState(cls), clf.classify(img).state)
    summary = tally.summary()
    if args.json:
        print(json.dumps({"profile": profile.to_dict(), "accuracy": summary}, indent=2))
        return 0
    print(f"profile: {profile.name}")
    print("| class | n | correct | unavailable | accuracy |\n|---|---|---|---|---|")
    for cls, v in summary.items():
        acc = "-" if v["accuracy"] is None else f"{100 * v['accuracy']:.1f}%"
        print(f"| {cls} | {v['n']} | {v['correct']} | {v['unavailable']} | {acc} |")
    return 0
