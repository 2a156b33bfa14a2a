"""HSV pixel counting and the red / green / unavailable decision (the paper's P_red, P_green)."""

import json

import cv2
import numpy as np
import pytest
from vision_fixtures import GREEN_HUE, RED_HUE, housing_crop, hsv_colour

from avtl.core.hsv import (
    DEFAULT_PROFILE,
    NORTH_AMERICA_PROFILE,
    PAPER_PROFILE,
    ColourProfile,
    HSVStateClassifier,
    HueRange,
    crop_box,
    decide,
    pixel_percentages,
)
from avtl.core.types import LightState


def solid(bgr, h=10, w=10):
    img = np.empty((h, w, 3), np.uint8)
    img[:] = bgr
    return img


def test_default_profile_is_the_papers_hues_with_a_low_floor():
    for prof in (PAPER_PROFILE, DEFAULT_PROFILE):
        assert [(r.lo, r.hi) for r in prof.classes["green"]] == [(75, 100)]
        assert [(r.lo, r.hi) for r in prof.classes["red"]] == [(170, 180)]
    assert all(r.s_min == 0 and r.v_min == 0 for rs in PAPER_PROFILE.classes.values() for r in rs)
    assert all((r.s_min, r.v_min) == (60, 80) for rs in DEFAULT_PROFILE.classes.values() for r in rs)


def test_percentages_follow_the_formula():
    img = np.zeros((10, 10, 3), np.uint8)
    img[:3] = hsv_colour(RED_HUE)  # 30 red pixels
    img[3:10, :1] = hsv_colour(GREEN_HUE)  # 7 green pixels
    p_red, p_green = pixel_percentages(img, PAPER_PROFILE)
    assert p_red == pytest.approx(100 * 30 / 37)
    assert p_green == pytest.approx(100 * 7 / 37)
    r = HSVStateClassifier(PAPER_PROFILE).classify(img)
    assert r.state == LightState.RED
    assert (r.red_pixels, r.green_pixels) == (30, 7)
    assert r.confidence == pytest.approx(30 / 37)


def test_no_coloured_pixel_is_zero_zero_and_unavailable():
    grey = solid((40, 40, 40))
    assert pixel_percentages(grey) == (0.0, 0.0)
    r = HSVStateClassifier().classify(grey)
    assert r.state == LightState.UNAVAILABLE and r.confidence == 0.0


def test_tie_and_no_detection_are_unavailable():
    img = np.zeros((2, 10, 3), np.uint8)
    img[0] = hsv_colour(RED_HUE)
    img[1] = hsv_colour(GREEN_HUE)
    clf = HSVStateClassifier()
    assert clf.classify(img).state == LightState.UNAVAILABLE
    assert clf.classify(None).state == LightState.UNAVAILABLE
    assert clf.classify_box(img, None).state == LightState.UNAVAILABLE
    assert clf.classify(img[0:0]).state == LightState.UNAVAILABLE
    assert decide(5, 5).state == LightState.UNAVAILABLE
    assert decide(3, 0, min_pixels=4).state == LightState.UNAVAILABLE
    assert decide(0, 4, min_pixels=4).state == LightState.GREEN


def test_hue_range_bounds_and_wraparound():
    hsv = np.array(
        [[[0, 200, 200], [5, 200, 200], [6, 200, 200], [170, 200, 200], [179, 200, 200]]], np.uint8
    )
    wrap = HueRange(170, 5)
    assert wrap.mask(hsv).tolist() == [[True, True, False, True, True]]
    plain = HueRange(170, 180)
    assert plain.mask(hsv).tolist() == [[False, False, False, True, True]]
    low_s = np.array([[[88, 20, 200], [88, 200, 200], [88, 200, 20]]], np.uint8)
    assert HueRange(75, 100, s_min=60, v_min=60).mask(low_s).tolist() == [[False, True, False]]
    with pytest.raises(ValueError):
        HueRange(0, 200)
    with pytest.raises(ValueError):
        HueRange(10, 20, s_min=100, s_max=50)


def test_profile_round_trips_and_short_form():
    d = json.loads(json.dumps(NORTH_AMERICA_PROFILE.to_dict()))
    assert ColourProfile.from_dict(d) == NORTH_AMERICA_PROFILE
    short = ColourProfile.from_dict({"red": [[170, 180], [0, 4]], "green": [75, 100]})
    assert [(r.lo, r.hi) for r in short.classes["red"]] == [(170, 180), (0, 4)]
    assert [(r.lo, r.hi) for r in short.classes["green"]] == [(75, 100)]
    with pytest.raises(ValueError):
        ColourProfile.from_dict({"red": [[170, 180]]})


def test_synthetic_housing_crops_are_classified():
    rng = np.random.default_rng(1)
    clf = HSVStateClassifier()
    for hue, want in ((RED_HUE, LightState.RED), (GREEN_HUE, LightState.GREEN)):
        states = [clf.classify(housing_crop(hue, rng)).state for _ in range(20)]
        assert states.count(want) == 20
    # Sensor noise on a dark housing with nothing lit gives arbitrary hues, some inside the ranges: hue
    # alone then guesses, while a saturation / value floor leaves it unavailable.
    floored = HSVStateClassifier(DEFAULT_PROFILE)
    dark = [floored.classify(housing_crop(None, rng)).state for _ in range(10)]
    assert dark == [LightState.UNAVAILABLE] * 10


def test_north_american_profile_white_figure_and_orange_hand():
    clf = HSVStateClassifier(NORTH_AMERICA_PROFILE)
    housing = solid((25, 25, 25), 40, 20)
    walk = housing.copy()
    walk[5:20, 5:15] = (235, 240, 240)  # lunar white figure
    hand = housing.copy()
    hand[20:35, 5:15] = hsv_colour(10, 230, 230)  # orange hand
    assert clf.classify(walk).state == LightState.GREEN
    assert clf.classify(hand).state == LightState.RED
    # The paper's hue-only profile cannot see a white figure at all.
    assert HSVStateClassifier(PAPER_PROFILE).classify(walk).state == LightState.UNAVAILABLE


def test_floor_profile_ignores_dark_and_grey_pixels():
    noisy_dark = np.dstack(
        [np.full((10, 10), 90, np.uint8), np.full((10, 10), 120, np.uint8), np.full((10, 10), 25, np.uint8)]
    )
    bgr = cv2.cvtColor(noisy_dark, cv2.COLOR_HSV2BGR)
    assert HSVStateClassifier(PAPER_PROFILE).classify(bgr).state == LightState.GREEN
    floored = PAPER_PROFILE.with_floor(s_min=60, v_min=80)
    assert HSVStateClassifier(floored).classify(bgr).state == LightState.UNAVAILABLE
    assert HSVStateClassifier().classify(bgr).state == LightState.UNAVAILABLE


def test_crop_box_clips_to_the_image():
    img = np.arange(10 * 20 * 3, dtype=np.uint8).reshape(10, 20, 3)
    assert crop_box(img, (2, 3, 8, 9)).shape == (6, 6, 3)
    assert crop_box(img, (-5, -5, 4.2, 3.5)).shape == (4, 5, 3)
    assert crop_box(img, (30, 30, 40, 40)).size == 0
    assert crop_box(img, (5, 5, 5, 9)).size == 0
    assert crop_box(img, (4, 4, 6, 6), pad=0.5).shape == (4, 4, 3)
