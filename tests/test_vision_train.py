"""Training smoke test: one epoch on tiny images, ONNX export, load at run time, evaluate through the CLI."""

import json
import subprocess
import sys

import numpy as np
import pytest
from vision_fixtures import make_tiny_yolo_dataset

from avtl.core.types import Detections
from avtl.models.detector import OnnxDetector
from avtl.models.manifest import load_manifest


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory):
    root = tmp_path_factory.mktemp("tinydet")
    data = make_tiny_yolo_dataset(root / "data", n_train=16, n_val=6, size=(96, 128), seed=3)
    out = root / "run"
    env_cmd = [
        sys.executable, "-m", "avtl", "train", "detector", "--data", str(data), "--classes", "single",
        "--epochs", "1", "--imgsz", "128", "--batch", "8", "--workers", "0", "--export-size", "96x128",
        "--no-val", "--seed", "1", "--out", str(out),
    ]  # fmt: skip
    r = subprocess.run(env_cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return data, out


@pytest.mark.slow
def test_training_exports_an_onnx_detector_that_loads(tiny_model):
    data, out = tiny_model
    onnx = out / "ptl-detector-single.onnx"
    manifest, path = load_manifest(onnx)
    assert path == onnx
    assert manifest.kind == "detector" and manifest.classes == ["ptl"]
    assert manifest.input["height"] == 96 and manifest.input["width"] == 128
    assert manifest.training["seed"] == 1 and manifest.training["epochs"] == 1
    assert "train detector" in manifest.training["command"]
    assert set(manifest.metrics["val"]) == {"precision", "recall", "mAP50", "mAP50-95"}
    assert (out / "results" / "results.csv").is_file()

    det = OnnxDetector.load(onnx, conf=0.0001)
    assert det.input_size == (96, 128) and det.class_names == ("ptl",)
    img = np.full((240, 320, 3), 127, np.uint8)
    found = det.detect(img)
    assert isinstance(found, Detections)
    # Boxes come back in the input image's pixels (not the 96x128 network input).
    if len(found):
        assert found.xyxy[:, [0, 2]].max() <= 320 and found.xyxy[:, [1, 3]].max() <= 240
    raw = det.raw(det.preprocess(img)[0])
    assert raw.shape[:2] == (1, 5)


@pytest.mark.slow
def test_evaluate_cli_writes_report(tiny_model, tmp_path):
    data, out = tiny_model
    onnx = out / "ptl-detector-single.onnx"
    r = subprocess.run(
        [sys.executable, "-m", "avtl", "vision", "evaluate", str(data), "--split", "val",
         "--single", str(onnx), "--multi", str(onnx), "--ranges", "paper-au", "--floor", "60,80",
         "--out", str(tmp_path / "ev")],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    assert "Classification accuracy" in r.stdout
    report = json.loads((tmp_path / "ev" / "report.json").read_text())
    src = report["sources"][0]
    assert src["n_items"] == 6
    acc = src["accuracy"]
    assert set(acc) == {"single+hsv[paper-au]", "single+hsv[paper-au+S>=60,V>=80]", "multi"}
    assert acc["multi"]["overall"]["n"] == 6
    # A one-class model used as the "multi" model never says red or green.
    assert acc["multi"]["overall"]["correct"] == 0
    assert set(src["detection"]) == {"single", "multi"}
    for f in ("table.md", "accuracy.csv", "detection.csv", "items.csv"):
        assert (tmp_path / "ev" / f).stat().st_size > 0
