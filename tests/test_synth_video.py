"""Labelled robot videos: decoding, A/V sync, labels, ground-truth boxes, conditions, determinism, CLI."""

from __future__ import annotations

import itertools
import json

import cv2
import numpy as np
import pytest
from scipy.signal import resample_poly

from avtl.core.types import Condition, LightState
from avtl.datasets.labelled_video import find_labelled_videos, read_boxes, read_labels
from avtl.media import iter_frames, probe, read_audio
from avtl.synth.timeline import CLEARANCE, WALK
from avtl.synth.video import (
    SAMPLE_RATE,
    VideoSpec,
    aspect_schedule,
    crossing_audio,
    generate_video,
    label_intervals,
    light_phases,
    plan_video,
    render_frames,
)

W, H, FPS = 480, 270, 30


@pytest.fixture(scope="module")
def moving_clip(tmp_path_factory):
    out = tmp_path_factory.mktemp("video") / "moving_s1.mp4"
    result = generate_video(out, "moving", 4.0, 1, width=W, height=H, fps=FPS, preview=True)
    return result


def _render_all(spec):
    return list(render_frames(spec))


@pytest.fixture(scope="module")
def stationary_frames():
    # a big housing at 960x540 so the lit figure spans enough pixels to measure its hue
    spec = VideoSpec("stationary", 16.0, 5, 960, 540, FPS, housing_px=160, lighting="day")
    return spec, _render_all(spec)


# --- the file -----------------------------------------------------------------------------------------------


def test_video_decodes_at_the_right_rate_and_length(moving_clip):
    info = probe(moving_clip.video_path)
    assert (info.width, info.height) == (W, H)
    assert info.fps == pytest.approx(FPS)
    assert info.duration_s == pytest.approx(4.0, abs=1 / FPS)
    assert info.has_audio and info.audio_sample_rate == SAMPLE_RATE
    frames = list(iter_frames(moving_clip.video_path))
    assert len(frames) == 4 * FPS == moving_clip.n_frames
    times = np.array([f.time_s for f in frames])
    assert np.allclose(times, np.arange(len(frames)) / FPS, atol=1e-3)
    audio = read_audio(moving_clip.video_path, sample_rate=16000)
    assert len(audio) / 16000 == pytest.approx(4.0, abs=1 / FPS)
    assert np.abs(audio).max() > 0.01  # not silence


def test_audio_in_sync_within_one_frame(moving_clip):
    """The decoded soundtrack lines up with the generated one (the clip's time axis) to within a frame."""
    spec = VideoSpec("moving", 4.0, 1, W, H, FPS)
    reference = resample_poly(crossing_audio(spec, light_phases(spec)), 1, 3)
    decoded = read_audio(moving_clip.video_path, sample_rate=16000)
    n = min(len(reference), len(decoded))
    a, b = reference[:n] - reference[:n].mean(), decoded[:n] - decoded[:n].mean()
    corr = np.fft.irfft(np.fft.rfft(b, 2 * n) * np.conj(np.fft.rfft(a, 2 * n)))
    max_lag = int(0.25 * 16000)
    lags = np.concatenate([np.arange(0, max_lag), np.arange(-max_lag, 0)])
    values = np.concatenate([corr[:max_lag], corr[-max_lag:]])
    lag_s = lags[int(np.argmax(values))] / 16000
    assert abs(lag_s) < 1 / FPS
    assert values.max() / (np.linalg.norm(a) * np.linalg.norm(b)) > 0.5


def test_labels_and_boxes_files(moving_clip):
    intervals = read_labels(moving_clip.labels_path)
    assert intervals[0].start_s == 0 and intervals[-1].end_s == pytest.approx(4.0)
    for prev, nxt in itertools.pairwise(intervals):
        assert prev.end_s == pytest.approx(nxt.start_s)
        assert prev.state != nxt.state  # split at state changes only
    assert all(iv.condition == Condition.MOVING for iv in intervals)
    boxes = read_boxes(moving_clip.boxes_path)
    assert [b.frame_index for b in boxes] == list(range(moving_clip.n_frames))
    for b in boxes:
        x0, y0, x1, y1 = b.xyxy
        assert 0 <= x0 < x1 <= W and 0 <= y0 < y1 <= H
        if b.lit_xyxy is not None:
            lx0, ly0, lx1, ly1 = b.lit_xyxy
            assert x0 - 1 <= lx0 < lx1 <= x1 + 1 and y0 - 1 <= ly0 < ly1 <= y1 + 1
    found = find_labelled_videos(moving_clip.video_path.parent)
    assert [v.video.name for v in found] == ["moving_s1.mp4"]


def test_preview_sheet_written(moving_clip):
    img = cv2.imread(str(moving_clip.preview_path))
    assert img is not None and img.shape[1] >= 1000 and img.shape[0] >= 600


# --- labels and the light cycle -----------------------------------------------------------------------------


