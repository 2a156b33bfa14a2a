"""Contact sheets: grids of labelled tiles (frames, crops, spectrograms) written as one PNG."""

from __future__ import annotations

import cv2
import numpy as np


def fit_tile(image: np.ndarray, width: int, height: int) -> np.ndarray:
    """Letterbox ``image`` (BGR or grey) into a ``height x width`` BGR tile on dark grey."""
    if image.ndim == 2:
        image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    h, w = image.shape[:2]
    s = min(width / w, height / h)
    nw, nh = max(1, round(w * s)), max(1, round(h * s))
    interp = cv2.INTER_AREA if s < 1 else cv2.INTER_NEAREST
    resized = cv2.resize(image, (nw, nh), interpolation=interp)
    tile = np.full((height, width, 3), 32, np.uint8)
    y0, x0 = (height - nh) // 2, (width - nw) // 2
    tile[y0 : y0 + nh, x0 : x0 + nw] = resized
    return tile


def contact_sheet(
    tiles: list[tuple[str, np.ndarray]], columns: int = 4, tile_size: tuple[int, int] = (480, 270)
) -> np.ndarray:
    """Grid of ``(caption, image)`` tiles, each letterboxed to ``tile_size`` (w, h), caption above it."""
    tw, th = tile_size
    cap_h = 22
    rows = max(1, -(-len(tiles) // columns))
    sheet = np.full((rows * (th + cap_h), columns * tw, 3), 16, np.uint8)
    for i, (caption, img) in enumerate(tiles):
        r, c = divmod(i, columns)
        y, x = r * (th + cap_h), c * tw
        cv2.putText(
            sheet,
            caption[:60],
            (x + 4, y + 16),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.45,
            (230, 230, 230),
            1,
            cv2.LINE_AA,
        )
        sheet[y + cap_h : y + cap_h + th, x : x + tw] = fit_tile(img, tw, th)
    return sheet


def spectrogram_image(
    samples: np.ndarray,
    sample_rate: int,
    width: int = 480,
    height: int = 200,
    n_fft: int = 512,
    max_hz: float | None = 8000.0,
) -> np.ndarray:
    """A log-magnitude spectrogram as a BGR image (time left to right, frequency bottom to top)."""
    x = np.asarray(samples, np.float32)
    hop = max(1, n_fft // 4)
    if len(x) < n_fft:
        x = np.pad(x, (0, n_fft - len(x)))
    n = 1 + (len(x) - n_fft) // hop
    idx = np.arange(n_fft)[None, :] + hop * np.arange(n)[:, None]
    spec = np.abs(np.fft.rfft(x[idx] * np.hanning(n_fft)[None, :], axis=1)).T
    if max_hz is not None:
        spec = spec[: max(2, int(len(spec) * min(1.0, max_hz / (sample_rate / 2))))]
    db = 20 * np.log10(spec + 1e-6)
    db = np.clip((db - (db.max() - 80)) / 80, 0, 1)
    img = (np.flipud(db) * 255).astype(np.uint8)
    img = cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA)
    return cv2.applyColorMap(img, cv2.COLORMAP_MAGMA)
