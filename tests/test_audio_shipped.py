"""The shipped audio models load by name, match their manifests and classify synthetic crossing audio."""

from __future__ import annotations

import numpy as np
import pytest

from avtl.core.types import BINARY_CLASSES
from avtl.models.audio_classifier import AudioClassifier


@pytest.mark.parametrize("name", ["audio-rf-au", "audio-rf-us", "audio-rf-au-mean"])
def test_shipped_model_loads_with_its_configuration(name):
    clf = AudioClassifier.load(name)  # verifies the sha256 against the manifest
    assert clf.classes == BINARY_CLASSES and clf.frame_s == 0.25
    assert clf.config.n_mfcc == 24 and not clf.config.include_c0 and clf.config.sample_rate == 16000
    metrics = clf.manifest.metrics
    assert metrics["test"]["accuracy"] > 0.8 and metrics["onnx_max_abs_diff_vs_sklearn"] < 1e-5
    p = clf.predict_proba(np.zeros(4000, np.float32))
    assert p.shape == (2,) and abs(float(p.sum()) - 1.0) < 1e-5


@pytest.mark.parametrize("profile", ["au", "us"])
def test_shipped_model_follows_a_rendered_light_cycle(profile):
    from avtl.synth.audio import crossing_track
    from avtl.synth.timeline import make_cycle, state_at

    clf = AudioClassifier.load(f"audio-rf-{profile}")
    seconds, rate = 40.0, 48000
    phases = make_cycle(seconds, 7)
    samples = crossing_track(phases, seconds, rate, 7, profile=profile, condition="stationary")
    starts, proba = clf.predict_proba_signal(samples, rate)
    truth = np.array([BINARY_CLASSES.index(state_at(phases, s + 0.125).value) for s in starts])
    accuracy = float((proba.argmax(axis=1) == truth).mean())
    # Both states must be present and recognised well above chance (held-out ~95-99 %, videos ~90 %).
    assert len(set(truth.tolist())) == 2
    assert accuracy > 0.75, accuracy
