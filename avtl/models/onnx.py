"""ONNX Runtime session creation in one place, so thread counts and providers are set consistently."""

from __future__ import annotations

import os
from pathlib import Path


def default_threads() -> int:
    env = os.environ.get("AVTL_THREADS")
    if env:
        return max(1, int(env))
    return max(1, min(4, os.cpu_count() or 1))


def make_session(path: str | Path, threads: int | None = None):
    """A CPU ``onnxruntime.InferenceSession`` with ``threads`` intra-op threads (default: up to 4 cores)."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads or default_threads()
    opts.inter_op_num_threads = 1
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    opts.log_severity_level = 3
    return ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])
