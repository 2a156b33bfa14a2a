"""Synthetic PTL housings, street scenes and the ImVisible-like image set."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from avtl.datasets.imvisible import read_imvisible_csv
from avtl.datasets.yolo import read_yolo_dataset, read_yolo_labels
from avtl.synth.images import ImageSetOptions, generate_images, plan_splits, plan_states, render_image
from avtl.synth.ptl import AU_STYLE, NA_STYLE, render_ptl
from avtl.synth.scene import CameraModel, apply_camera, clip_segment, composite, make_street

RED_HUES = (lambda h: (h >= 160) | (h <= 10), "red")
GREEN_HUES = (lambda h: (h >= 66) & (h <= 108), "green")


def lit_hue_fraction(bgr: np.ndarray, box, aspect: str) -> float:
    """Fraction of the saturated, bright pixels inside ``box`` whose hue is the aspect's colour."""
    x0, y0, x1, y1 = (int(round(v)) for v in box)
    hsv = cv2.cvtColor(np.ascontiguousarray(bgr[y0:y1, x0:x1]), cv2.COLOR_BGR2HSV)
    h, s, v = hsv[..., 0].astype(int), hsv[..., 1], hsv[..., 2]
    sel = (s > 70) & (v > 110)
    assert sel.sum() >= 3, f"no lit pixels in {box}"
    test = (RED_HUES if aspect == "red" else GREEN_HUES)[0]
    return float(test(h[sel]).mean())


def inside(inner, outer, tol=0.5) -> bool:
    return (
        inner[0] >= outer[0] - tol
        and inner[1] >= outer[1] - tol
        and inner[2] <= outer[2] + tol
        and inner[3] <= outer[3] + tol
    )


@pytest.mark.parametrize("lighting", ["day", "dusk", "night"])
@pytest.mark.parametrize("aspect", ["red", "green"])
@pytest.mark.parametrize("height", [16, 60, 220])
def test_lit_aspect_hue_and_box(lighting, aspect, height):
    for seed in range(3):
        s = render_ptl(aspect, height, np.random.default_rng(seed), lighting=lighting)
        assert s.bgra.dtype == np.uint8 and s.bgra.shape[2] == 4
        hb = s.housing_box
        assert abs((hb[3] - hb[1]) - height) <= 1
        assert inside(s.lit_box, hb)
        # the lit figure is in the right half of the housing: red on top, green below
        mid = (hb[1] + hb[3]) / 2
        centre_y = (s.lit_box[1] + s.lit_box[3]) / 2
        assert (centre_y < mid) == (aspect == "red")
        assert lit_hue_fraction(s.bgra[..., :3], s.lit_box, aspect) > 0.9
        # the housing itself is opaque (inside its rounded corners)
        x0, y0, x1, y1 = (int(v) for v in hb)
        m = 2 + int(0.1 * (x1 - x0))
        assert s.bgra[y0 + m : y1 - m, x0 + m : x1 - m, 3].min() == 255


def test_hue_spread_follows_paper_ranges():
    rng = np.random.default_rng(0)
    red = np.array([render_ptl("red", 20, rng).hue for _ in range(300)])
    green = np.array([render_ptl("green", 20, rng).hue for _ in range(300)])
    red_unwrapped = np.where(red < 90, red + 180, red)
    in_red = ((red_unwrapped >= 170) & (red_unwrapped <= 180)).mean()
    in_green = ((green >= 75) & (green <= 100)).mean()
    assert 0.75 < in_red < 1.0 and 0.8 < in_green < 1.0  # mostly inside, some outside
    assert (red_unwrapped > 180).any()  # some reds wrap past 180 to 0-5
    assert green.std() > 3 and red_unwrapped.std() > 2
    # every draw stays inside the style's declared bounds
    lo, hi = AU_STYLE.red_hue[2]
    assert (red_unwrapped >= lo).all() and (red_unwrapped <= hi).all()
    lo, hi = AU_STYLE.green_hue[2]
    assert (green >= lo).all() and (green <= hi).all()


def test_dark_aspect_and_styles():
    s = render_ptl("dark", 80, np.random.default_rng(1), lighting="night")
    assert s.lit_box is None and s.hue is None
    hsv = cv2.cvtColor(s.bgra[..., :3], cv2.COLOR_BGR2HSV)
    assert hsv[..., 2].max() < 90  # nothing lit
    na = render_ptl("green", 120, np.random.default_rng(1), style=NA_STYLE, lighting="dusk")
    x0, y0, x1, y1 = (int(round(v)) for v in na.lit_box)
    lit = cv2.cvtColor(na.bgra[y0:y1, x0:x1, :3], cv2.COLOR_BGR2HSV)
    bright = lit[..., 2] > 200
    assert np.median(lit[..., 1][bright]) < 80  # white walking figure
    assert AU_STYLE.name == "au"
    with pytest.raises(ValueError):
        render_ptl("blue", 50, np.random.default_rng(0))


