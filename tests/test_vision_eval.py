"""Vision evaluation maths (box matching, AP, tallies), the detector's pre/post-processing, and the CLI."""

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest
from vision_fixtures import GREEN_HUE, RED_HUE, housing_crop

from avtl.core.types import Detections, LightState
from avtl.evaluation.metrics import BoxMatcher, StateTally, average_precision, box_iou, ground_truth_boxes
from avtl.models.detector import decode_yolov8, letterbox, nms


def dets(boxes, scores, cls=None, names=("ptl",)):
    boxes = np.asarray(boxes, np.float32).reshape(-1, 4)
    cls = np.zeros(len(boxes), np.int64) if cls is None else np.asarray(cls)
    return Detections(boxes, np.asarray(scores, np.float32), cls, names)


def test_box_iou():
    a = np.array([[0, 0, 10, 10]])
    b = np.array([[0, 0, 10, 10], [5, 0, 15, 10], [20, 20, 30, 30]])
    assert box_iou(a, b)[0].tolist() == pytest.approx([1.0, 50 / 150, 0.0])
    assert box_iou(a, np.zeros((0, 4))).shape == (1, 0)


def test_average_precision_of_known_curves():
    assert average_precision(np.array([0.5, 1.0]), np.array([1.0, 1.0])) == pytest.approx(1.0)
    # One TP then one FP then one TP out of 2 GT: AP = 0.5 * 1 + 0.5 * 2/3.
    assert average_precision(np.array([0.5, 0.5, 1.0]), np.array([1.0, 0.5, 2 / 3])) == pytest.approx(
        0.5 + 0.5 * 2 / 3
    )


def test_box_matcher_counts_tp_fp_fn_and_ap():
    m = BoxMatcher(("ptl",), iou=0.5, operating_conf=0.5)
    gt = np.array([[0, 0, 10, 20], [50, 50, 60, 70]])
    # Image 1: one good box, one duplicate (FP), one low-confidence miss.
    m.add(
        dets([[0, 0, 10, 19], [1, 0, 10, 20], [100, 100, 110, 120]], [0.9, 0.8, 0.1]),
        ground_truth_boxes(gt, ["ptl", "ptl"]),
    )
    # Image 2: nothing found for one GT box.
    m.add(dets([], []), ground_truth_boxes(gt[:1], ["ptl"]))
    s = m.summary()
    c = s["per_class"]["ptl"]
    assert (c["n_gt"], c["tp"], c["fp"], c["fn"]) == (3, 1, 1, 2)
    assert s["precision"] == pytest.approx(0.5)
    assert s["recall"] == pytest.approx(1 / 3)
    assert s["mAP50"] == pytest.approx(1 / 3)
    assert s["n_images"] == 2


def test_box_matcher_is_class_aware():
    m = BoxMatcher(("red", "green"), operating_conf=0.25)
    gt = np.array([[0, 0, 10, 20]])
    m.add(dets([[0, 0, 10, 20]], [0.9], [1], ("red", "green")), ground_truth_boxes(gt, ["red"]))
    pc = m.per_class()
    assert pc["red"]["tp"] == 0 and pc["red"]["fn"] == 1
    assert pc["green"]["fp"] == 1
    assert m.summary()["mAP50"] == 0.0  # only red has ground truth


def test_state_tally_counts_unavailable_as_wrong():
    t = StateTally()
    t.add(LightState.RED, LightState.RED)
    t.add(LightState.RED, LightState.UNAVAILABLE)
    t.add(LightState.GREEN, LightState.GREEN)
    t.add(LightState.GREEN, LightState.RED)
    s = t.summary()
    assert s["red"]["accuracy"] == 0.5 and s["red"]["unavailable"] == 1
    assert s["green"]["accuracy"] == 0.5
    assert s["overall"] == {"n": 4, "correct": 2, "unavailable": 1, "accuracy": 0.5}


def test_letterbox_maps_back():
    img = np.zeros((1080, 1920, 3), np.uint8)
    out, scale, (px, py) = letterbox(img, 384, 640)
    assert out.shape == (384, 640, 3)
    assert scale == pytest.approx(1 / 3)
    assert (px, py) == (0.0, 12.0)
    assert out[0, 0].tolist() == [114, 114, 114] and out[200, 320].tolist() == [0, 0, 0]