def test_intervals_follow_the_cycle_with_clearance_red():
    spec = VideoSpec("stationary", 60.0, 3, W, H)
    phases = light_phases(spec)
    intervals = label_intervals(phases, "stationary")
    assert intervals[0].start_s == 0 and intervals[-1].end_s == pytest.approx(60.0)
    for p in phases:
        mid = (p.start_s + p.end_s) / 2
        (iv,) = [iv for iv in intervals if iv.contains(mid)]
        assert iv.state == (LightState.GREEN if p.kind == WALK else LightState.RED)
    assert {iv.state for iv in intervals} == {LightState.RED, LightState.GREEN}


def test_clearance_flashes_about_once_a_second():
    spec = VideoSpec("stationary", 60.0, 3, W, H)
    phases = light_phases(spec)
    times = np.arange(spec.n_frames) / FPS
    aspects = aspect_schedule(phases, times, flash_hz=1.0)
    for p in phases:
        sel = (times >= p.start_s) & (times < p.end_s)
        shown = set(aspects[sel])
        if p.kind == CLEARANCE:
            assert shown == {"red", "dark"} or p.duration_s < 0.5
            onsets = np.count_nonzero((aspects[sel][1:] == "red") & (aspects[sel][:-1] == "dark"))
            assert abs(onsets - int(p.duration_s)) <= 1
        else:
            assert shown == {"green" if p.kind == WALK else "red"}


def _lit_hue_fraction(frame, box, state):
    x0, y0, x1, y1 = (int(round(v)) for v in box)
    hsv = cv2.cvtColor(frame[y0:y1, x0:x1], cv2.COLOR_BGR2HSV)
    h, s, v = hsv[..., 0].astype(int), hsv[..., 1], hsv[..., 2]
    coloured = (s > 90) & (v > 110)
    if state == "green":
        match = (h >= 65) & (h <= 110)
    else:
        match = (h >= 160) | (h <= 10)
    return np.count_nonzero(coloured & match) / max(1, coloured.size)


def test_lit_box_holds_the_lit_state_hue(stationary_frames):
    spec, frames = stationary_frames
    seen = set()
    for frame, gt in frames[::10]:
        assert gt is not None
        aspect = gt.extra["aspect"]
        seen.add(aspect)
        if aspect == "dark":
            assert gt.lit_xyxy is None
            continue
        assert gt.extra["state"] == ("green" if aspect == "green" else "red")
        other = "red" if aspect == "green" else "green"
        own = _lit_hue_fraction(frame, gt.lit_xyxy, aspect)
        assert own > 0.08, (gt, own)
        assert own > 5 * _lit_hue_fraction(frame, gt.lit_xyxy, other)
    assert {"red", "green"} <= seen


def test_stationary_camera_is_still(stationary_frames):
    _, frames = stationary_frames
    centres = np.array([[(g.xyxy[0] + g.xyxy[2]) / 2, (g.xyxy[1] + g.xyxy[3]) / 2] for _, g in frames])
    assert np.ptp(centres, axis=0).max() <= 4.0
    assert all(g.visible == 1.0 for _, g in frames)


# --- determinism --------------------------------------------------------------------------------------------


def test_same_seed_same_frames_and_boxes():
    spec = VideoSpec("occluded", 3.0, 11, W, H)
    a = list(render_frames(spec))
    b = list(render_frames(spec))
    assert len(a) == len(b) == spec.n_frames
    for (fa, ga), (fb, gb) in zip(a, b, strict=True):
        assert np.array_equal(fa, fb)
        assert ga == gb
    other = next(iter(render_frames(VideoSpec("occluded", 3.0, 12, W, H))))[0]
    assert not np.array_equal(a[0][0], other)


def test_same_seed_same_labels():
    spec = VideoSpec("moving", 30.0, 4, W, H)
    assert label_intervals(light_phases(spec), "moving") == label_intervals(light_phases(spec), "moving")
    assert light_phases(spec) != light_phases(VideoSpec("moving", 30.0, 5, W, H))


# --- conditions ---------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_occluded_clips_hide_the_housing_for_long_stretches():
    partly = []
    for seed in (1, 2):
        spec = VideoSpec("occluded", 30.0, seed, W, H)
        frames = _render_all(spec)
        vis = np.array([g.visible if g is not None else 0.0 for _, g in frames])
        partly.append(np.mean(vis < 0.99))
        assert partly[-1] > 0.5, seed  # at least partly covered most of the time
        assert np.mean(vis < 0.1) > 0.2, seed  # often fully
        # a long stretch: at least 2 s in a row mostly hidden
        run = best = 0
        for hidden in vis < 0.5:
            run = run + 1 if hidden else 0
            best = max(best, run)
        assert best >= 2 * FPS, seed
        # where the ground truth says hidden, the lit colour is not visible
        for frame, gt in frames[::15]:
            if gt is not None and gt.visible < 0.02 and gt.lit_xyxy is not None:
                assert _lit_hue_fraction(frame, gt.lit_xyxy, gt.extra["aspect"]) < 0.05
    assert np.mean(partly) > 0.6


