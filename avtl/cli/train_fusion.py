"""``avtl train fusion``: the feature-level fusion Random Forest (ONNX + manifest)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from avtl.cli.common import add_seed, progress


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "fusion",
        help="train the feature-level fusion model ([P_red, P_green] + 24 MFCC Random Forest)",
        description=(
            "Train the paper's feature-level fusion model: MFCC windows of the handheld recordings paired by "
            "class with [P_red, P_green] of the ImVisible-like image set (no-PTL images as [0, 0]); "
            "exports ONNX + JSON manifest. See docs/fusion.md for the pairing."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument(
        "--images", type=Path, required=True, help="image set (avtl synth images output or data.yaml)"
    )
    p.add_argument(
        "--audio", type=Path, required=True, help="handheld audio (red.wav/green.wav or class folders)"
    )
    p.add_argument("--out", type=Path, default=Path("models/fusion-rf.onnx"), help="output .onnx path")
    p.add_argument(
        "--detector",
        default="ptl-detector-single",
        help="detector for the image boxes (name or .onnx), or 'gt' for the ground-truth boxes",
    )
    p.add_argument("--detector-conf", type=float, default=0.25, help="detector confidence threshold")
    p.add_argument("--trees", type=int, default=100, help="number of trees")
    p.add_argument("--max-depth", type=int, default=20, help="maximum tree depth (0: unlimited)")
    p.add_argument("--min-samples-leaf", type=int, default=2)
    p.add_argument("--pairs-per-window", type=int, default=2, help="vision features paired with each window")
    p.add_argument(
        "--partial-fraction",
        type=float,
        default=0.25,
        help="share of pairs whose vision feature is scaled by k/4 (k=1..3) like a partly detected point",
    )
    p.add_argument("--max-images", type=int, default=None, help="use at most this many images per split")
    p.add_argument(
        "--max-audio-seconds", type=float, default=None, help="use at most this much audio per class"
    )
    p.add_argument(
        "--mfcc-summary",
        choices=("mean", "mean+std"),
        default="mean",
        help="audio part of the feature vector: the paper's 24 MFCC means, or means and standard deviations "
        "(the shipped audio classifier's configuration, more robust to the robot's own noise)",
    )
    p.add_argument("--n-mfcc", type=int, default=24, help="MFCC coefficients (the 0th is left out)")
    p.add_argument("--jobs", type=int, default=2, help="parallel jobs for the forest")
    add_seed(p)
    p.set_defaults(func=_run)


def _run(args) -> int:
    from avtl.core.mfcc import MfccConfig
    from avtl.train.fusion import train_fusion_model

    result = train_fusion_model(
        args.images,
        args.audio,
        args.out,
        seed=args.seed,
        detector=args.detector,
        detector_conf=args.detector_conf,
        n_estimators=args.trees,
        max_depth=args.max_depth or None,
        min_samples_leaf=args.min_samples_leaf,
        pairs_per_window=args.pairs_per_window,
        partial_fraction=args.partial_fraction,
        max_images=args.max_images,
        max_audio_seconds=args.max_audio_seconds,
        mfcc=MfccConfig(n_mfcc=args.n_mfcc, summary=args.mfcc_summary),
        n_jobs=args.jobs,
        progress=progress,
        command="avtl " + " ".join(sys.argv[1:]),
    )
    m = result.metrics
    print(f"wrote {result.onnx_path} and {result.manifest_path} ({result.n_train} training rows)")
    for key in ("val", "val_with_vision", "val_vision_zero", "val_audio_only_input"):
        b = m[key]
        acc = "n/a" if b["accuracy"] is None else f"{100 * b['accuracy']:.1f}%"
        print(f"  {key:22s} accuracy {acc} (n={b['n']})")
    print(json.dumps({"onnx_vs_sklearn_max_abs_diff": m["onnx_vs_sklearn_max_abs_diff"]}))
    return 0