def test_decode_and_class_aware_nms():
    # Four anchors, two classes: two overlapping red boxes, one green box on top of them, one weak one.
    cx = [100, 102, 101, 300]
    cy = [100, 100, 100, 300]
    w = [40, 40, 40, 20]
    h = [80, 80, 80, 40]
    red = [0.9, 0.8, 0.1, 0.01]
    green = [0.05, 0.1, 0.7, 0.02]
    out = np.array([[cx, cy, w, h, red, green]], np.float32)
    xyxy, score, cls = decode_yolov8(out, conf=0.25, iou=0.45)
    assert cls.tolist() == [0, 1] and score.tolist() == pytest.approx([0.9, 0.7])
    assert xyxy[0].tolist() == pytest.approx([80, 60, 120, 140])
    xyxy, score, cls = decode_yolov8(out, conf=0.25, iou=0.45, agnostic=True)
    assert cls.tolist() == [0]
    xyxy, score, cls = decode_yolov8(out, conf=0.25, iou=0.45, class_filter=np.array([1]))
    assert cls.tolist() == [1]
    assert len(decode_yolov8(out, conf=0.95, iou=0.45)[1]) == 0
    assert nms(np.array([[0, 0, 10, 10], [0, 0, 10, 10.0]]), np.array([0.5, 0.6]), 0.5).tolist() == [1]


def _write_crops(root, n=12, seed=0):
    rng = np.random.default_rng(seed)
    for cls, hue in (("red", RED_HUE), ("green", GREEN_HUE)):
        (root / cls).mkdir(parents=True, exist_ok=True)
        for i in range(n):
            cv2.imwrite(str(root / cls / f"{i:03d}.png"), housing_crop(hue, rng, size=(48, 24)))


def avtl(*args):
    return subprocess.run(
        [sys.executable, "-m", "avtl", *map(str, args)], capture_output=True, text=True, timeout=300
    )


def test_cli_hue_histogram_and_classify_crops(tmp_path):
    crops = tmp_path / "crops"
    _write_crops(crops)
    png, cfg = tmp_path / "hue.png", tmp_path / "ranges.yaml"
    r = avtl("vision", "hue-histogram", crops, "--out", png, "--write-config", cfg)
    assert r.returncode == 0, r.stderr
    assert png.stat().st_size > 10_000
    from avtl.models.colour_profile import load_profile

    prof = load_profile(cfg)
    assert prof.classes["red"][0].hue_lookup()[RED_HUE]
    assert prof.classes["green"][0].hue_lookup()[GREEN_HUE]
    r = avtl("vision", "classify-crops", crops, "--ranges", cfg, "--json")
    assert r.returncode == 0, r.stderr
    acc = json.loads(r.stdout)["accuracy"]
    assert acc["overall"]["n"] == 24 and acc["overall"]["accuracy"] == 1.0
    r = avtl("vision", "classify-crops", crops)
    assert r.returncode == 0 and "| overall | 24 | 24 |" in r.stdout


def test_cli_reports_bad_inputs_in_one_line(tmp_path):
    r = avtl("vision", "classify-crops", tmp_path / "nowhere")
    assert (
        r.returncode == 1
        and r.stderr.startswith("avtl vision classify-crops: error:")
        and "Traceback" not in r.stderr
    )
    r = avtl("vision", "evaluate", tmp_path, "--single", tmp_path / "missing.onnx")
    assert r.returncode == 1 and "Traceback" not in r.stderr


def test_box_matcher_matches_classes_by_name_not_index():
    # ground truth lists green first; the detector's class 0 is red: a red box must still match red truth
    m = BoxMatcher(("red", "green"), operating_conf=0.25)
    truth = ground_truth_boxes([[0, 0, 10, 20], [50, 0, 60, 20]], ["green", "red"])
    assert truth.class_names == ("green", "red")
    m.add(dets([[50, 0, 60, 20], [0, 0, 10, 20]], [0.9, 0.8], [0, 1], ("red", "green")), truth)
    pc = m.per_class()
    assert (pc["red"]["tp"], pc["green"]["tp"], pc["red"]["fp"], pc["green"]["fp"]) == (1, 1, 0, 0)


