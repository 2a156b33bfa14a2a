"""Retraining the detectors: the shipped ONNX rebuilt into a checkpoint, and data sets mixed into one."""

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest
from vision_fixtures import draw_scene, make_tiny_yolo_dataset

from avtl.models.registry import resolve_model
from avtl.train.mix import MixSource, class_map, mix_detector_datasets

torch = pytest.importorskip("torch", reason="needs the train extra (torch, Ultralytics)")
ort = pytest.importorskip("onnxruntime")


def _frames(n=6, size=(160, 256), seed=0):
    rng = np.random.default_rng(seed)
    return [draw_scene(rng, size[1], size[0], "red" if i % 2 else "green")[0] for i in range(n)]


def _blob(bgr, hw=(384, 640)):
    img = cv2.resize(bgr, (hw[1], hw[0]))
    return np.ascontiguousarray(img[..., ::-1].transpose(2, 0, 1)[None], dtype=np.float32) / 255.0


@pytest.mark.parametrize("name", ["ptl-detector-single", "ptl-detector-multi"])
def test_rebuilt_checkpoint_computes_what_the_shipped_onnx_computes(name):
    from avtl.train.onnx_checkpoint import detection_model_from_onnx

    onnx_path = resolve_model(name)
    model = detection_model_from_onnx(onnx_path).eval()
    x = _blob(_frames(1)[0])
    with torch.no_grad():
        ours = model(torch.from_numpy(x))[0].numpy()
    session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    theirs = session.run(None, {session.get_inputs()[0].name: x})[0]
    assert ours.shape == theirs.shape
    assert np.abs(ours[:, :4] - theirs[:, :4]).max() < 0.01  # box pixels (up to 640)
    assert np.abs(ours[:, 4:] - theirs[:, 4:]).max() < 1e-4  # class scores


def test_calibrated_batch_norms_keep_the_network_and_bring_batch_statistics_close():
    from avtl.train.onnx_checkpoint import calibrate_batchnorm, detection_model_from_onnx

    frames = _frames(8)
    batch = torch.from_numpy(np.concatenate([_blob(f, (160, 256)) for f in frames]))

    def outputs(model):
        model.eval()
        with torch.no_grad():
            eval_out = model(batch)[0]
            for m in model.modules():  # batch statistics, as in training, running statistics untouched
                if isinstance(m, torch.nn.BatchNorm2d):
                    m.train()
                    m.momentum = 0.0
            train_out = model(batch)[0]
        model.eval()
        return eval_out, train_out

    model = detection_model_from_onnx(resolve_model("ptl-detector-single"))
    eval_identity, train_identity = outputs(model)
    assert calibrate_batchnorm(model, frames, imgsz=256) == len(frames)
    eval_cal, train_cal = outputs(model)
    assert torch.allclose(eval_cal[:, 4:], eval_identity[:, 4:], atol=1e-4)
    gap_identity = (train_identity[:, :4] - eval_identity[:, :4]).abs().mean()
    gap_calibrated = (train_cal[:, :4] - eval_cal[:, :4]).abs().mean()
    assert gap_calibrated < gap_identity / 3


def test_an_onnx_that_is_not_a_yolov8_export_is_refused_in_one_line():
    from avtl.train.onnx_checkpoint import detection_model_from_onnx

    with pytest.raises(ValueError, match="no YOLOv8 detection head"):
        detection_model_from_onnx(resolve_model("fusion-rf"))


def _korean_style_set(root, n=6, seed=0):
    """A YOLO set named like ptl-korea: crosswalk / greenlight / redlight, some images crosswalk only."""
    rng = np.random.default_rng(seed)
    for split in ("train", "val"):
        (root / "images" / split).mkdir(parents=True, exist_ok=True)
        (root / "labels" / split).mkdir(parents=True, exist_ok=True)
        for i in range(n):
            img, (x1, y1, x2, y2) = draw_scene(rng, 128, 96, "red" if i % 2 else "green")
            cv2.imwrite(str(root / "images" / split / f"k{i}.jpg"), img)
            lines = ["0 0.5 0.9 0.9 0.1"]  # the crosswalk
            if i % 3:  # every third image shows only the crosswalk
                cls = 2 if i % 2 else 1
                cx, cy, bw, bh = (x1 + x2) / 256, (y1 + y2) / 192, (x2 - x1) / 128, (y2 - y1) / 96
                lines.append(f"{cls} {cx:.4f} {cy:.4f} {bw:.4f} {bh:.4f}")
            (root / "labels" / split / f"k{i}.txt").write_text("\n".join(lines) + "\n")
    data = root / "data.yaml"
    data.write_text(
        "train: images/train\nval: images/val\nnames:\n  0: crosswalk\n  1: greenlight\n  2: redlight\n"
    )
    return data


def test_class_map_keeps_light_classes_and_the_housing():
    names = ["crosswalk", "greenlight", "redlight"]
    assert class_map(names, "single") == {1: 0, 2: 0}
    assert class_map(names, "multi") == {1: 1, 2: 0}
    assert class_map(["ptl"], "single") == {0: 0} and class_map(["ptl"], "multi") == {}


def test_mix_source_parses_a_take():
    assert MixSource.parse("a/data.yaml:0.5").take == 0.5
    assert MixSource.parse("a/data.yaml:800").take == 800
    plain = MixSource.parse("C:/data/data.yaml")  # a drive letter is no take
    assert plain.take == 1.0 and str(plain.data) == "C:/data/data.yaml"
    with pytest.raises(ValueError, match="above 0"):
        MixSource.parse("a/data.yaml:0")


