"""``avtl benchmark`` on a short labelled clip: it runs with every shipped model (the 48-feature audio models,
the 50-feature fusion model), reports every documented key for both policies and both vision paths, writes
nothing unless asked, and writes benchmark.json / benchmark.md with --out. No timing thresholds."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from avtl.core.decision import ALL_METHODS

# a paced replay per run (real time) and eight pipeline passes: half a minute on a quiet 2-core machine
pytestmark = pytest.mark.slow

DOCS = Path(__file__).resolve().parents[1] / "docs" / "benchmark.md"

RUN_KEYS = {
    "policy",
    "vision",
    "backend",
    "detector",
    "audio_model",
    "fusion_model",
    "media_s",
    "wall_s",
    "cpu_s",
    "realtime_factor",
    "cpu_s_per_media_s",
    "frames_decoded",
    "frames_analysed",
    "frames_analysed_per_s",
    "points",
    "ms_per_stage",
    "latency",
    "accuracy",
    "detections",
}
STAGE_MS_KEYS = {"decode", "resize", "detect", "hsv", "vision_total", "mfcc", "classify", "fuse"}


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    from avtl.synth.video import generate_video

    root = tmp_path_factory.mktemp("benchmark")
    return generate_video(root / "clip.mp4", "stationary", 2.0, 1, width=480, height=270).video_path


@pytest.fixture(scope="module")
def result(clip, tmp_path_factory):
    cwd = tmp_path_factory.mktemp("cwd")
    cmd = [sys.executable, "-m", "avtl", "benchmark", str(clip), "--repeats", "1", "--json"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=900, cwd=cwd)
    assert res.returncode == 0, res.stderr
    assert list(cwd.iterdir()) == []  # nothing written without --out (no ./benchmark-output)
    return json.loads(res.stdout)


def _keys(obj, prefix=""):
    """Every dotted key path of a JSON object (list items share their list's path)."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield f"{prefix}{k}"
            yield from _keys(v, f"{prefix}{k}.")
    elif isinstance(obj, list):
        for v in obj:
            yield from _keys(v, prefix)


def test_every_shipped_model_is_timed_with_inputs_of_its_manifest_size(result):
    from avtl.models.detector import resolve_backend

    assert result["skipped"] == []
    stages = {s["stage"] for s in result["stages"]}
    backend = resolve_backend("auto")  # the default: named as what it stands for on this machine
    for needle in (
        "classify audio-rf-au (48 features)",
        "classify audio-rf-us (48 features)",
        "classify audio-rf-au-mean (24 features)",
        "fuse fusion-rf (50 features)",
        f"detect ptl-detector-single 384x640 ({backend})",
        f"detect ptl-detector-multi 384x640 ({backend})",
        f"region resize+detect+NMS ptl-detector-single 224x224 ({backend})",
    ):
        assert needle in stages, needle
    for s in result["stages"]:
        assert s["n"] >= 1 and s["mean_ms"] >= 0 and s["p95_ms"] >= s["median_ms"] * 0  # numbers, not None


def test_pipeline_runs_cover_both_policies_and_both_vision_paths_with_every_key(result):
    runs = result["pipeline"]
    assert sorted((r["policy"], r["vision"]) for r in runs) == [
        ("all", "full"),
        ("all", "tracked"),
        ("paper", "full"),
        ("paper", "tracked"),
    ]
    for r in runs:
        assert set(r) == RUN_KEYS
        assert r["detector"] == "ptl-detector-single"  # the pipeline's default detector
        assert set(r["ms_per_stage"]) == STAGE_MS_KEYS
        assert r["frames_decoded"] == 60 and 0 < r["frames_analysed"] <= 60
        if r["policy"] == "all":
            assert r["frames_analysed"] == 60
        assert r["points"] == 8 and r["realtime_factor"] > 0 and r["cpu_s"] > 0
        assert set(r["latency"]) == {"p50_ms", "p95_ms", "max_ms", "n"} and r["latency"]["n"] >= 6
        assert r["latency"]["p50_ms"] <= r["latency"]["p95_ms"] <= r["latency"]["max_ms"]
        acc = r["accuracy"]
        assert acc["points_scored"] > 0
        assert set(acc["overall_accuracy"]) == {"vision", "audio", "feature", "decision", "decision+temporal"}
        assert set(acc["overall_accuracy"]) <= set(ALL_METHODS)  # real method names, not always-wrong ones
        assert all(0 <= v <= 100 for v in acc["overall_accuracy"].values() if v is not None)
        d = r["detections"]
        assert d["full_frame_searches"] >= 1
        if r["vision"] == "full":
            assert d["region_searches"] == 0 and d["full_frame_searches"] == r["frames_analysed"]
    assert result["peak_rss_mb"] > 0 and result["cpu_s"] > 0
    assert result["media"]["labelled"] is True and result["machine"]["cores"] >= 1


def test_every_json_key_is_documented(result):
    text = DOCS.read_text()
    documented = set(re.findall(r"`([a-z0-9_.+]+)`", text))
    missing = sorted({k for k in _keys(result) if k.split(".")[-1] not in documented and k not in documented})
    assert missing == []


def test_out_writes_the_two_files_and_refuses_a_non_empty_folder(clip, tmp_path):
    out = tmp_path / "bench"
    cmd = [
        sys.executable, "-m", "avtl", "benchmark", str(clip), "--no-stages", "--no-latency",
        "--policy", "paper", "--vision", "full", "--backend", "onnxruntime", "--out", str(out),
    ]  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    assert sorted(p.name for p in out.iterdir()) == ["benchmark.json", "benchmark.md"]
    data = json.loads((out / "benchmark.json").read_text())
    assert data["stages"] == [] and len(data["pipeline"]) == 1 and data["pipeline"][0]["latency"] is None
    assert "| paper | full | onnxruntime |" in (out / "benchmark.md").read_text()
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert again.returncode != 0 and "--overwrite" in again.stderr and "Traceback" not in again.stderr
