"""Synchronisation, fusion arithmetic, temporal filter and onset detector on arrays we construct."""

from __future__ import annotations

import numpy as np
import pytest

from avtl.core.decision import Decision, MethodResult, csv_columns
from avtl.core.fusion import (
    AbstainRule,
    FrameObservation,
    decision_level,
    feature_vector,
    hsv_decision,
    summarize_vision,
)
from avtl.core.onset import GreenClock, OnsetDetector, detect_onsets
from avtl.core.sync import (
    DataPointAssembler,
    SelectionPolicy,
    assign_frames,
    chunk_audio,
    select_frames,
)
from avtl.core.temporal import LightCycleFilter, TemporalConfig, filter_sequence
from avtl.core.types import AudioChunk, LightState

# ----------------------------------------------------------------------------------------------- sync


def test_thirty_fps_gives_seven_and_a_half_frames_per_point():
    times = np.arange(300) / 30.0  # 10 s
    idx = assign_frames(times, 0.25)
    counts = np.bincount(idx)
    assert len(counts) == 40
    assert set(counts.tolist()) == {7, 8}
    assert counts.mean() == pytest.approx(7.5)
    # frame 15 is at exactly 0.5 s and opens point 2, despite float rounding of 15/30
    assert idx[15] == 2 and idx[14] == 1


def test_paper_policy_selects_every_other_of_first_seven_at_30fps():
    times = np.arange(60) / 30.0
    sel = select_frames(times, 0.25, 30.0, "paper")
    # point 0 holds frames 0..7; first 7 frames, every other: 0, 2, 4, 6
    assert sel[0] == [0, 2, 4, 6]
    # point 1 holds frames 8..14 (7 frames)
    assert sel[1] == [8, 10, 12, 14]
    assert all(len(v) == 4 for v in sel.values())


@pytest.mark.parametrize(
    "fps, expected",
    [(29.97, 4), (24.0, 3), (60.0, 8), (25.0, 3), (15.0, 2)],
)
def test_paper_policy_at_other_frame_rates(fps, expected):
    times = np.arange(int(fps * 8)) / fps
    sel = select_frames(times, 0.25, fps, "paper")
    full = [k for k in sel if k < 31]  # points away from the clip end
    assert {len(sel[k]) for k in full} == {expected}


def test_all_policy_and_stride():
    times = np.arange(30) / 30.0
    sel = select_frames(times, 0.25, 30.0, "all")
    assert sel[0] == list(range(8))
    sel3 = select_frames(times, 0.25, 30.0, SelectionPolicy("all", stride=3))
    assert sel3[0] == [0, 3, 6]
    sel_paper3 = select_frames(times, 0.25, 30.0, SelectionPolicy("paper", stride=3))
    assert sel_paper3[0] == [0, 3, 6]
    with pytest.raises(ValueError):
        SelectionPolicy("every")
    with pytest.raises(ValueError):
        SelectionPolicy("all", stride=0)


def test_dropped_frames_shift_selection_to_frames_that_arrived():
    times = np.arange(30) / 30.0
    kept = np.delete(times, [2, 3])  # two frames of point 0 lost
    sel = select_frames(kept, 0.25, 30.0, "paper")
    # positions in `kept`: point 0 now holds 6 frames (t = 0, 1, 4, 5, 6, 7 / 30), window 7, every other
    assert [kept[k] * 30 for k in sel[0]] == pytest.approx([0, 4, 6])
    # a whole point without frames simply has no selected frames
    gap = times[(times < 0.25) | (times >= 0.5)]
    assert 1 not in select_frames(gap, 0.25, 30.0, "paper")


def test_variable_frame_rate_assignment_is_by_timestamp():
    rng = np.random.default_rng(0)
    dt = rng.uniform(1 / 40, 1 / 20, size=200)
    times = np.cumsum(dt)
    idx = assign_frames(times, 0.25)
    for t, k in zip(times, idx, strict=True):
        assert k * 0.25 <= t + 1e-6 < (k + 1) * 0.25 + 1e-6


