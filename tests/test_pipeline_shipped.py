"""End to end on the shipped models: a short generated clip through the real detector, audio model and
fusion model. The accuracy floor is set from the synthetic benchmark (docs/fusion.md): well below what the
benchmark measured for the same condition, so it only fails when something is broken."""

from __future__ import annotations

import pytest

from avtl.models.registry import DEFAULT_AUDIO, DEFAULT_DETECTOR, DEFAULT_FUSION, models_dir

SHIPPED = all(
    (models_dir() / f"{n}.onnx").is_file() for n in (DEFAULT_DETECTOR, DEFAULT_AUDIO, DEFAULT_FUSION)
)

# Floors (fraction of scored points right) for a 16 s stationary clip at 960x540. On the benchmark's
# stationary clips the shipped models scored 94.0% (feature-level) and 97.4% (decision-level); the floors
# leave room for one short clip's quirks and only fail when something is broken.
FEATURE_FLOOR = 0.75
DECISION_FLOOR = 0.80


@pytest.mark.slow
@pytest.mark.skipif(not SHIPPED, reason="shipped detector, audio and fusion models not in models/")
def test_shipped_models_on_a_generated_clip(tmp_path):
    from avtl.datasets.labelled_video import read_labels
    from avtl.evaluation.fusion import FusionEvaluator
    from avtl.pipeline.runner import Models, run_file
    from avtl.synth.video import generate_video

    clip = generate_video(tmp_path / "clip.mp4", "stationary", 16.0, 11, width=960, height=540)
    models = Models.load()
    decisions = run_file(clip.video_path, models)
    assert len(decisions) == 64
    assert all(d.n_selected == 4 for d in decisions[:-1])
    ev = FusionEvaluator()
    ev.add_video("clip", decisions, read_labels(clip.labels_path))
    block = ev.report()["conditions"]["stationary"]
    assert block["counts"]["overall"] >= 50
    assert block["methods"]["feature"]["overall_accuracy"] >= 100 * FEATURE_FLOOR, block["methods"]
    assert block["methods"]["decision"]["overall_accuracy"] >= 100 * DECISION_FLOOR, block["methods"]