def test_render_is_deterministic():
    a = render_ptl("green", 75, np.random.default_rng(5), lighting="dusk")
    b = render_ptl("green", 75, np.random.default_rng(5), lighting="dusk")
    assert np.array_equal(a.bgra, b.bgra) and a.lit_box == b.lit_box


def test_street_geometry_and_determinism():
    a = make_street(640, 360, np.random.default_rng(3), "dusk")
    b = make_street(640, 360, np.random.default_rng(3), "dusk")
    assert np.array_equal(a.image, b.image)
    assert a.image.shape == (360, 640, 3)
    x1, y1, x2, y2 = a.crossing_midline
    assert all(0 <= v <= 640 for v in (x1, x2)) and all(0 <= v <= 360 for v in (y1, y2))
    assert y2 < y1  # from near (bottom) to the far kerb
    assert a.anchors
    for anc in a.anchors:
        lo, hi = anc.height_range
        assert 0 < lo < hi
        assert anc.bottom_y < a.far_kerb_y  # housings hang above the kerb
    night = make_street(640, 360, np.random.default_rng(3), "night")
    day = make_street(640, 360, np.random.default_rng(3), "day")
    assert night.image.mean() < day.image.mean()


def test_composite_clips_and_blends():
    dst = np.full((50, 60, 3), 100, np.uint8)
    spr = np.zeros((20, 20, 4), np.uint8)
    spr[..., 2] = 255
    spr[..., 3] = 255
    composite(dst, spr, -10, 40)  # half off the left and bottom edges
    assert (dst[40:, :10, 2] == 255).all() and (dst[:40, :, 2] == 100).all() and (dst[:, 10:, 2] == 100).all()
    composite(dst, spr, 100, 100)  # fully outside: no-op
    half = np.full((10, 10, 3), 0, np.uint8)
    s2 = np.zeros((10, 10, 4), np.uint8)
    s2[..., :3] = 200
    s2[..., 3] = 128
    composite(half, s2, 0, 0)
    assert abs(int(half[5, 5, 0]) - 100) <= 1
    sub = np.zeros((30, 30, 3), np.uint8)
    composite(sub, spr, 5.5, 5.5)  # sub-pixel placement keeps the colour and spreads the edge
    assert sub[10, 10, 2] >= 250 and 0 < sub[5, 10, 2] < 255


def test_camera_model_is_deterministic_and_shapes():
    img = make_street(320, 180, np.random.default_rng(0), "night").image
    c1 = CameraModel(np.random.default_rng(9), "night", 320, 180, glare=True)
    c2 = CameraModel(np.random.default_rng(9), "night", 320, 180, glare=True)
    o1, o2 = c1.apply(img, 3), c2.apply(img, 3)
    assert np.array_equal(o1, o2) and o1.shape == img.shape and not np.array_equal(o1, img)
    assert not np.array_equal(c1.apply(img, 0), c1.apply(img, 1))  # noise changes between frames
    with pytest.raises(ValueError):
        c1.apply(np.zeros((10, 10, 3), np.uint8))
    s1 = apply_camera(img, np.random.default_rng(2), "day", jpeg_quality=50)
    s2 = apply_camera(img, np.random.default_rng(2), "day", jpeg_quality=50)
    assert np.array_equal(s1, s2)


def test_clip_segment():
    assert clip_segment((-10, 50), (50, 50), 100, 100) == (0.0, 50.0, 50.0, 50.0)
    assert clip_segment((200, 200), (300, 300), 100, 100) is None


def test_plans_follow_paper_proportions():
    states = plan_states(3192, 0)
    assert states.count("red") == 1477 and states.count("green") == 1303 and states.count("none") == 412
    splits = plan_splits(states, 0)
    assert abs(splits.count("train") / len(splits) - 0.7) < 0.01
    assert plan_states(50, 1) == plan_states(50, 1) and plan_states(50, 1) != plan_states(50, 2)


def test_render_image_labels_hold_lit_aspect():
    opts = ImageSetOptions(n=40, seed=3, width=640, height=360, two_ptl_fraction=0.5, occlusion_fraction=0.0)
    checked = 0
    for i in range(14):
        img, rec = render_image(i, ["red", "green"][i % 2], "train", opts)
        img2, rec2 = render_image(i, ["red", "green"][i % 2], "train", opts)
        assert np.array_equal(img, img2) and rec.to_dict() == rec2.to_dict()
        assert rec.boxes
        for box, lit, cls in zip(rec.boxes, rec.lit_boxes, rec.classes, strict=True):
            assert 0 <= box[0] < box[2] <= 640 and 0 <= box[1] < box[3] <= 360
            if lit is None or lit[0] < 0 or lit[1] < 0 or lit[2] > 640 or lit[3] > 360:
                continue
            assert inside(lit, box)
            if box[3] - box[1] >= 12:  # big enough that the camera's blur/noise leave the hue intact
                assert lit_hue_fraction(img, lit, cls) > 0.6, (i, cls, rec.lighting)
                checked += 1
    assert checked >= 8


