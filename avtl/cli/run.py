"""``avtl run VIDEO --out DIR``: the streaming pipeline on one video: decisions, annotated MP4, timeline.

The pipeline options (``add_pipeline_options``, ``models_from_args``, ``config_from_args``) are shared by
``avtl evaluate`` and ``avtl demo``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from avtl.cli.common import progress

PRIMARY_CHOICES = (
    "feature",
    "decision",
    "vision",
    "audio",
    "feature+temporal",
    "decision+temporal",
    "feature+abstain",
    "decision+abstain",
)


def add_pipeline_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("models")
    g.add_argument(
        "--detector",
        default="ptl-detector-single",
        help="PTL detector (shipped name or .onnx); 'gt': the video's ground-truth boxes; 'none': audio only",
    )
    g.add_argument("--audio-model", default="audio-rf-au", help="audio classifier (name or .onnx; 'none')")
    g.add_argument(
        "--fusion-model", default="fusion-rf", help="feature-level fusion model (name or .onnx; 'none')"
    )
    g.add_argument("--conf", type=float, default=0.25, help="detector confidence threshold")
    g.add_argument(
        "--backend", choices=("onnxruntime", "openvino"), default="onnxruntime", help="detector backend"
    )
    g.add_argument("--hsv-profile", default=None, help="colour profile file (JSON/YAML) for the HSV step")
    g.add_argument(
        "--threads", type=int, default=None, help="detector intra-op threads (default AVTL_THREADS)"
    )
    s = p.add_argument_group("data points and stages")
    s.add_argument("--point-ms", type=float, default=250.0, help="data point length in ms (the audio frame)")
    s.add_argument(
        "--frames",
        choices=("paper", "all"),
        default="paper",
        help="frame selection: 'paper': every other of the first floor(point*fps) frames; 'all': every one",
    )
    s.add_argument("--stride", type=int, default=None, help="analyse every N-th eligible frame (overrides)")
    s.add_argument(
        "--primary", choices=PRIMARY_CHOICES, default="feature", help="method whose answer is 'state'"
    )
    s.add_argument("--no-temporal", action="store_true", help="switch off the light-cycle temporal filter")
    s.add_argument("--no-abstain", action="store_true", help="switch off the abstain-on-conflict rule")
    s.add_argument("--no-onset", action="store_true", help="switch off the walk-onset alert detector")
    s.add_argument("--sequential", action="store_true", help="decode and analyse in one thread (no overlap)")


def model_kwargs_from_args(args) -> dict:
    return {
        "detector": args.detector,
        "audio": args.audio_model,
        "fusion": args.fusion_model,
        "detector_conf": args.conf,
        "detector_backend": args.backend,
        "hsv_profile": args.hsv_profile,
        "threads": args.threads,
    }


def models_from_args(args):
    from avtl.pipeline.runner import Models

    return Models.load(**model_kwargs_from_args(args))


def config_from_args(args, keep_frames: bool = False):
    from avtl.pipeline.stream import PipelineConfig

    return PipelineConfig(
        point_s=args.point_ms / 1000.0,
        policy=args.frames,
        stride=args.stride,
        primary=args.primary,
        temporal=not args.no_temporal,
        abstain=not args.no_abstain,
        onset=not args.no_onset,
        keep_frames=keep_frames,
    )


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "run",
        help="run the audio-visual pipeline on a video: decisions, annotated MP4, timeline",
        description=(
            "Stream VIDEO through the pipeline (250 ms data points; vision, audio, feature- and "
            "decision-level fusion and the beyond-paper stages) and write decisions.csv, decisions.jsonl, "
            "annotated.mp4, timeline.png and summary.json into --out. Labels (NAME.labels.csv beside the "
            "video, or --labels) add the ground truth to the timeline and accuracies to the summary."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("video", type=Path, help="video file (anything ffmpeg reads)")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument(
        "--labels", type=Path, default=None, help="labels CSV (default: NAME.labels.csv if present)"
    )
    p.add_argument("--no-video", action="store_true", help="do not write the annotated MP4")
    p.add_argument("--video-width", type=int, default=1280, help="width of the annotated MP4")
    add_pipeline_options(p)
    p.set_defaults(func=_run)


def _labels_for(video: Path, labels: Path | None):
    from avtl.datasets.labelled_video import boxes_path_for, labels_path_for, read_boxes, read_labels

    lp = labels or labels_path_for(video)
    intervals = read_labels(lp) if Path(lp).is_file() else None
    bp = boxes_path_for(video)
    boxes = read_boxes(bp) if Path(bp).is_file() else None
    return intervals, boxes


def run_one(
    video: Path,
    out: Path,
    models,
    config,
    labels=None,
    boxes=None,
    overlapped=True,
    write_video=True,
    video_width=1280,
    title=None,
) -> dict:
    """Run, write every output for one video and return its summary."""
    import time

    from avtl.evaluation.fusion import FusionEvaluator
    from avtl.media import probe
    from avtl.pipeline.outputs import (
        plot_timeline,
        write_annotated_video,
        write_decisions_csv,
        write_decisions_jsonl,
    )
    from avtl.pipeline.runner import run_file

    out.mkdir(parents=True, exist_ok=True)
    info = probe(video)
    n_points = int(info.duration_s / config.point_s) if info.duration_s else None
    bar = progress(total=n_points, desc=f"{video.name}: data points", unit="pt")
    t0 = time.perf_counter()
    decisions = run_file(
        video, models, config, overlapped=overlapped, boxes=boxes, on_decision=lambda d: bar.update(1)
    )
    wall = time.perf_counter() - t0
    bar.close()
    paths = {
        "decisions_csv": str(write_decisions_csv(out / "decisions.csv", decisions)),
        "decisions_jsonl": str(write_decisions_jsonl(out / "decisions.jsonl", decisions)),
        "timeline": str(plot_timeline(out / "timeline.png", decisions, labels, title=title or video.name)),
    }
    if write_video and info.has_video:
        paths["annotated_video"] = str(
            write_annotated_video(
                video, out / "annotated.mp4", decisions, labels, out_width=video_width, progress=progress
            )
        )
    summary = {
        "video": str(video),
        "points": len(decisions),
        "wall_s": round(wall, 2),
        "media_s": info.duration_s,
        "realtime_factor": round(info.duration_s / wall, 2) if wall > 0 and info.duration_s else None,
        "config": config.to_dict(),
        "models": models.names,
        "outputs": paths,
    }
    if labels:
        ev = FusionEvaluator()
        ev.add_video(video.stem, decisions, labels, wall)
        summary["evaluation"] = ev.report()["conditions"]
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    summary["_decisions"] = decisions
    return summary


def _run(args) -> int:
    labels, boxes = _labels_for(args.video, args.labels)
    models = models_from_args(args)
    config = config_from_args(args, keep_frames=not args.no_video)
    summary = run_one(
        args.video,
        args.out,
        models,
        config,
        labels,
        boxes,
        overlapped=not args.sequential,
        write_video=not args.no_video,
        video_width=args.video_width,
    )
    decisions = summary.pop("_decisions")
    counts = {}
    for d in decisions:
        counts[str(d.state)] = counts.get(str(d.state), 0) + 1
    print(
        f"{len(decisions)} data points in {summary['wall_s']} s ({summary['realtime_factor']}x real time): "
        + ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
    )
    if labels:
        from avtl.evaluation.fusion import markdown_tables

        print(markdown_tables({"conditions": summary["evaluation"]}, with_paper=False))
    print(f"outputs in {args.out}")
    return 0
