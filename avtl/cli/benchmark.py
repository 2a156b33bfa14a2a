"""``avtl benchmark``: measured speeds of every stage and of the whole pipeline on this machine.

Stages: detector per frame (every shipped or given detector, i.e. each input size such as 384x640 and
192x320, each backend), HSV per box, MFCC per 250 ms clip, audio classifier per window, fusion model per
data point, the per-point fusion logic, and the whole streaming pipeline on a 1080p clip (frames per second,
real-time factor) with the paper's frame selection and with every frame. Nothing here is asserted: it is
measured and printed.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from avtl.cli.common import add_seed


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "benchmark",
        help="measure the speed of each stage and of the whole pipeline on a 1080p clip",
        description=__doc__.split("\n\n")[1].replace("\n", " "),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument(
        "--detector", action="append", default=None, help="detector(s) to time (default: all shipped)"
    )
    p.add_argument("--audio-model", default="audio-rf-au")
    p.add_argument("--fusion-model", default="fusion-rf")
    p.add_argument(
        "--video", type=Path, default=None, help="1080p clip for the pipeline (default: generate 10 s)"
    )
    p.add_argument("--seconds", type=float, default=10.0, help="length of the generated clip")
    p.add_argument("--repeats", type=int, default=30, help="timed calls per stage")
    p.add_argument("--threads", type=int, default=None, help="detector intra-op threads")
    p.add_argument("--openvino", action="store_true", help="also time the detectors on OpenVINO")
    p.add_argument("--skip-pipeline", action="store_true", help="time the stages only")
    p.add_argument("--out", type=Path, default=None, help="write benchmark.json and benchmark.md here")
    add_seed(p)
    p.set_defaults(func=_run)


def _time(fn, repeats: int, warmup: int = 2) -> dict:
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    ts = np.array(ts) * 1000
    return {
        "mean_ms": round(float(ts.mean()), 3),
        "median_ms": round(float(np.median(ts)), 3),
        "p95_ms": round(float(np.percentile(ts, 95)), 3),
        "n": repeats,
    }


def _shipped_detectors() -> list[str]:
    from avtl.models.manifest import load_manifest
    from avtl.models.registry import models_dir

    names = []
    for js in sorted(models_dir().glob("*.json")):
        try:
            m, _ = load_manifest(js, verify=False)
        except (FileNotFoundError, ValueError):
            continue
        if m.kind == "detector":
            names.append(js.stem)
    return names


def _run(args) -> int:
    import cv2

    from avtl.core.hsv import HSVStateClassifier
    from avtl.core.mfcc import MfccConfig, mfcc_features
    from avtl.synth.video import generate_video

    rows: list[tuple[str, str, dict]] = []
    rng = np.random.default_rng(args.seed)
    work = Path(args.out or "benchmark-output")
    work.mkdir(parents=True, exist_ok=True)
    video = args.video
    if video is None:
        res = generate_video(
            work / "bench-1080p.mp4", "moving", args.seconds, args.seed, width=1920, height=1080
        )
        video = res.video_path
    from avtl.media import iter_frames

    frame = next(iter(iter_frames(video, start_s=1.0))).image

    detectors = args.detector or _shipped_detectors()
    from avtl.models.detector import OnnxDetector

    for name in detectors:
        for backend in ("onnxruntime", "openvino") if args.openvino else ("onnxruntime",):
            try:
                det = OnnxDetector.load(name, backend=backend, threads=args.threads)
            except (FileNotFoundError, ValueError, ImportError, RuntimeError) as exc:
                print(f"skipping detector {name} ({backend}): {exc}")
                continue
            h, w = det.input_size
            rows.append(
                (
                    f"detector {name} {h}x{w} ({backend})",
                    "per 1080p frame",
                    _time(lambda d=det: d.detect(frame), args.repeats),
                )
            )
    hsv = HSVStateClassifier()
    for bh in (40, 120, 300):
        crop = np.ascontiguousarray(cv2.resize(frame[:bh, : max(8, bh // 2)], (max(8, bh // 2), bh)))
        rows.append(
            (
                f"HSV pixel count, {bh // 2}x{bh} box",
                "per box",
                _time(lambda c=crop: hsv.classify(c), args.repeats * 10),
            )
        )
    clip = (0.05 * rng.standard_normal(4000)).astype(np.float32)
    cfg = MfccConfig()
    rows.append(
        (
            "MFCC (24, 250 ms at 16 kHz)",
            "per clip",
            _time(lambda: mfcc_features(clip, cfg), args.repeats * 10),
        )
    )
    feats = mfcc_features(clip, cfg)[None, :]
    try:
        from avtl.models.audio_classifier import AudioClassifier

        aud = AudioClassifier.load(args.audio_model)
        rows.append(
            (
                f"audio classifier {args.audio_model}",
                "per window",
                _time(lambda: aud.predict_proba_features(feats), args.repeats * 10),
            )
        )
    except (FileNotFoundError, ValueError) as exc:
        print(f"skipping audio model: {exc}")
    try:
        from avtl.pipeline.models import FusionClassifier

        fus = FusionClassifier.load(args.fusion_model)
        x = np.concatenate([[[80.0, 20.0]], feats], axis=1).astype(np.float32)
        rows.append(
            (
                f"fusion model {args.fusion_model}",
                "per data point",
                _time(lambda: fus.predict_proba(x), args.repeats * 10),
            )
        )
    except (FileNotFoundError, ValueError) as exc:
        print(f"skipping fusion model: {exc}")

    pipeline_rows = []
    if not args.skip_pipeline and detectors:
        from avtl.media import probe
        from avtl.pipeline.runner import Models, run_file
        from avtl.pipeline.stream import PipelineConfig

        info = probe(video)
        t0 = time.perf_counter()
        n = sum(1 for _ in iter_frames(video))
        decode_s = time.perf_counter() - t0
        pipeline_rows.append(
            {
                "what": "decode only",
                "fps": round(n / decode_s, 1),
                "realtime_factor": round(info.duration_s / decode_s, 2),
            }
        )
        models = Models.load(
            detector=detectors[0], audio=args.audio_model, fusion=args.fusion_model, threads=args.threads
        )
        for policy in ("paper", "all"):
            cfg_p = PipelineConfig(policy=policy)
            t0 = time.perf_counter()
            decisions = run_file(video, models, cfg_p, overlapped=True)
            wall = time.perf_counter() - t0
            analysed = sum(d.n_selected for d in decisions)
            per_point = np.mean([d.timings["total"] for d in decisions]) * 1000
            pipeline_rows.append(
                {
                    "what": f"pipeline {detectors[0]}, frames={policy}",
                    "fps": round(n / wall, 1),
                    "analysed_fps": round(analysed / wall, 1),
                    "realtime_factor": round(info.duration_s / wall, 2),
                    "compute_ms_per_point": round(float(per_point), 2),
                    "points": len(decisions),
                }
            )
    lines = ["| Stage | Unit | Mean (ms) | Median (ms) | p95 (ms) |", "|---|---|---|---|---|"]
    for name, unit, t in rows:
        lines.append(f"| {name} | {unit} | {t['mean_ms']:.3f} | {t['median_ms']:.3f} | {t['p95_ms']:.3f} |")
    if pipeline_rows:
        lines += [
            "",
            f"Whole pipeline on {video} (video frames per second of wall time):",
            "",
            "| Run | Frames/s | Analysed frames/s | Real-time factor | Compute per point (ms) |",
            "|---|---|---|---|---|",
        ]
        for r in pipeline_rows:
            lines.append(
                f"| {r['what']} | {r['fps']} | {r.get('analysed_fps', '')} | {r['realtime_factor']} | "
                f"{r.get('compute_ms_per_point', '')} |"
            )
    import os

    lines += [
        "",
        f"CPU cores visible: {os.cpu_count()}; AVTL_THREADS={os.environ.get('AVTL_THREADS', 'unset')}",
    ]
    text = "\n".join(lines)
    print(text)
    if args.out:
        (args.out / "benchmark.md").write_text(text + "\n")
        (args.out / "benchmark.json").write_text(
            json.dumps(
                {"stages": [{"stage": n, "unit": u, **t} for n, u, t in rows], "pipeline": pipeline_rows},
                indent=2,
            )
        )
    return 0
