"""Small, deterministic inputs for the vision tests: housing-like crops and a tiny YOLO dataset."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

# OpenCV hues (0-179) of the lit figures drawn by these fixtures.
RED_HUE = 175
GREEN_HUE = 88


def hsv_colour(h: int, s: int = 230, v: int = 240) -> tuple[int, int, int]:
    px = np.array([[[h, s, v]]], np.uint8)
    b, g, r = cv2.cvtColor(px, cv2.COLOR_HSV2BGR)[0, 0]
    return int(b), int(g), int(r)


def housing_crop(
    hue: int | None, rng: np.random.Generator, size=(60, 30), lit_frac=0.25, hue_jitter=3
) -> np.ndarray:
    """A dark grey housing (noisy) with a lit blob of ``hue`` (None: nothing lit) covering ``lit_frac``."""
    h, w = size
    img = rng.normal(35, 6, (h, w, 3)).clip(0, 255).astype(np.uint8)
    if hue is not None:
        n = int(lit_frac * h * w)
        side_h = max(2, int(np.sqrt(n * 2)))
        side_w = max(2, n // side_h)
        y0 = rng.integers(0, max(1, h - side_h))
        x0 = rng.integers(0, max(1, w - side_w))
        hh = ((hue + rng.integers(-hue_jitter, hue_jitter + 1, (side_h, side_w))) % 180).astype(np.uint8)
        ss = rng.integers(180, 256, (side_h, side_w)).astype(np.uint8)
        vv = rng.integers(190, 256, (side_h, side_w)).astype(np.uint8)
        patch = cv2.cvtColor(np.dstack([hh, ss, vv]), cv2.COLOR_HSV2BGR)
        img[y0 : y0 + side_h, x0 : x0 + side_w] = patch[: h - y0, : w - x0]
    return img


def draw_scene(rng: np.random.Generator, width: int, height: int, state: str):
    """A plain background with one PTL-like housing; returns the image and its box (xyxy)."""
    img = np.empty((height, width, 3), np.uint8)
    img[:] = rng.integers(90, 200, 3)
    img = (img.astype(np.int16) + rng.normal(0, 8, img.shape)).clip(0, 255).astype(np.uint8)
    bh = int(rng.integers(height // 4, height // 2))
    bw = max(6, bh // 2)
    x1 = int(rng.integers(0, width - bw))
    y1 = int(rng.integers(0, height - bh))
    cv2.rectangle(img, (x1, y1), (x1 + bw - 1, y1 + bh - 1), (30, 30, 30), -1)
    hue = 175 if state == "red" else 88
    cy = y1 + (bh // 4 if state == "red" else 3 * bh // 4)
    cv2.circle(img, (x1 + bw // 2, cy), max(2, bw // 3), hsv_colour(hue), -1)
    return img, (x1, y1, x1 + bw, y1 + bh)


def make_tiny_yolo_dataset(root: Path, n_train=20, n_val=8, size=(96, 128), seed=0) -> Path:
    """A two-class (red, green) YOLO dataset of ``size`` (h, w) images; returns its data.yaml."""
    rng = np.random.default_rng(seed)
    h, w = size
    for split, n in (("train", n_train), ("val", n_val)):
        (root / "images" / split).mkdir(parents=True, exist_ok=True)
        (root / "labels" / split).mkdir(parents=True, exist_ok=True)
        for i in range(n):
            state = "red" if i % 2 == 0 else "green"
            img, (x1, y1, x2, y2) = draw_scene(rng, w, h, state)
            stem = f"{split}_{i:03d}"
            cv2.imwrite(str(root / "images" / split / f"{stem}.jpg"), img)
            cls = 0 if state == "red" else 1
            cx, cy, bw, bh = (x1 + x2) / 2 / w, (y1 + y2) / 2 / h, (x2 - x1) / w, (y2 - y1) / h
            (root / "labels" / split / f"{stem}.txt").write_text(
                f"{cls} {cx:.6f} {cy:.6f} {bw:.6f} {bh:.6f}\n"
            )
    data = root / "data.yaml"
    data.write_text(
        f"path: {root.resolve()}\ntrain: images/train\nval: images/val\nnames:\n  0: red\n  1: green\n"
    )
    return data
