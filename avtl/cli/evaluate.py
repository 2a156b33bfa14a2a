"""``avtl evaluate DIR``: the paper's tables (cross_a/b/c) per condition over a folder of labelled videos."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from avtl.cli.common import progress
from avtl.cli.run import add_pipeline_options, config_from_args, models_from_args


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "evaluate",
        help="score vision, audio, feature- and decision-level fusion (and extras) on labelled videos",
        description=(
            "Run the pipeline on every labelled video in DIR (NAME.mp4 + NAME.labels.csv) and print, per "
            "condition, the paper's table: green, red and overall accuracy and data-point counts for "
            "vision-only, audio-only, feature-level and decision-level fusion and each beyond-paper stage; "
            "unavailable counts as wrong. Writes report.md, report.csv and report.json (keys in "
            "docs/report-keys.md)."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("data", type=Path, help="folder of labelled videos")
    p.add_argument("--out", type=Path, default=Path("evaluate-output"), help="output folder")
    p.add_argument(
        "--straddle",
        choices=("exclude", "majority"),
        default="exclude",
        help="data points spanning a change of state: leave out, or score against the majority state",
    )
    p.add_argument("--limit", type=int, default=None, help="evaluate only the first N videos")
    p.add_argument("--jobs", type=int, default=1, help="videos processed in parallel (one process each)")
    p.add_argument("--save-decisions", action="store_true", help="write each video's decisions JSONL")
    p.add_argument("--timelines", action="store_true", help="write a timeline PNG per video")
    p.add_argument("--json", action="store_true", help="print report.json instead of the tables")
    add_pipeline_options(p)
    p.set_defaults(func=_run)


_WORKER: dict = {}


def _worker_init(model_args: dict, config) -> None:
    from avtl.pipeline.runner import Models

    _WORKER["models"] = Models.load(**model_args)
    _WORKER["config"] = config


def _worker_run(video: str, boxes_path: str | None, overlapped: bool):
    from avtl.datasets.labelled_video import read_boxes
    from avtl.pipeline.runner import run_file

    models = _WORKER["models"]
    boxes = read_boxes(boxes_path) if (boxes_path and models.names.get("detector") == "gt") else None
    return run_file(video, models, _WORKER["config"], overlapped=overlapped, boxes=boxes)


def evaluate_dir(
    data: Path,
    out: Path,
    models,
    config,
    straddle="exclude",
    limit=None,
    save_decisions=False,
    timelines=False,
    overlapped=True,
    jobs: int = 1,
    model_args: dict | None = None,
) -> dict:
    """Evaluate every labelled video under ``data`` (recursively). With ``jobs > 1`` videos run in worker
    processes that load the models from ``model_args`` (the keyword arguments of ``Models.load``)."""
    from avtl.datasets.labelled_video import find_labelled_videos
    from avtl.evaluation.fusion import evaluate_videos, write_report
    from avtl.pipeline.outputs import plot_timeline, write_decisions_jsonl
    from avtl.pipeline.runner import run_file

    videos = find_labelled_videos(data, recursive=True)
    if not videos:
        raise FileNotFoundError(f"{data}: no labelled videos (NAME.mp4 + NAME.labels.csv)")
    if limit:
        videos = videos[:limit]
    out.mkdir(parents=True, exist_ok=True)

    pool = None
    futures = {}
    if jobs > 1 and model_args is not None:
        from concurrent.futures import ProcessPoolExecutor

        pool = ProcessPoolExecutor(max_workers=jobs, initializer=_worker_init, initargs=(model_args, config))
        for lv in videos:
            futures[lv.video] = pool.submit(
                _worker_run, str(lv.video), str(lv.boxes) if lv.boxes else None, overlapped
            )

    def run_video(lv):
        if pool is not None:
            return futures[lv.video].result()
        boxes = lv.read_boxes() if models.names.get("detector") == "gt" else None
        return run_file(lv.video, models, config, overlapped=overlapped, boxes=boxes)

    def on_video(lv, decisions, labels, wall):
        if save_decisions:
            (out / "decisions").mkdir(exist_ok=True)
            write_decisions_jsonl(out / "decisions" / f"{lv.name}.jsonl", decisions)
        if timelines:
            (out / "timelines").mkdir(exist_ok=True)
            plot_timeline(out / "timelines" / f"{lv.name}.png", decisions, labels, title=lv.name)

    try:
        ev = evaluate_videos(videos, run_video, straddle=straddle, progress=progress, on_video=on_video)
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    report = ev.report({"data": str(data), "config": config.to_dict(), "models": models.names})
    report["files"] = {k: str(v) for k, v in write_report(out, report).items()}
    (out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    return report


def _run(args) -> int:
    from avtl.evaluation.fusion import markdown_tables

    models = models_from_args(args)
    config = config_from_args(args)
    report = evaluate_dir(
        args.data,
        args.out,
        models,
        config,
        args.straddle,
        args.limit,
        args.save_decisions,
        args.timelines,
        overlapped=not args.sequential,
    )
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(markdown_tables(report))
        print(f"report: {report['files']['md']}, {report['files']['csv']}, {report['files']['json']}")
    return 0
