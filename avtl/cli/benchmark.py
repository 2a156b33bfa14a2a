"""``avtl benchmark [VIDEO]``: measured speed of every stage and of the whole pipeline, with its accuracy.

Times each stage alone (detector resize and inference per backend, the tracked path's region inference,
HSV, MFCC, every audio and fusion model with inputs of the sizes their manifests declare), then runs the
streaming pipeline over a 1080p clip per frame policy, vision path and backend: real-time factor, CPU
seconds per media second, frames analysed per second, milliseconds per stage, decision latency after each
250 ms window closes (paced replay), peak RSS, and the accuracy against the clip's labels. Without VIDEO a
labelled clip is rendered in a temporary folder; nothing is written unless --out is given. Keys of the
JSON: docs/benchmark.md.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from avtl.cli.options import add_json, add_out, add_overwrite, add_seed, add_threads, ranged
from avtl.core.constants import DETECTOR_BACKENDS

BENCHMARK_JSON = "benchmark.json"
BENCHMARK_MD = "benchmark.md"


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "benchmark",
        help="speed of each stage and of the whole pipeline (real-time factor, latency, RSS, accuracy)",
        description=__doc__.split("\n\n")[1].replace("\n", " "),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument(
        "video", nargs="?", type=Path, default=None, help="a clip to run on (default: render a labelled one)"
    )
    p.add_argument("--policy", choices=("paper", "all", "both"), default="both", help="frame selection")
    p.add_argument(
        "--vision",
        choices=("full", "tracked", "both"),
        default="both",
        help="vision path: detector on every analysed frame, or on a region around the tracked housing",
    )
    p.add_argument(
        "--backend",
        action="append",
        choices=DETECTOR_BACKENDS,
        default=None,
        help="detector backend; repeat to compare (default auto: openvino-bf16 on AMX CPUs with OpenVINO, "
        "else onnxruntime; the report names the one auto chose)",
    )
    p.add_argument(
        "--detector",
        action="append",
        default=None,
        help="a detector to time besides the shipped ones; the first given also runs the pipeline",
    )
    p.add_argument("--audio-model", action="append", default=None, help="likewise for audio classifiers")
    p.add_argument("--fusion-model", action="append", default=None, help="likewise for fusion models")
    p.add_argument(
        "--seconds",
        type=ranged(float, 1.0, 600.0),
        default=10.0,
        help="length of the rendered clip (without VIDEO)",
    )
    p.add_argument("--repeats", type=ranged(int, 1, 10_000), default=30, help="timed calls per stage")
    p.add_argument("--no-latency", action="store_true", help="skip the paced replay (decision latency)")
    p.add_argument("--no-stages", action="store_true", help="skip the stage timings (pipeline runs only)")
    p.add_argument("--skip-pipeline", action="store_true", help="time the stages only")
    add_threads(p, help="detector intra-op threads, >= 1 (default: AVTL_THREADS or up to 4)")
    add_json(p)
    add_out(p, required=False, contents=f"{BENCHMARK_JSON} and {BENCHMARK_MD}")
    add_overwrite(p)
    add_seed(p)
    p.set_defaults(func=_run)


def _run(args) -> int:
    from avtl.app.benchmark import POLICIES, VISIONS, markdown, run_benchmark

    out = None
    if args.out is not None:
        from avtl.app.outputs import OutputFolder

        # checked before any work: a refused --out costs nothing
        out = OutputFolder(args.out, overwrite=args.overwrite, inputs=[args.video] if args.video else [])
    if args.video is not None and not args.video.is_file():
        raise FileNotFoundError(f"{args.video}: no such video")
    policies = POLICIES if args.policy == "both" else (args.policy,)
    visions = VISIONS if args.vision == "both" else (args.vision,)

    def step(msg: str) -> None:
        print(f"benchmark: {msg}", file=sys.stderr, flush=True)

    result = run_benchmark(
        video=args.video,
        policies=() if args.skip_pipeline else policies,
        visions=visions,
        backends=tuple(args.backend or ("auto",)),
        detectors=tuple(args.detector or ()),
        audio_models=tuple(args.audio_model or ()),
        fusion_models=tuple(args.fusion_model or ()),
        seconds=args.seconds,
        repeats=args.repeats,
        threads=args.threads,
        seed=args.seed,
        latency=not args.no_latency,
        stages=not args.no_stages,
        on_step=step,
    )
    data = result.to_dict()
    text = markdown(result)
    if out is not None:
        with out:
            (out.path / BENCHMARK_JSON).write_text(json.dumps(data, indent=2) + "\n")
            (out.path / BENCHMARK_MD).write_text("# avtl benchmark\n\n" + text + "\n")
    if args.json:
        print(json.dumps(data, indent=2))
    else:
        print(text)
        if out is not None:
            print(f"written: {out.final / BENCHMARK_JSON}, {out.final / BENCHMARK_MD}")
    return 0
