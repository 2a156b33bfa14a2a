"""Scoring rules of avtl evaluate: ground truth per data point, unavailable counts as wrong, tables."""

from __future__ import annotations

import pytest

from avtl.core.decision import Decision, MethodResult
from avtl.core.types import Condition, Interval, LightState
from avtl.evaluation.fusion import FusionEvaluator, markdown_tables, point_truth

R, G, N = LightState.RED, LightState.GREEN, LightState.NONE
S = Condition.STATIONARY
LABELS = [Interval(0.0, 1.1, R, S), Interval(1.1, 2.0, G, S), Interval(2.0, 2.5, N, S)]


def test_point_truth_rules():
    assert point_truth(0.0, 0.25, LABELS) == (R, "stationary", "scored")
    assert point_truth(1.0, 1.25, LABELS)[2] == "straddle"
    assert point_truth(1.0, 1.25, LABELS, straddle="majority") == (G, "stationary", "scored")
    assert point_truth(2.0, 2.25, LABELS)[2] == "none"
    assert point_truth(5.0, 5.25, LABELS) == (None, None, "none")


def _decision(start, vision, audio):
    d = Decision(start, start + 0.25)
    d.methods = {"vision": MethodResult(vision, 0.9), "audio": MethodResult(audio, 0.8)}
    d.timings = {"total": 0.01}
    return d


def test_tables_count_unavailable_as_wrong_and_report_exclusions():
    U = LightState.UNAVAILABLE
    decisions = [
        _decision(0.0, R, R),
        _decision(0.25, U, R),
        _decision(0.5, R, G),
        _decision(1.0, G, G),  # straddles 1.1: left out
        _decision(1.25, G, R),
        _decision(1.5, U, G),
        _decision(2.0, G, G),  # truth none: left out
    ]
    ev = FusionEvaluator(methods=["vision", "audio"])
    ev.add_video("v", decisions, LABELS)
    rep = ev.report()
    st = rep["conditions"]["stationary"]
    assert st["counts"] == {"green": 2, "red": 3, "overall": 5}
    assert st["excluded"] == {"straddle": 1, "none": 1}
    v, a = st["methods"]["vision"], st["methods"]["audio"]
    assert v["red_accuracy"] == pytest.approx(200 / 3, abs=0.01) and v["green_accuracy"] == 50.0
    assert v["overall_accuracy"] == 60.0 and v["unavailable"] == 2
    assert a["red_accuracy"] == pytest.approx(200 / 3, abs=0.01) and a["green_accuracy"] == 50.0
    assert st["paper"]["methods"]["vision"]["overall_accuracy"] == 98.5
    assert rep["timing_ms_per_point"]["total"]["mean"] == pytest.approx(10.0)
    md = markdown_tables(rep)
    assert "| Vision-only | 50.0% | 66.7% | 60.0% | 99.3% | 97.1% | 98.5% |" in md


def test_onset_scoring():
    d = [Decision(0.0, 0.25), Decision(1.0, 1.25, onset_detected=True, onset_time_s=1.15)]
    d.append(Decision(1.75, 2.0, onset_detected=True, onset_time_s=1.9))  # matches nothing: false alarm
    ev = FusionEvaluator(methods=[])
    ev._score_onsets(d, LABELS)
    assert ev.onset["true"] == 1 and ev.onset["hit"] == 1 and ev.onset["false"] == 1
