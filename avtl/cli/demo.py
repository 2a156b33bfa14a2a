"""``avtl demo --out DIR``: the whole job on the shipped models, from a fresh clone with only the runtime.

Generates a short synthetic suite (one clip per condition), runs the streaming pipeline on each, prints the
paper's three tables and writes, per clip, the decisions, the annotated video and the timeline.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from avtl.cli.common import add_seed, progress
from avtl.cli.run import add_pipeline_options, config_from_args, models_from_args, run_one

CONDITIONS = ("stationary", "occluded", "moving")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "demo",
        help="generate a short synthetic suite, run the pipeline, print the paper's three tables",
        description=(
            "On the shipped models: generate one synthetic crossing clip per condition (stationary, "
            "occluded, moving), run the audio-visual pipeline on each and print the paper's tables "
            "(cross_a/b/c) with vision-only, audio-only, feature- and decision-level fusion and the "
            "beyond-paper stages. Writes the clips, decisions, annotated videos, timelines and report into "
            "--out."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--out", type=Path, default=Path("demo-output"), help="output folder")
    p.add_argument("--seconds", type=float, default=20.0, help="length of each clip")
    p.add_argument("--width", type=int, default=1280, help="clip width")
    p.add_argument("--height", type=int, default=720, help="clip height")
    p.add_argument("--no-video", action="store_true", help="skip the annotated videos")
    add_seed(p, default=7)
    add_pipeline_options(p)
    p.set_defaults(func=_run)


def _run(args) -> int:
    from avtl.evaluation.fusion import FusionEvaluator, markdown_tables, write_report
    from avtl.synth.video import generate_video

    out: Path = args.out
    suite = out / "suite"
    suite.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    models = models_from_args(args)
    config = config_from_args(args, keep_frames=not args.no_video)
    clips = []
    for k, cond in enumerate(CONDITIONS):
        n_frames = int(args.seconds * 30)
        bar = progress(total=n_frames, desc=f"generating {cond} clip", unit="frame")
        res = generate_video(
            suite / f"{cond}.mp4",
            cond,
            args.seconds,
            args.seed + k,
            width=args.width,
            height=args.height,
            on_frame=lambda i, b=bar: b.update(1),
        )
        bar.close()
        clips.append((cond, res))
    t_gen = time.perf_counter() - t0

    from avtl.datasets.labelled_video import read_boxes, read_labels

    ev = FusionEvaluator()
    for cond, res in clips:
        labels = read_labels(res.labels_path)
        boxes = read_boxes(res.boxes_path) if args.detector == "gt" else None
        summary = run_one(
            res.video_path,
            out / cond,
            models,
            config,
            labels,
            boxes,
            overlapped=not args.sequential,
            write_video=not args.no_video,
            video_width=min(args.width, 1280),
            title=f"{cond} (demo)",
        )
        decisions = summary.pop("_decisions")
        ev.add_video(cond, decisions, labels, summary["wall_s"])
    report = ev.report(
        {
            "config": config.to_dict(),
            "models": models.names,
            "demo": {
                "seconds_per_clip": args.seconds,
                "width": args.width,
                "height": args.height,
                "seed": args.seed,
                "generation_s": round(t_gen, 1),
                "total_s": round(time.perf_counter() - t0, 1),
            },
        }
    )
    files = write_report(out, report)
    (out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    print(markdown_tables(report))
    print(
        f"demo done in {report['demo']['total_s']} s (clip generation {report['demo']['generation_s']} s). "
        f"Report: {files['md']}; decisions, annotated.mp4 and timeline.png in {out}/<condition>/"
    )
    return 0