def test_state_tally_percent_table_and_rejects_unscored_truth():
    t = StateTally()
    for truth, pred in [("red", "red"), ("red", "green"), ("green", "unavailable"), ("green", "green")]:
        t.add(LightState(truth), LightState(pred))
    assert t.percent_table() == {
        "green_accuracy": 50.0,
        "red_accuracy": 50.0,
        "overall_accuracy": 50.0,
        "n_green": 2,
        "n_red": 2,
        "n_overall": 4,
        "unavailable": 1,
    }
    with pytest.raises(ValueError, match="only red or green"):
        t.add(LightState.NONE, LightState.RED)


@pytest.fixture(scope="module")
def image_set(tmp_path_factory):
    from avtl.synth.images import ImageSetOptions, generate_images

    out = tmp_path_factory.mktemp("images") / "set"
    generate_images(out, ImageSetOptions(n=12, seed=2, width=640, height=360))
    return out


def _label_counts(labels_dir, names):
    counts = {n: 0 for n in names}
    uniform = 0
    for txt in labels_dir.glob("*.txt"):
        classes = [names[int(line.split()[0])] for line in txt.read_text().splitlines() if line.strip()]
        for c in classes:
            counts[c] += 1
        uniform += len(set(classes)) == 1
    return counts, uniform


def test_evaluate_source_with_shipped_detectors_counts_what_the_labels_hold(image_set, tmp_path):
    from avtl.evaluation.vision import (
        VideoSelection,
        VisionMethods,
        evaluate_source,
        resolve_source,
        write_outputs,
    )
    from avtl.models.colour_profile import load_profile
    from avtl.models.detector import OnnxDetector

    single = OnnxDetector.load("ptl-detector-single")
    multi = OnnxDetector.load("ptl-detector-multi")
    methods = VisionMethods(single, multi, [("paper-au", load_profile("paper-au"))])
    name, kind, items, count = resolve_source(
        image_set / "multi" / "data.yaml", "train", VideoSelection(), None
    )
    section, rows = evaluate_source(name, kind, items, count, methods)
    counts, uniform = _label_counts(image_set / "multi" / "labels" / "train", ("red", "green"))
    assert kind == "yolo" and section["n_items"] == count == len(rows) > 0
    assert single.conf == multi.conf == 0.25  # the low-confidence AP pass gave the thresholds back
    det = section["detection"]
    assert det["single"]["n_boxes"] == counts["red"] + counts["green"]
    assert {c: det["multi"]["per_class"][c]["n_gt"] for c in counts} == counts
    for method, acc in section["accuracy"].items():
        assert acc["overall"]["n"] == uniform, method
        assert acc["overall"]["n"] == acc["red"]["n"] + acc["green"]["n"]
    # the shipped detectors were trained on this generator: most housings are found and classified
    assert det["single"]["recall"] >= 0.6 and det["multi"]["mAP50"] >= 0.6
    assert section["accuracy"]["multi"]["overall"]["accuracy"] >= 0.6
    report = {"sources": [section]}
    paths = write_outputs(tmp_path / "ev", report, rows)
    table = paths["markdown"].read_text()
    overall = section["accuracy"]["single+hsv[paper-au]"]["overall"]["accuracy"]
    assert f"| Single-class YOLO + HSV (paper-au) | {100 * overall:.1f}% |" in table
    detection_rows = paths["detection_csv"].read_text().splitlines()
    assert detection_rows[0].startswith("source,detector,class,n_gt")
    assert sum(r.split(",")[2] == "mean" for r in detection_rows) == 2
    assert len(paths["items_csv"].read_text().splitlines()) == 1 + len(rows)