def _feed(assembler, frames, chunks, order):
    out = []
    fi = ci = 0
    for kind in order:
        if kind == "f" and fi < len(frames):
            t = frames[fi]
            slot = assembler.frame_slot(t)
            if slot.selected:
                assembler.add_frame(slot, t, round(t * 30))
            fi += 1
        elif kind == "a" and ci < len(chunks):
            assembler.add_audio(chunks[ci])
            ci += 1
        out += assembler.pop_complete()
    while fi < len(frames):
        t = frames[fi]
        slot = assembler.frame_slot(t)
        if slot.selected:
            assembler.add_frame(slot, t, round(t * 30))
        fi += 1
        out += assembler.pop_complete()
    while ci < len(chunks):
        assembler.add_audio(chunks[ci])
        ci += 1
        out += assembler.pop_complete()
    return out + assembler.finish()


def test_assembler_is_independent_of_chunking_and_interleaving():
    sr = 16000
    seconds = 3.0
    audio = np.random.default_rng(1).uniform(-1, 1, int(seconds * sr)).astype(np.float32)
    frames = list(np.arange(int(seconds * 30)) / 30.0)
    results = []
    for chunk, pattern in [(160, "fa"), (1024, "ffa"), (4000, "faaa"), (7, "ffffa"), (48000, "a")]:
        chunks = chunk_audio(audio, sr, chunk)
        order = list(pattern) * (len(frames) + len(chunks))
        asm = DataPointAssembler(0.25, sr, "paper", fps=30.0, max_video_lag_s=None)
        results.append(_feed(asm, frames, chunks, order))
    ref = results[0]
    assert len(ref) == 12
    for res in results[1:]:
        assert [p.index for p in res] == [p.index for p in ref]
        for a, b in zip(res, ref, strict=True):
            assert np.array_equal(a.audio, b.audio)
            assert a.frames == b.frames and a.n_frames == b.n_frames
    # each point's audio is exactly its 250 ms of samples
    for p in ref:
        assert np.array_equal(p.audio, audio[p.index * 4000 : (p.index + 1) * 4000])
        assert [pay for _, pay in p.frames] == list(range((15 * p.index + 1) // 2, 300))[:7:2]


def test_assembler_waits_for_both_streams_and_zero_fills_audio_gaps():
    sr = 1000
    asm = DataPointAssembler(0.25, sr, "all", fps=10.0)
    asm.add_audio(AudioChunk(np.ones(250, np.float32), sr, 0.0))
    assert asm.pop_complete() == []  # no frame past 0.25 s yet
    for t in (0.0, 0.1, 0.2):
        asm.add_frame(asm.frame_slot(t), t, t)
    assert asm.pop_complete() == []
    asm.frame_slot(0.3)  # video reached point 1
    (p0,) = asm.pop_complete()
    assert p0.index == 0 and p0.n_frames == 3 and len(p0.frames) == 3
    # audio lost between 0.25 and 0.40
    asm.add_audio(AudioChunk(np.ones(100, np.float32), sr, 0.40))
    asm.frame_slot(0.55)
    (p1,) = asm.pop_complete()
    assert p1.audio_coverage == pytest.approx(0.4)
    assert p1.audio[:150].sum() == 0 and p1.audio[150:].sum() == 100


def test_assembler_closes_points_when_video_stalls():
    sr = 1000
    asm = DataPointAssembler(0.25, sr, "paper", fps=30.0, max_video_lag_s=1.0)
    asm.frame_slot(0.0)
    asm.add_audio(AudioChunk(np.zeros(1500, np.float32), sr, 0.0))
    done = asm.pop_complete()
    assert [p.index for p in done] == [0, 1]  # audio at 1.5 s: points ending <= 0.5 s are closed


# ----------------------------------------------------------------------------------------------- fusion


def _obs(detected, p_red=0.0, p_green=0.0, conf=0.0, t=0.0):
    box = (10.0, 10.0, 20.0, 40.0) if detected else None
    return FrameObservation(t, 0, detected, box, conf, p_red, p_green)


def test_vision_features_average_with_zero_for_missed_frames():
    obs = [_obs(True, 90, 10, 0.8), _obs(False), _obs(True, 70, 30, 0.6), _obs(False)]
    v = summarize_vision(obs)
    assert (v.p_red, v.p_green) == pytest.approx((40.0, 10.0))
    assert v.state == LightState.RED
    assert v.confidence == pytest.approx((0.8 + 0.6) / 4)
    assert v.n_selected == 4 and v.n_detected == 2
    assert v.best_box_confidence == pytest.approx(0.8)
    none = summarize_vision([_obs(False)] * 4)
    assert (none.p_red, none.p_green) == (0.0, 0.0)
    assert none.state == LightState.UNAVAILABLE and none.confidence == 0.0
    assert summarize_vision([]).state == LightState.UNAVAILABLE
    # a detected box without red or green pixels also contributes [0, 0]
    assert summarize_vision([_obs(True, 0, 0, 0.9)]).state == LightState.UNAVAILABLE


def test_feature_vector_layout():
    v = summarize_vision([_obs(True, 20, 80, 0.5)])
    mfcc = np.arange(24, dtype=np.float32)
    x = feature_vector(v, mfcc)
    assert x.shape == (26,) and x.dtype == np.float32
    assert x[:2].tolist() == [20.0, 80.0] and x[2:].tolist() == mfcc.tolist()


def test_hsv_decision_rule():
    assert hsv_decision(60, 40) == LightState.RED
    assert hsv_decision(40, 60) == LightState.GREEN
    assert hsv_decision(50, 50) == LightState.UNAVAILABLE
    assert hsv_decision(0, 0) == LightState.UNAVAILABLE


def test_decision_level_arithmetic():
    # audio says red 0.7, vision says green with mean box confidence 0.5: green 0.3 + 0.5 = 0.8 > 0.7
    state, conf, scores = decision_level((0.7, 0.3), LightState.GREEN, 0.5)
    assert scores.tolist() == pytest.approx([0.7, 0.8])
    assert state == LightState.GREEN and conf == pytest.approx(0.8 / 1.5)
    # weaker vision loses: 0.3 + 0.3 < 0.7
    state, _, scores = decision_level((0.7, 0.3), LightState.GREEN, 0.3)
    assert state == LightState.RED and scores.tolist() == pytest.approx([0.7, 0.6])
    # nothing detected: audio alone
    state, conf, scores = decision_level((0.2, 0.8), LightState.UNAVAILABLE, 0.0)
    assert (
        state == LightState.GREEN
        and conf == pytest.approx(0.8)
        and scores.tolist() == pytest.approx([0.2, 0.8])
    )
    # exact tie
    assert decision_level((0.75, 0.25), LightState.GREEN, 0.5)[0] == LightState.UNAVAILABLE
    # no audio at all, vision alone
    assert decision_level(None, LightState.RED, 0.4)[0] == LightState.RED
    assert decision_level(None, LightState.UNAVAILABLE, 0.0)[0] == LightState.UNAVAILABLE


def test_abstain_rule():
    rule = AbstainRule(vision_min=0.5, audio_min=0.8)
    assert rule.conflicts(LightState.RED, 0.6, LightState.GREEN, 0.9)
    assert not rule.conflicts(LightState.RED, 0.4, LightState.GREEN, 0.9)
    assert not rule.conflicts(LightState.RED, 0.6, LightState.GREEN, 0.7)
    assert not rule.conflicts(LightState.RED, 0.9, LightState.RED, 0.9)
    assert not rule.conflicts(LightState.UNAVAILABLE, 0.0, LightState.GREEN, 0.99)
    assert rule.apply(LightState.GREEN, 0.7, LightState.RED, 0.6, LightState.GREEN, 0.9) == (
        LightState.UNAVAILABLE,
        0.0,
    )


def test_decision_to_dict_and_csv():
    d = Decision(0.25, 0.5, LightState.GREEN, 0.9, best_box=(1, 2, 3, 4), audio_probabilities=(0.1, 0.9))
    d.methods["feature"] = MethodResult(LightState.GREEN, 0.9)
    d.timings["total"] = 0.012
    row = d.to_dict()
    assert row["state"] == "green" and row["feature_state"] == "green" and row["time_total_ms"] == 12.0
    cols = csv_columns([d])
    assert "box_x1" in cols and "best_box" not in cols
    values = d.to_csv_row(cols)
    assert values[cols.index("box_x2")] == 3


# ----------------------------------------------------------------------------------------------- temporal


def test_temporal_filter_removes_single_point_flicker():
    seq = [(0.9, 0.1)] * 10 + [(0.2, 0.8)] + [(0.9, 0.1)] * 10
    out = [s for s, _ in filter_sequence(seq)]
    assert all(s == LightState.RED for s in out)


def test_temporal_filter_follows_a_real_change_and_alert_speeds_it_up():
    seq = [(0.9, 0.1)] * 20 + [(0.1, 0.9)] * 10
    out = [s for s, _ in filter_sequence(seq)]
    assert out[-1] == LightState.GREEN
    switch = out.index(LightState.GREEN)
    assert 20 <= switch <= 22
    alerts = [False] * 20 + [True] + [False] * 9
    out_alert = [s for s, _ in filter_sequence(seq, alerts)]
    assert out_alert.index(LightState.GREEN) == 20


def test_temporal_filter_skips_unavailable_points():
    f = LightCycleFilter(TemporalConfig())
    for _ in range(5):
        f.update((0.9, 0.1))
    state, conf = f.update(None)
    assert state == LightState.RED and conf > 0.5
    with pytest.raises(ValueError):
        LightCycleFilter(TemporalConfig(p_switch=0.7))


# ----------------------------------------------------------------------------------------------- onset


def _alert_signal(sr=16000, seconds=6.0, onset_s=3.0, seed=0):
    rng = np.random.default_rng(seed)
    x = 0.01 * rng.standard_normal(int(seconds * sr)).astype(np.float32)
    # walk ticks (broadband clicks every 150 ms) before and after: must not trigger
    for t in np.arange(0.2, seconds, 0.15):
        k = int(t * sr)
        x[k : k + 40] += 0.3 * rng.standard_normal(40).astype(np.float32)
    # the alert: a 40 ms burst near 4 kHz decaying into a 500 Hz tone for 200 ms
    k = int(onset_s * sr)
    n_burst, n_tone = int(0.04 * sr), int(0.2 * sr)
    tb = np.arange(n_burst) / sr
    f = 4000 * np.exp(-tb / 0.02) + 500
    phase = 2 * np.pi * np.cumsum(f) / sr
    x[k : k + n_burst] += 0.5 * np.sin(phase).astype(np.float32)
    tt = np.arange(n_tone) / sr
    x[k + n_burst : k + n_burst + n_tone] += (0.4 * np.sin(2 * np.pi * 500 * tt) * np.exp(-tt / 0.1)).astype(
        np.float32
    )
    return x


def test_onset_detector_finds_the_alert_and_ignores_ticks():
    x = _alert_signal()
    onsets = detect_onsets(x)
    assert len(onsets) == 1 and abs(onsets[0] - 3.0) < 0.05
    # streaming in uneven blocks finds the same onset
    det = OnsetDetector()
    found = []
    for k in range(0, len(x), 777):
        found += det.push(x[k : k + 777])
    assert found == pytest.approx(onsets)
    # ticks alone: nothing
    assert detect_onsets(x[: int(2.9 * 16000)]) == []


def test_green_clock():
    clock = GreenClock(alert_window_s=2.0)
    assert clock.update("red", 0.0, 0.25, []) == (None, None)
    assert clock.update("red", 0.25, 0.5, [0.3]) == (None, None)
    g, src = clock.update("green", 0.5, 0.75, [])
    assert src == "alert" and g == pytest.approx(0.45)
    g, src = clock.update("green", 0.75, 1.0, [])
    assert g == pytest.approx(0.7)
    clock.update("red", 1.0, 1.25, [])
    g, src = clock.update("green", 9.0, 9.25, [])
    assert src == "state" and g == pytest.approx(0.25)
