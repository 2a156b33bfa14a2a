"""``avtl vision evaluate | hue-histogram | classify-crops``: the vision path's evaluation and calibration."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from avtl.cli.common import progress
from avtl.core.constants import DETECTOR_BACKENDS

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
    ev.add_argument(
        "--backend",
        choices=DETECTOR_BACKENDS,
        default="auto",
        help="detector backend (auto: openvino-bf16 on AMX CPUs with OpenVINO, else onnxruntime)",
    )
    ev.add_argument("--threads", type=int, default=None, help="inference threads")
    _add_profile_args(ev)
    _add_video_args(ev)
    ev.add_argument("--limit", type=int, default=None, help="at most N items per source")
    ev.add_argument("--no-box-metrics", action="store_true", help="skip precision/recall/mAP50")
    ev.add_argument("--out", type=Path, default=None, help="folder for report.json, table.md and CSVs")
    ev.set_defaults(func=run_evaluate)

    hh = subparsers.add_parser(
        "hue-histogram",
        help="per-class hue histogram of PTL boxes (the paper's figure) and a calibrated colour profile",
        description=(
            "Average the hue histograms of red and green PTL boxes (class-folder crops DIR/red, DIR/green, "
            "the labelled boxes of a YOLO/VOC dataset, whose class names may be red/green, redlight/"
            "greenlight, walk/dont_walk..., or the ground-truth boxes of labelled videos) and plot them. "
            "With --write-config, calibrate a colour profile: hue ranges and saturation/value floors chosen "
            "together by K-fold cross-validated crop accuracy (unavailable counts as wrong), written only "
            "when it beats the start profile on the held-out folds (else the start profile, "
            "unchanged, and why); OUT/calibration.json records the accuracies and the reason."
        ),
        formatter_class=fmt,
    )
    hh.add_argument("data", type=Path, help="class-folder crops, or " + SOURCE_HELP)
    hh.add_argument(
        "--out",
        type=Path,
        required=True,
        help="output folder (hue-histogram.png, calibration.json); a NAME.png is taken as the figure's path "
        "and the rest is written beside it",
    )
    hh.add_argument(
        "--write-config",
        type=Path,
        nargs="?",
        const=Path("profile.json"),
        default=None,
        metavar="FILE",
        help="calibrate and save the profile (.json or .yaml; a bare name goes into the output folder; "
        "default name profile.json)",
    )
    hh.add_argument("--split", default="train", help="split of YOLO datasets to calibrate on")
    hh.add_argument(
        "--score-split",
        default=None,
        metavar="SPLIT",
        help="YOLO datasets: also score the start, paper, hue-only and calibrated profiles on this split "
        "(e.g. test) and write score.json",
    )
    hh.add_argument(
        "--start",
        default="default",
        metavar="FILE|NAME",
        help="profile the calibration starts from and must beat (paper-au, default, north-america or a file)",
    )
    hh.add_argument("--folds", type=int, default=5, help="cross-validation folds")
    hh.add_argument("--seed", type=int, default=0, help="seed of the fold assignment")
    hh.add_argument("--min-pixels", type=int, default=1, help="fewest coloured pixels for a decision")
    hh.add_argument(
        "--hue-only",
        action="store_true",
        help="write the old fit instead: hue ranges only, read off the histograms (no floors, no "
        "cross-validation)",
    )
    hh.add_argument(
        "--detector",
        default=None,
        help="take the boxes from this single-class detector instead of the labels (as the paper did)",
    )
    hh.add_argument("--mass", type=float, default=0.9, help="hue-only fit: share of a class's own hue mass")
    hh.add_argument("--s-min", type=int, default=0, help="histogram / hue-only fit: pixels with S >= this")
    hh.add_argument("--v-min", type=int, default=0, help="histogram / hue-only fit: pixels with V >= this")
    hh.add_argument(
        "--no-balance", action="store_true", help="histogram: do not truncate the larger class to the smaller"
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


def _labelled_crops(args, split: str) -> tuple[list, list[str], list | None]:
    """Crops, their states and (YOLO sets) their source-photo keys (a photo's copies share one fold)."""
    from avtl.datasets.class_names import has_light_classes, yolo_light_crops

    src = Path(args.data)
    if args.detector is None and src.is_file() and src.suffix in (".yaml", ".yml") and has_light_classes(src):
        got = list(yolo_light_crops(src, split, args.limit, progress))
        return [c for c, _, _ in got], [s for _, s, _ in got], [g for _, _, g in got]
    from avtl.evaluation.vision import crops_from_source
    from avtl.models.detector import OnnxDetector

    detector = OnnxDetector.load(args.detector, classes=None) if args.detector else None
    got = list(crops_from_source(src, split, _selection(args), detector, args.limit, progress))
    return [c for c, _ in got], [s for _, s in got], None


def _output_paths(out: Path) -> tuple[Path, Path]:
    """(figure, folder for the other files) for --out FOLDER or --out NAME.png."""
    if out.suffix.lower() == ".png":
        return out, out.parent
    return out / "hue-histogram.png", out


def run_hue_histogram(args) -> int:
    from avtl.core.calibration import calibrate_profile, profile_accuracy
    from avtl.core.hsv import DEFAULT_PROFILE, PAPER_PROFILE
    from avtl.core.hue import class_hue_histograms, fit_profile
    from avtl.evaluation.vision import plot_hue_histograms
    from avtl.models.colour_profile import load_profile, save_profile

    figure, folder = _output_paths(args.out)
    start = DEFAULT_PROFILE if args.start == "default" else load_profile(args.start)
    crops, states, groups = _labelled_crops(args, args.split)
    if not crops:
        raise ValueError(f"{args.data}: no red or green boxes in split {args.split!r}")
    pairs = list(zip(crops, states, strict=True))
    hists, used = class_hue_histograms(pairs, ("red", "green"), args.s_min, args.v_min, not args.no_balance)
    hue_only = None
    try:
        hue_only, _, _ = fit_profile(
            pairs,
            mass=args.mass,
            s_min=args.s_min,
            v_min=args.v_min,
            balance=not args.no_balance,
            name="hue-only",
        )
    except ValueError as exc:
        print(f"hue-only fit: {exc}", file=sys.stderr)
    calibration = None
    written = None
    if args.write_config and not args.hue_only:
        calibration = calibrate_profile(
            crops, states, start, folds=args.folds, seed=args.seed, groups=groups, min_pixels=args.min_pixels
        )
        written = calibration.profile
    elif args.write_config:
        if hue_only is None:
            raise ValueError("the hue-only fit failed (see above); drop --hue-only to calibrate instead")
        written = hue_only
    shown = written or hue_only
    title = f"Averaged hue histogram of red and green PTL boxes: {args.data.name}"
    plot_hue_histograms(hists, figure, shown, used, title=title, reference=PAPER_PROFILE)
    n = {c: states.count(c) for c in ("red", "green")}
    print(f"{n['red']} red and {n['green']} green boxes from {args.data} ({args.split})")
    if hue_only is not None:
        for c, ranges in hue_only.classes.items():
            print(f"hue-only fit {c}: " + ", ".join(f"hue {r.lo}-{r.hi}" for r in ranges))
    folder.mkdir(parents=True, exist_ok=True)
    if calibration is not None:
        c = calibration
        if c.cv_accuracy is not None:
            print(
                f"{c.folds}-fold held-out crop accuracy: calibrated {c.cv_accuracy:.3f}, "
                f"start {start.name!r} {c.start_cv_accuracy:.3f} (unavailable counts as wrong)"
            )
        print(("calibrated: " if c.improved else "kept the start profile: ") + c.reason)
        for cls, ranges in written.classes.items():
            print(f"  {cls}: " + ", ".join(f"hue {r.lo}-{r.hi}, S>={r.s_min}, V>={r.v_min}" for r in ranges))
        (folder / "calibration.json").write_text(json.dumps(c.to_dict(), indent=2) + "\n")
        print(f"calibration: {folder / 'calibration.json'}")
    if args.score_split:
        score_crops, score_states, _ = _labelled_crops(args, args.score_split)
        candidates = {"paper-au": PAPER_PROFILE, "default": DEFAULT_PROFILE, f"start ({start.name})": start}
        if hue_only is not None:
            candidates["hue-only fit"] = hue_only
        if calibration is not None and calibration.fitted is not None:
            candidates["calibrated fit"] = calibration.fitted
        if written is not None:
            candidates["written"] = written
        scores = {
            label: profile_accuracy(score_crops, score_states, p, args.min_pixels)
            for label, p in candidates.items()
        }
        ns = {c: score_states.count(c) for c in ("red", "green")}
        print(f"\ncrop accuracy on {args.score_split} ({ns['red']} red, {ns['green']} green crops):")
        print("| profile | accuracy |\n|---|---|")
        for label, acc in scores.items():
            print(f"| {label} | {100 * acc:.1f}% |")
        report = {
            "split": args.score_split,
            "n_crops": ns,
            "accuracy": scores,
            "profiles": {label: p.to_dict() for label, p in candidates.items()},
        }
        (folder / "score.json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"figure: {figure}")
    if args.write_config:
        target = args.write_config if args.write_config.parent != Path(".") else folder / args.write_config
        save_profile(target, written)
        print(f"profile: {target}")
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