def test_voc_with_other_class_spellings_scores_like_the_yolo_original(image_set, tmp_path):
    import shutil

    from avtl.datasets.voc import write_voc
    from avtl.datasets.yolo import read_yolo_dataset
    from avtl.evaluation.vision import VideoSelection, VisionMethods, evaluate_source, resolve_source
    from avtl.models.colour_profile import load_profile
    from avtl.models.detector import OnnxDetector

    names, samples = read_yolo_dataset(image_set / "multi" / "data.yaml", "train")
    spelling = {"red": "redlight", "green": "greenlight"}  # as some Roboflow exports name them
    voc = tmp_path / "voc"
    voc.mkdir()
    for s in samples:
        image = voc / s.image_path.name
        shutil.copyfile(s.image_path, image)
        h, w = cv2.imread(str(image)).shape[:2]
        write_voc(
            image.with_suffix(".xml"), image, w, h, s.boxes_xyxy, [spelling[names[i]] for i in s.class_ids]
        )
    methods = VisionMethods(
        OnnxDetector.load("ptl-detector-single"),
        OnnxDetector.load("ptl-detector-multi"),
        [("paper-au", load_profile("paper-au"))],
    )
    sections = {}
    for src in (image_set / "multi" / "data.yaml", voc):
        name, kind, items, count = resolve_source(src, "train", VideoSelection(), None)
        sections[kind], _ = evaluate_source(name, kind, items, count, methods)
    yolo, voc_section = sections["yolo"], sections["voc"]
    assert voc_section["n_items"] == yolo["n_items"] == len(samples)
    assert voc_section["accuracy"] == yolo["accuracy"]  # redlight/greenlight are red/green truth
    assert voc_section["accuracy"]["multi"]["overall"]["n"] > 0
    for detector in ("single", "multi"):  # and their boxes match the red/green detector's classes
        assert voc_section["detection"][detector]["per_class"] == yolo["detection"][detector]["per_class"]


def test_box_matcher_map50_95_drops_with_loose_boxes():
    gt = np.array([[0, 0, 10, 100]])
    tight, loose = BoxMatcher(("ptl",)), BoxMatcher(("ptl",))
    tight.add(dets([[0, 0, 10, 100]], [0.9]), ground_truth_boxes(gt, ["ptl"]))
    loose.add(dets([[0, 0, 10, 70]], [0.9]), ground_truth_boxes(gt, ["ptl"]))  # IoU 0.7
    assert tight.summary()["mAP50-95"] == pytest.approx(1.0)
    # matched at IoU 0.50, 0.55, 0.60, 0.65 and 0.70 of the ten thresholds
    assert loose.summary()["mAP50"] == pytest.approx(1.0)
    assert loose.summary()["mAP50-95"] == pytest.approx(0.5)


def test_box_matcher_size_bucket_ignores_other_sizes_like_coco():
    small = BoxMatcher(("ptl",), operating_conf=0.5, size_range=(0, 32))
    gt = np.array([[0, 0, 10, 20], [100, 0, 140, 200]])  # heights 20 (small) and 200 (large)
    # the large box is found (ignored, neither right nor wrong); an unmatched large box elsewhere is
    # ignored too; an unmatched small box is a false positive
    found = dets([[100, 0, 140, 200], [300, 0, 340, 200], [500, 0, 510, 20]], [0.9, 0.8, 0.7])
    small.add(found, ground_truth_boxes(gt, ["ptl", "ptl"]))
    c = small.per_class()["ptl"]
    assert (c["n_gt"], c["tp"], c["fp"], c["fn"]) == (1, 0, 1, 1)
    large = BoxMatcher(("ptl",), operating_conf=0.5, size_range=(96, float("inf")))
    large.add(found, ground_truth_boxes(gt, ["ptl", "ptl"]))
    c = large.per_class()["ptl"]
    assert (c["n_gt"], c["tp"], c["fp"], c["fn"]) == (1, 1, 1, 0)


def test_heights_at_1080p_follow_the_detector_scale():
    from avtl.evaluation.vision.evaluate import height_at_1080p

    # a 1080p frame: unchanged; a 640x640 photo into 384x640 is scaled by 0.6, a 1080p frame by 1/3
    assert height_at_1080p([30.0], (1080, 1920), (384, 640))[0] == pytest.approx(30.0)
    assert height_at_1080p([100.0], (640, 640), (384, 640))[0] == pytest.approx(180.0)
    assert height_at_1080p([100.0], (540, 960), (384, 640))[0] == pytest.approx(200.0)


def test_signal_boxes_leave_out_other_classes():
    from avtl.evaluation.vision.evaluate import signal_boxes

    truth = ground_truth_boxes(
        np.array([[0, 0, 10, 20], [0, 50, 200, 90], [20, 0, 30, 20]]), ["redlight", "crosswalk", "ptl"]
    )
    kept, left_out = signal_boxes(truth)
    assert kept.class_name == ["redlight", "ptl"] and left_out == 1
