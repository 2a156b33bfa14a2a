"""The shipped ONNX detectors on freshly generated frames (a seed the training set never used)."""

from pathlib import Path

import numpy as np
import pytest

from avtl.core.hsv import HSVStateClassifier, crop_box
from avtl.core.types import LightState
from avtl.evaluation.vision import box_iou
from avtl.models.detector import OnnxDetector
from avtl.models.registry import DEFAULT_DETECTOR, DEFAULT_MULTI_DETECTOR, resolve_model
from avtl.synth.images import ImageSetOptions, render_image

#: Frames generated here: 1080p, one AU housing 40-200 px tall, no occluder, seed unlike the training set's.
N_FRAMES = 12
TEST_SEED = 4242
#: Floors asserted below, under the rates measured on these frames with the shipped model at conf 0.25
#: (housing found with IoU >= 0.5 on 12 of 12, single + HSV right on 10 of 12; on 24 frames: 24 and 20; see
#: docs/model-card-vision.md), with room for a retrained model that is slightly worse on these few frames.
MIN_HOUSING_FOUND = 0.75
MIN_HSV_CORRECT = 0.65


@pytest.fixture(scope="module")
def frames():
    opts = ImageSetOptions(
        seed=TEST_SEED,
        width=1920,
        height=1080,
        min_housing_px=40,
        max_housing_px=200,
        two_ptl_fraction=0.0,
        pair_fraction=0.0,
        occlusion_fraction=0.0,
    )
    out = []
    for i in range(N_FRAMES):
        state = "red" if i % 2 == 0 else "green"
        img, rec = render_image(i, state, "test", opts)
        main = [b for b, role in zip(rec.boxes, rec.roles, strict=True) if role == "main"] or rec.boxes[:1]
        out.append((img, np.asarray(main[0], np.float64), LightState(state)))
    return out


def _load(name, **kw):
    try:
        resolve_model(name)
    except FileNotFoundError:
        pytest.fail(f"shipped model {name} is missing from models/")
    return OnnxDetector.load(name, **kw)


@pytest.mark.slow
def test_single_class_detector_finds_the_housing(frames):
    det = _load(DEFAULT_DETECTOR)
    assert det.class_names == ("ptl",) and det.input_size == (384, 640)
    found = 0
    hsv_ok = 0
    clf = HSVStateClassifier()
    for img, gt, state in frames:
        d = det.detect(img)
        if len(d) and box_iou(d.xyxy, gt[None]).max() >= 0.5:
            found += 1
        best = d.best()
        if len(best) and clf.classify(crop_box(img, best.xyxy[0])).state == state:
            hsv_ok += 1
    assert found / len(frames) >= MIN_HOUSING_FOUND, f"found {found}/{len(frames)}"
    assert hsv_ok / len(frames) >= MIN_HSV_CORRECT, f"single+HSV right on {hsv_ok}/{len(frames)}"


@pytest.mark.slow
def test_two_class_detector_runs_and_names_states(frames):
    det = _load(DEFAULT_MULTI_DETECTOR)
    assert set(det.class_names) == {"red", "green"}
    img, gt, _ = frames[0]
    d = det.detect(img)
    assert d.xyxy.dtype == np.float32 and (d.confidence >= det.conf).all()
    only_green = _load(DEFAULT_MULTI_DETECTOR, classes=["green"]).detect(img)
    assert set(only_green.class_name) <= {"green"}


@pytest.mark.slow
def test_openvino_backend_matches_onnxruntime(frames):
    pytest.importorskip("openvino")
    ort = _load(DEFAULT_DETECTOR, conf=0.1, backend="onnxruntime")
    ov = _load(DEFAULT_DETECTOR, conf=0.1, backend="openvino")
    img = frames[1][0]
    blob = ort.preprocess(img)[0]
    np.testing.assert_allclose(ort.raw(blob), ov.raw(blob), rtol=1e-3, atol=1e-2)
    a, b = ort.detect(img), ov.detect(img)
    assert len(a) == len(b)
    if len(a):
        assert np.abs(a.xyxy - b.xyxy).max() < 1.0


def _expected_auto() -> str:
    try:
        import openvino  # noqa: F401
    except ImportError:
        return "onnxruntime"
    with open("/proc/cpuinfo") as f:
        flags = next((line.split() for line in f if line.startswith("flags")), [])
    return "openvino-bf16" if "amx_bf16" in flags else "onnxruntime"


def test_backend_auto_is_bf16_only_where_openvino_and_amx_are():
    from avtl.models.detector import BACKENDS, resolve_backend
    from avtl.pipeline.runner import Models

    assert resolve_backend("onnxruntime") == "onnxruntime"
    assert resolve_backend("auto") == _expected_auto()
    assert _load(DEFAULT_DETECTOR).backend == _expected_auto() in BACKENDS
    # what auto chose is recorded with the models (and so in every run's summary.json)
    models = Models.load(audio=None, fusion=None)
    assert models.names["detector_backend"] == _expected_auto()
    with pytest.raises(ValueError, match="unknown detector backend 'cuda'.*auto"):
        _load(DEFAULT_DETECTOR, backend="cuda")


#: The real photo set, read by path from the shared data beside the repository (never copied into it).
REAL_SET = Path(__file__).resolve().parents[2] / "shared" / "data" / "ptl-korea" / "data.yaml"


@pytest.mark.slow
@pytest.mark.skipif(not REAL_SET.is_file(), reason=f"the real photo set is not at {REAL_SET.parent}")
def test_shipped_detector_finds_real_housings(tmp_path):
    """The first 100 test photos of ptl-korea (real, never trained on): measured recall 0.886 and mAP50 0.930
    on their 44 signal boxes (0.925 / 0.945 on all 325 photos; docs/model-card-vision.md). The floors are set
    below the measured values; the avtl 0.1 detector, trained on synthetic images only, had recall 0.027."""
    import json
    import subprocess
    import sys

    out = tmp_path / "eval"
    cmd = [
        sys.executable, "-m", "avtl", "vision", "evaluate", str(REAL_SET), "--multi", "none",
        "--limit", "100", "--backend", "onnxruntime", "--out", str(out),
    ]  # fmt: skip
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    (source,) = json.loads((out / "report.json").read_text())["sources"]
    single = source["detection"]["single"]
    assert single["n_boxes"] > 30 and source["n_other_boxes"] > 0  # crosswalk boxes are not housings
    assert single["recall"] >= 0.8 and single["mAP50"] >= 0.85
    # single-class YOLO + HSV (default profile): measured 0.568 on these photos (0.1's detector: 0.10 on all)
    assert source["accuracy"]["single+hsv[default]"]["overall"]["accuracy"] >= 0.45