def _tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_generate_layout_labels_and_determinism(tmp_path):
    opts = ImageSetOptions(n=14, seed=11, width=320, height=180, workers=1)
    a, b = tmp_path / "a", tmp_path / "b"
    man = generate_images(a, opts, preview=True)
    generate_images(b, ImageSetOptions(n=14, seed=11, width=320, height=180, workers=2))
    ta, tb = _tree(a), _tree(b)
    ta.pop("manifest.json"), tb.pop("manifest.json"), ta.pop("preview.png")
    assert ta == tb  # pixels, labels, CSV, crops identical whatever the worker count
    assert man["counts"]["images"] == 14 and (a / "preview.png").stat().st_size > 1000
    names, samples = read_yolo_dataset(a / "single" / "data.yaml", split="train")
    assert names == ["ptl"] and samples
    mnames, _ = read_yolo_dataset(a / "multi" / "data.yaml", split="train")
    assert mnames == ["red", "green"]
    records = {
        json.loads(line)["file"]: json.loads(line)
        for line in (a / "annotations.jsonl").read_text().splitlines()
    }
    rows = read_imvisible_csv(a / "imvisible.csv")
    assert len(rows) == 14 and len(records) == 14
    seen_negative = False
    for row in rows:
        rec = records[row.file]
        assert row.mode == {"red": 0, "green": 1, "none": 4}[rec["state"]]
        img_path = a / "single" / "images" / rec["split"] / row.file
        multi_path = a / "multi" / "images" / rec["split"] / row.file
        assert os.path.samefile(img_path, multi_path) or img_path.read_bytes() == multi_path.read_bytes()
        img = cv2.imread(str(img_path))
        assert img.shape == (180, 320, 3)
        stem = Path(row.file).stem
        boxes, ids = read_yolo_labels(a / "single" / "labels" / rec["split"] / f"{stem}.txt", 320, 180)
        mboxes, mids = read_yolo_labels(a / "multi" / "labels" / rec["split"] / f"{stem}.txt", 320, 180)
        if rec["state"] == "none":
            seen_negative = True
            assert len(boxes) == 0 and len(mboxes) == 0
            assert (a / "single" / "labels" / rec["split"] / f"{stem}.txt").read_text() == ""
            continue
        assert len(boxes) >= 1 and (ids == 0).all()
        assert np.allclose(boxes, mboxes, atol=0.01)
        assert [["red", "green"][i] for i in mids] == rec["classes"]
        assert (boxes[:, :2] >= 0).all() and (boxes[:, 2] <= 320).all() and (boxes[:, 3] <= 180).all()
        assert 0 <= min(row.midline) and max(row.midline[0], row.midline[2]) <= 320
    assert seen_negative
    crops = list((a / "crops" / "red").glob("*.png")) + list((a / "crops" / "green").glob("*.png"))
    assert crops


def test_cli_writes_layout(tmp_path):
    out = tmp_path / "set"
    env = dict(os.environ, AVTL_NO_PROGRESS="1")
    cmd = [sys.executable, "-m", "avtl", "synth", "images", "--out", str(out), "--n", "6", "--seed", "2"]
    res = subprocess.run(
        cmd + ["--width", "256", "--height", "144", "--workers", "1", "--preview"],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    for rel in ("single/data.yaml", "multi/data.yaml", "imvisible.csv", "manifest.json", "preview.png"):
        assert (out / rel).is_file(), rel
    for split in ("train", "val", "test"):
        assert (out / "single" / "images" / split).is_dir() and (out / "multi" / "labels" / split).is_dir()
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["seed"] == 2 and manifest["counts"]["images"] == 6
    bad = subprocess.run(cmd[:-2] + ["--n", "0"], capture_output=True, text=True, env=env, timeout=120)
    assert bad.returncode != 0 and "error" in bad.stderr.lower()


def test_existing_output_needs_overwrite(tmp_path):
    opts = ImageSetOptions(n=3, seed=0, width=160, height=96)
    generate_images(tmp_path / "s", opts)
    with pytest.raises(ValueError, match="overwrite"):
        generate_images(tmp_path / "s", opts)
    stale = tmp_path / "s" / "single" / "images" / "train" / "stale.jpg"
    stale.write_bytes(b"x")
    generate_images(tmp_path / "s", opts, overwrite=True)
    assert not stale.exists() and (tmp_path / "s" / "manifest.json").exists()
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="did not write"):
        generate_images(tmp_path / "other", opts, overwrite=True)
    assert (tmp_path / "other" / "notes.txt").exists()
