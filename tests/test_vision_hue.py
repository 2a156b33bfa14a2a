"""Hue calibration recovers the ranges of crops whose hues the test controls."""

import numpy as np
import pytest
from vision_fixtures import housing_crop

from avtl.core.hsv import HSVStateClassifier
from avtl.core.hue import class_hue_histograms, fit_hue_ranges, fit_profile, hue_histogram
from avtl.core.types import LightState


def crops(red_hue, green_hue, n, seed=0, jitter=3):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        out.append((housing_crop(red_hue, rng, hue_jitter=jitter), "red"))
        out.append((housing_crop(green_hue, rng, hue_jitter=jitter), "green"))
    return out


def covers(r, hue):
    return bool(r.hue_lookup()[hue % 180])


def test_histogram_counts_hues():
    rng = np.random.default_rng(0)
    h = hue_histogram(housing_crop(60, rng, lit_frac=0.5, hue_jitter=0), normalise=False)
    assert h.shape == (180,)
    assert h[60] >= 0.4 * 60 * 30
    assert hue_histogram(np.zeros((0, 0, 3), np.uint8)).sum() == 0


@pytest.mark.parametrize("red_hue,green_hue", [(175, 88), (3, 60), (178, 95)])
def test_calibration_recovers_controlled_hues(red_hue, green_hue):
    profile, hists, used = fit_profile(crops(red_hue, green_hue, 30), mass=0.9)
    red, green = profile.classes["red"][0], profile.classes["green"][0]
    for d in range(-2, 3):
        assert covers(red, red_hue + d), (red, red_hue)
        assert covers(green, green_hue + d), (green, green_hue)
    # Tight: no wider than the drawn jitter (+-3) plus smoothing, and excluding the other class's hues.
    width = lambda r: (r.hi - r.lo) % 180 + 1  # noqa: E731
    assert width(red) <= 13 and width(green) <= 13
    assert not covers(red, green_hue) and not covers(green, red_hue)
    assert used == {"red": 30, "green": 30}
    # And the calibrated profile classifies fresh crops of those hues.
    clf = HSVStateClassifier(profile)
    fresh = crops(red_hue, green_hue, 10, seed=5)
    assert all(clf.classify(c).state == LightState(name) for c, name in fresh)


def test_wraparound_range_is_fitted():
    profile, _, _ = fit_profile(crops(179, 80, 20, jitter=4))
    red = profile.classes["red"][0]
    assert red.wraps and covers(red, 177) and covers(red, 1)


def test_balance_truncates_the_larger_class():
    data = crops(175, 88, 10) + [(c, n) for c, n in crops(175, 88, 5, seed=2) if n == "green"]
    _, used = class_hue_histograms(data)
    assert used == {"red": 10, "green": 10}
    _, used = class_hue_histograms(data, balance=False)
    assert used == {"red": 10, "green": 15}


def test_identical_classes_cannot_be_separated():
    same = [(c, "red") for c, _ in crops(100, 100, 5)] + [(c, "green") for c, _ in crops(100, 100, 5, 1)]
    hists, _ = class_hue_histograms(same)
    ranges = fit_hue_ranges({"red": hists["red"], "green": hists["red"]})
    assert ranges == {}
    with pytest.raises(ValueError):
        fit_profile([(c, "red") for c, _ in crops(175, 88, 3)])
