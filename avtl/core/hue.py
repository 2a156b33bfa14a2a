"""Hue histograms of PTL crops and the fitting of per-class hue ranges (the paper's figure hue_a).

The paper converts every red and every green housing box of its stationary, unoccluded robot video to HSV,
averages the per-hue pixel counts per class, and reads the ranges off the plot (green 75-100, red 170-180).
``class_hue_histograms`` computes those averaged histograms; ``fit_hue_ranges`` turns them into ranges
automatically:

1. Each class's histogram is normalised to a distribution over the 180 hues and lightly smoothed around the
   hue circle.
2. Hues common to every class (the dark housing, the background) cancel: a class's *exclusive* mass at hue
   ``h`` is ``max(0, p_c(h) - dominance * max_other p_o(h))`` (dominance 2 by default).
3. From the exclusive-mass peak, a contiguous interval (wrapping if needed) grows towards the heavier
   neighbour until it holds ``mass`` of the exclusive mass reachable without crossing a hue where the class
   has less than ``min_share`` of its peak exclusive mass (another class dominating there included); it
   never overlaps another class's interval.

Pure: numpy and cv2 on arrays.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from avtl.core.hsv import HUE_MAX, ColourProfile, HueRange, to_hsv


def hue_histogram(bgr_crop: np.ndarray, s_min: int = 0, v_min: int = 0, normalise: bool = True) -> np.ndarray:
    """Pixel count per OpenCV hue 0..179 of a BGR crop (pixels below ``s_min`` / ``v_min``, and achromatic
    pixels, S = 0, left out).

    ``normalise`` divides by the number of pixels counted, so that crops of different sizes weigh the same
    in an average (the paper's "averaged" histogram); an empty selection gives all zeros.
    """
    if bgr_crop.size == 0:
        return np.zeros(HUE_MAX, np.float64)
    hsv = to_hsv(bgr_crop).reshape(-1, 3)
    # Hue is undefined for achromatic pixels; OpenCV reports 0 for them, which would pile greys onto red.
    keep = hsv[:, 1] >= max(1, s_min)
    if v_min:
        keep &= hsv[:, 2] >= v_min
    hist = np.bincount(hsv[keep, 0], minlength=HUE_MAX)[:HUE_MAX].astype(np.float64)
    if normalise and hist.sum() > 0:
        hist /= hist.sum()
    return hist


def class_hue_histograms(
    crops: Iterable[tuple[np.ndarray, str]],
    classes: Iterable[str] = ("red", "green"),
    s_min: int = 0,
    v_min: int = 0,
    balance: bool = True,
    normalise: bool = True,
) -> tuple[dict[str, np.ndarray], dict[str, int]]:
    """Average hue histogram per class over ``(crop, class_name)`` pairs, and the crops used per class.

    ``balance`` keeps only the first ``n_min`` crops of every class, ``n_min`` the smallest class's count,
    as the paper limited green to the first 1020 data points to match red. Classes not in ``classes`` are
    ignored.
    """
    classes = list(classes)
    per_class: dict[str, list[np.ndarray]] = {c: [] for c in classes}
    for crop, name in crops:
        if name in per_class and crop is not None and crop.size:
            per_class[name].append(hue_histogram(crop, s_min, v_min, normalise))
    if balance:
        n = min((len(v) for v in per_class.values() if v), default=0)
        per_class = {c: v[:n] for c, v in per_class.items()}
    hists = {c: (np.mean(v, axis=0) if v else np.zeros(HUE_MAX)) for c, v in per_class.items()}
    used = {c: len(v) for c, v in per_class.items()}
    return hists, used


def _circular_smooth(p: np.ndarray, width: int) -> np.ndarray:
    if width <= 1:
        return p
    kernel = np.ones(width) / width
    padded = np.concatenate([p[-width:], p, p[:width]])
    return np.convolve(padded, kernel, mode="same")[width:-width]


def exclusive_mass(
    hists: dict[str, np.ndarray], smooth: int = 3, dominance: float = 2.0
) -> dict[str, np.ndarray]:
    """Per class, ``max(0, p_class(h) - dominance * max_other p_other(h))`` over the hues ``h``.

    With ``dominance`` 1 this is the part of the class's distribution no other class has at that hue; 2 (the
    default) also discards hues both classes have a lot of, where one has only somewhat more (background
    colours that differ between the frames of each class rather than the light's colour)."""
    dist = {}
    for c, h in hists.items():
        h = np.asarray(h, np.float64)
        total = h.sum()
        dist[c] = _circular_smooth(h / total if total > 0 else h, smooth)
    out = {}
    for c, p in dist.items():
        others = [q for o, q in dist.items() if o != c]
        rival = np.max(others, axis=0) if others else np.zeros_like(p)
        out[c] = np.clip(p - dominance * rival, 0, None)
    return out


def _grow_interval(
    excl: np.ndarray, blocked: np.ndarray, mass: float, min_share: float = 0.1
) -> tuple[int, int] | None:
    """Contiguous circular interval around the peak of ``excl`` holding ``mass`` of its reachable mass.

    The reachable region stops at hues whose exclusive mass is under ``min_share`` of the peak's, so that
    a long tail of noise-level differences (sensor noise on a dark housing spreads over every hue) is not
    swallowed.
    """
    n = len(excl)
    if excl.max() <= 0:
        return None
    peak = int(np.argmax(excl))
    floor = max(min_share * excl[peak], 0.0)

    def open_(i: int) -> bool:
        return excl[i % n] > floor and not blocked[i % n]

    left = right = peak
    while open_(left - 1) and (right - left + 1) < n:
        left -= 1
    while open_(right + 1) and (right - left + 1) < n:
        right += 1
    reachable = sum(excl[i % n] for i in range(left, right + 1))
    lo = hi = peak
    acc = excl[peak]
    while acc < mass * reachable:
        can_l = lo > left
        can_r = hi < right
        if not (can_l or can_r):
            break
        wl = excl[(lo - 1) % n] if can_l else -1.0
        wr = excl[(hi + 1) % n] if can_r else -1.0
        if wl >= wr:
            lo -= 1
            acc += wl
        else:
            hi += 1
            acc += wr
    return lo % n, hi % n


def fit_hue_ranges(
    hists: dict[str, np.ndarray],
    mass: float = 0.9,
    smooth: int = 3,
    s_min: int = 0,
    v_min: int = 0,
    min_share: float = 0.1,
    dominance: float = 2.0,
) -> dict[str, HueRange]:
    """One hue range per class from averaged histograms (see the module docstring for the method).

    ``mass``: fraction of a class's reachable exclusive mass the range must hold; ``min_share``: hues with
    less exclusive mass than this share of the peak's end the reachable region. ``s_min`` / ``v_min`` are
    copied into the ranges (use the values the histograms were computed with). A class with no exclusive
    mass gets no range (it is missing from the result).
    """
    if not 0 < mass <= 1:
        raise ValueError(f"mass must be in (0, 1], got {mass}")
    excl = exclusive_mass(hists, smooth, dominance)
    # Classes with the most concentrated exclusive mass are fitted first, so weaker ones cannot take a hue
    # a stronger one owns.
    order = sorted(excl, key=lambda c: -float(excl[c].max()))
    taken = np.zeros(HUE_MAX, bool)
    ranges: dict[str, HueRange] = {}
    for c in order:
        e = excl[c].copy()
        e[taken] = 0
        got = _grow_interval(e, taken, mass, min_share)
        if got is None:
            continue
        lo, hi = got
        idx = np.arange(lo, hi + 1) if lo <= hi else np.r_[lo:HUE_MAX, 0 : hi + 1]
        taken[idx] = True
        # OpenCV's top hue is 179; the paper writes the top of the scale as 180.
        ranges[c] = HueRange(lo, HUE_MAX if hi == HUE_MAX - 1 else hi, s_min=s_min, v_min=v_min)
    return ranges


def fit_profile(
    crops: Iterable[tuple[np.ndarray, str]],
    mass: float = 0.9,
    s_min: int = 0,
    v_min: int = 0,
    smooth: int = 3,
    balance: bool = True,
    name: str = "calibrated",
) -> tuple[ColourProfile, dict[str, np.ndarray], dict[str, int]]:
    """Fit a ``ColourProfile`` to red / green crops; also returns the histograms and crop counts.

    Raises ``ValueError`` when a class has no crop or no hue of its own.
    """
    hists, used = class_hue_histograms(crops, ("red", "green"), s_min, v_min, balance)
    for c, n in used.items():
        if n == 0:
            raise ValueError(f"no {c} crops to calibrate from")
    ranges = fit_hue_ranges(hists, mass, smooth, s_min, v_min)
    missing = [c for c in ("red", "green") if c not in ranges]
    if missing:
        raise ValueError(f"no hue is specific to {missing}: the classes' histograms overlap entirely")
    desc = f"fitted from {used['red']} red and {used['green']} green crops, mass {mass}"
    if s_min or v_min:
        desc += f", pixels with S>={s_min} and V>={v_min}"
    profile = ColourProfile({c: [r] for c, r in ranges.items()}, name=name, description=desc)
    return profile, hists, used
