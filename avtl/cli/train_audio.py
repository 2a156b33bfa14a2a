"""``avtl train audio``: MFCC + Random Forest / k-NN audio classifier, exported to ONNX + manifest."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from avtl.cli.common import progress


def add_audio_data_args(p: argparse.ArgumentParser) -> None:
    """``--red/--green`` or ``--data`` and the per-class duration limit (shared with ``audio sweep``)."""
    p.add_argument("--red", type=Path, help="recording of red (DON'T WALK) sounds")
    p.add_argument("--green", type=Path, help="recording of green (WALK) sounds")
    p.add_argument(
        "--data",
        type=Path,
        help="folder with red.wav + green.wav (the paper's two-file layout) or red/ and green/ class folders",
    )
    p.add_argument(
        "--max-seconds",
        type=float,
        default=None,
        help="use at most this many seconds of audio per class (the first ones); all when not given",
    )
    p.add_argument("--sample-rate", type=int, default=16000, help="feature sample rate in Hz")


def crossing_groups_for(args, recordings):
    """``groups`` for ``--split crossings`` (read from the data's segments.csv), else None."""
    if getattr(args, "split", "blocks") != "crossings":
        return None
    from avtl.train.audio import read_crossing_groups

    folder = args.data if args.data is not None else Path(args.red).parent
    return read_crossing_groups(recordings, Path(folder) / "segments.csv")


def add_split_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--split",
        choices=("blocks", "crossings"),
        default="blocks",
        help="blocks: contiguous blocks per recording (or whole files); crossings: hold out whole crossings "
        "named in the data's segments.csv (written by 'avtl synth audio'), for both classes",
    )
    p.add_argument("--test-fraction", type=float, default=0.3, help="held-out fraction (0.3 as in the paper)")
    p.add_argument("--blocks", type=int, default=10, help="contiguous blocks per recording for the split")
    p.add_argument(
        "--guard-s",
        type=float,
        default=1.0,
        help="seconds dropped on both sides of each train/test boundary",
    )


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "audio",
        help="train the MFCC audio classifier (RF or k-NN) and export ONNX + manifest",
        description=(
            "Train the paper's audio classifier: non-overlapping audio frames, MFCC features "
            "(0th coefficient left out), Random Forest or k-NN, a leakage-free 70/30 split (whole files, "
            "or contiguous blocks with guard gaps). Prints per-class accuracy and the confusion matrix "
            "and writes MODEL.onnx + MODEL.json."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    add_audio_data_args(p)
    p.add_argument("--classifier", choices=("rf", "knn"), default="rf", help="Random Forest or k-NN")
    p.add_argument("--frame-ms", type=float, default=250.0, help="audio frame length in ms")
    p.add_argument("--n-mfcc", type=int, default=24, help="number of MFCC (c1..cN unless --include-c0)")
    p.add_argument(
        "--deltas", type=int, choices=(0, 1, 2), default=0, help="0 none, 1 delta, 2 delta + delta-delta"
    )
    p.add_argument("--include-c0", action="store_true", help="keep the 0th coefficient (loudness)")
    p.add_argument(
        "--summary", choices=("mean", "mean+std"), default="mean", help="how windows are summarised per frame"
    )
    p.add_argument("--n-mels", type=int, default=40, help="mel filters")
    p.add_argument("--n-estimators", type=int, default=100, help="RF trees")
    p.add_argument("--max-depth", type=int, default=16, help="RF maximum tree depth (0 = unlimited)")
    p.add_argument("--min-samples-leaf", type=int, default=2, help="RF minimum samples per leaf")
    p.add_argument("--neighbors", type=int, default=5, help="k for k-NN")
    p.add_argument("--jobs", type=int, default=2, help="cores for fitting")
    add_split_args(p)
    p.add_argument("--seed", type=int, default=0, help="random seed (split and classifier)")
    p.add_argument(
        "--out", type=Path, required=True, help="output MODEL.onnx (MODEL.json is written beside it)"
    )
    p.add_argument("--json", action="store_true", help="print the metrics as JSON instead of text")
    p.set_defaults(func=run)


def run(args) -> int:
    import sys

    from avtl.core.mfcc import MfccConfig
    from avtl.train.audio import format_metrics, load_recordings, train_audio_model

    config = MfccConfig(
        sample_rate=args.sample_rate,
        n_mfcc=args.n_mfcc,
        include_c0=args.include_c0,
        n_mels=args.n_mels,
        deltas=args.deltas,
        summary=args.summary,
    )
    recordings = load_recordings(args.red, args.green, args.data, args.sample_rate, args.max_seconds)
    if args.classifier == "rf":
        params = {
            "n_estimators": args.n_estimators,
            "max_depth": args.max_depth or None,
            "min_samples_leaf": args.min_samples_leaf,
            "n_jobs": args.jobs,
        }
    else:
        params = {"n_neighbors": args.neighbors, "n_jobs": args.jobs}
    data = {
        "red": str(args.red) if args.red else None,
        "green": str(args.green) if args.green else None,
        "data": str(args.data) if args.data else None,
        "max_seconds_per_class": args.max_seconds,
        "seconds": {
            c: round(sum(r.duration_s for r in recordings if r.label == c), 3) for c in ("red", "green")
        },
        "recordings": [r.source for r in recordings],
    }
    with progress(desc="MFCC frames", unit="frame", total=0) as bar:
        result = train_audio_model(
            recordings,
            config,
            frame_s=args.frame_ms / 1000.0,
            classifier=args.classifier,
            seed=args.seed,
            out=args.out,
            test_fraction=args.test_fraction,
            n_blocks=args.blocks,
            guard_s=args.guard_s,
            classifier_params=params,
            groups=crossing_groups_for(args, recordings),
            data_description=data,
            command="avtl " + " ".join(sys.argv[1:]),
            progress=bar,
        )
    if args.json:
        print(json.dumps(result.metrics, indent=2))
        return 0
    split = result.metrics["split"]
    print(
        f"{args.classifier} on {config.n_features} features ({config.n_mfcc} MFCC, deltas={config.deltas}, "
        f"{config.summary}), {args.frame_ms:g} ms frames; split {split['mode']}, "
        f"train {split['train']}, test {split['test']}"
    )
    print(format_metrics(result.metrics["train"], "train"))
    print(format_metrics(result.metrics["test"], "test (held out)"))
    print(f"ONNX vs scikit-learn max |dp| on the test frames: {result.onnx_max_abs_diff:.2e}")
    print(f"wrote {result.onnx_path} and {result.manifest_path}")
    return 0