def test_mix_relabels_drops_other_classes_and_samples_by_seed(tmp_path):
    korea = _korean_style_set(tmp_path / "korea" / "src")
    tiny = make_tiny_yolo_dataset(tmp_path / "synth" / "single", n_train=10, n_val=4, seed=1)
    sources = [MixSource(korea), MixSource(tiny, 4)]
    data = mix_detector_datasets(sources, tmp_path / "mixed", "single", seed=0)
    record = json.loads((tmp_path / "mixed" / "mix.json").read_text())
    assert [s["name"] for s in record["sources"]] == ["src", "synth-single"]
    assert record["sources"][0]["dropped_classes"] == ["crosswalk"]
    assert record["sources"][0]["images"]["train"] == 6 and record["sources"][1]["images"]["train"] == 4
    labels = sorted((tmp_path / "mixed" / "labels" / "train").glob("src-*.txt"))
    rows = [p.read_text().split() for p in labels]
    assert all(r[0::5] == ["0"] * len(r[0::5]) for r in rows)  # one class, ptl
    assert sum(1 for r in rows if not r) == 2  # the crosswalk-only images are background images
    images = sorted((tmp_path / "mixed" / "images" / "train").iterdir())
    assert all(p.is_symlink() for p in images)  # linked, never copied
    assert "names:\n  0: ptl" in data.read_text()

    again = mix_detector_datasets(sources, tmp_path / "again", "single", seed=0)
    other = mix_detector_datasets(sources, tmp_path / "other", "single", seed=5)

    def chosen(d):
        return sorted(p.name for p in (d.parent / "images" / "train").glob("synth-single-*"))

    assert chosen(again) == chosen(data)
    assert chosen(other) != chosen(data)

    mix_detector_datasets([MixSource(korea)], tmp_path / "multi", "multi")
    ids = {
        r.split()[0]
        for p in (tmp_path / "multi" / "labels" / "train").glob("*.txt")
        for r in p.read_text().splitlines()
    }
    assert ids == {"0", "1"}  # redlight -> red (0), greenlight -> green (1)
    housing_only = tiny.parent / "housing.yaml"
    housing_only.write_text("train: images/train\nval: images/val\nnames:\n  0: ptl\n  1: other\n")
    with pytest.raises(ValueError, match="none of its classes"):
        mix_detector_datasets([MixSource(housing_only)], tmp_path / "x", "multi")


@pytest.mark.slow
def test_train_cli_fine_tunes_the_shipped_onnx_on_a_mix(tmp_path):
    korea = _korean_style_set(tmp_path / "korea" / "src")
    tiny = make_tiny_yolo_dataset(tmp_path / "synth" / "single", n_train=8, n_val=4, seed=2)
    out = tmp_path / "run"
    cmd = [
        sys.executable, "-m", "avtl", "train", "detector", "--data", str(korea), "--data", f"{tiny}:4",
        "--weights", str(resolve_model("ptl-detector-single")), "--augment", "street",
        "--epochs", "1", "--imgsz", "128", "--batch", "4", "--workers", "0", "--export-size", "96x128",
        "--no-val", "--final-val", "", "--seed", "0", "--out", str(out), "--json",
    ]  # fmt: skip
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    manifest = json.loads((out / "ptl-detector-single.json").read_text())
    training = manifest["training"]
    assert training["augment"] == "street"
    assert training["weights"].endswith("ptl-detector-single.onnx")
    assert [s["images"]["train"] for s in training["mix"]["sources"]] == [6, 4]
    # Ultralytics records the transforms it trained with
    args = (out / "results" / "args.yaml").read_text()
    assert "augmentations:" in args and "MotionBlur" in args and "ImageCompression" in args


@pytest.mark.slow
def test_an_interrupted_training_resumes_from_its_last_epoch(tmp_path):
    import signal
    import time

    data = make_tiny_yolo_dataset(tmp_path / "data", n_train=16, n_val=4, size=(96, 128), seed=4)
    out = tmp_path / "run"
    cmd = [
        sys.executable, "-m", "avtl", "train", "detector", "--data", str(data), "--epochs", "6",
        "--imgsz", "128", "--batch", "8", "--workers", "0", "--export-size", "96x128", "--no-val",
        "--final-val", "", "--seed", "0", "--out", str(out),
    ]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if list(tmp_path.glob(".run.tmp-*/results/weights/last.pt")):
            break
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)  # Ctrl-C after the first epoch
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-3000:]
    assert "--resume" in err and not out.exists()
    (kept,) = tmp_path.glob(".run.tmp-*")
    done_before = len((kept / "results" / "results.csv").read_text().strip().splitlines()) - 1
    assert 1 <= done_before < 6

    r = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert not list(tmp_path.glob(".run.tmp-*"))  # the kept folder became --out
    manifest = json.loads((out / "ptl-detector-single.json").read_text())
    assert manifest["training"]["epochs"] == 6
    rows = (out / "results" / "results.csv").read_text().strip().splitlines()[1:]
    assert [int(float(r.split(",")[0])) for r in rows] == [1, 2, 3, 4, 5, 6]  # no epoch trained twice

    fresh = [*cmd[:-1], str(tmp_path / "other"), "--resume"]
    nothing = subprocess.run(fresh, capture_output=True, text=True, timeout=120)
    assert nothing.returncode != 0 and "no interrupted training" in nothing.stderr