def test_moving_camera_bobs_at_the_gait_frequency():
    spec = VideoSpec("moving", 10.0, 2, W, H)
    plan = plan_video(spec)
    assert 2.0 <= plan.gait_hz <= 3.0
    boxes = [g for _, g in render_frames(spec, plan)]
    assert all(b is not None for b in boxes)
    cy = np.array([(b.xyxy[1] + b.xyxy[3]) / 2 for b in boxes])
    height = np.array([b.xyxy[3] - b.xyxy[1] for b in boxes])
    # remove the slow drift, then find the dominant oscillation
    t = np.arange(len(cy)) / FPS
    detrended = cy - np.polyval(np.polyfit(t, cy, 3), t)
    spectrum = np.abs(np.fft.rfft(detrended * np.hanning(len(detrended))))
    freqs = np.fft.rfftfreq(len(detrended), 1 / FPS)
    band = freqs > 0.5
    peak = freqs[band][np.argmax(spectrum[band])]
    assert 2.0 <= peak <= 3.0
    assert np.std(detrended) > 1.0  # visible bob, not sub-pixel
    assert height[-15:].mean() > 1.05 * height[:15].mean()  # the robot approaches: the housing grows
    assert (plan.blur > 1).any()  # motion blur on moving frames


def test_housing_sizes_follow_the_requested_height():
    for px in (20, 80, 250):  # px of a 1080-line frame, so half that at 540 lines
        plan = plan_video(VideoSpec("stationary", 1.0, 3, 960, 540, housing_px=px))
        x0, y0, x1, y1 = plan.housing_world
        assert y1 - y0 == pytest.approx(px / 2, rel=0.05, abs=1.0)


def test_bad_arguments_are_rejected(tmp_path):
    with pytest.raises(ValueError):
        VideoSpec("flying", 1.0, 0)
    with pytest.raises(ValueError):
        VideoSpec("moving", 1.0, 0, width=481)
    with pytest.raises(ValueError):
        generate_video(tmp_path / "x.avi", "moving", 1.0, 0, width=W, height=H)


def test_failed_encode_leaves_no_clip(tmp_path):
    with pytest.raises(Exception, match="preset|Invalid"):
        generate_video(tmp_path / "x.mp4", "stationary", 1.0, 0, width=320, height=180, preset="nonsense")
    assert not (tmp_path / "x.mp4").exists()


# --- full size and CLI --------------------------------------------------------------------------------------


@pytest.mark.slow
def test_full_hd_one_second_clip(tmp_path):
    result = generate_video(tmp_path / "hd.mp4", "stationary", 1.0, 7)
    info = probe(result.video_path)
    assert (info.width, info.height, info.n_frames) == (1920, 1080, 30)
    assert 15 <= result.housing_px[0] <= 300


def test_cli_video_writes_mp4_and_labels(tmp_path):
    from avtl.cli import main

    assert (
        main(
            [
                "synth",
                "video",
                "--condition",
                "moving",
                "--seconds",
                "2",
                "--seed",
                "1",
                "--out",
                str(tmp_path),
                "--width",
                str(W),
                "--height",
                str(H),
            ]
        )
        == 0
    )
    assert (tmp_path / "moving_s1.mp4").exists()
    assert read_labels(tmp_path / "moving_s1.labels.csv")
    assert (
        main(
            [
                "synth",
                "video",
                "--condition",
                "stationary",
                "--seconds",
                "1",
                "--out",
                str(tmp_path / "named.mp4"),
                "--width",
                str(W),
                "--height",
                str(H),
            ]
        )
        == 0
    )
    assert (tmp_path / "named.boxes.csv").exists()


@pytest.mark.slow
def test_benchmark_suite_is_written_and_deterministic(tmp_path):
    from avtl.cli import main
    from avtl.synth.benchmark import suite_clips

    assert suite_clips(0, 2.0) == suite_clips(0, 2.0)
    clips = suite_clips(0, 2.0)
    assert len(clips) == 9 and {c.condition for c in clips} == {"stationary", "occluded", "moving"}
    for cond in ("stationary", "occluded", "moving"):
        assert sum(c.seconds for c in clips if c.condition == cond) == pytest.approx(120.0)
        assert all(30 <= c.seconds <= 60 for c in clips)
    out = tmp_path / "B"
    args = [
        "synth",
        "benchmark",
        "--out",
        str(out),
        "--minutes-per-condition",
        "0.05",
        "--width",
        "320",
        "--height",
        "180",
    ]
    assert main(args) == 0
    index = json.loads((out / "index.json").read_text())
    assert [c["condition"] for c in index["clips"]] == ["stationary", "occluded", "moving"]
    for entry in index["clips"]:
        assert (out / entry["clip"]).exists() and (out / entry["labels"]).exists()
    assert (out / "index.csv").read_text().startswith("clip,condition,seconds,seed,lighting,profile")
    labels_before = (out / index["clips"][1]["labels"]).read_text()
    assert main(args + ["--overwrite"]) == 0
    assert (out / "index.json").read_text() == json.dumps(index, indent=2) + "\n"
    assert (out / index["clips"][1]["labels"]).read_text() == labels_before
