"""Crossing-audio generator: timing and rates of the signal, levels, determinism, layouts, the CLI."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from avtl.media import read_audio
from avtl.synth.audio import (
    crossing_track,
    estimate_period,
    generate_handheld,
    render_crossing,
    walk_onset_delays,
)
from avtl.synth.sounds import draw_device
from avtl.synth.timeline import Phase, make_cycle

SR = 16000
CYCLE = [Phase(0.0, 6.0, "red"), Phase(6.0, 14.0, "walk"), Phase(14.0, 18.0, "clearance")]


def _times(events, kind):
    return np.array([t for t, k in events if k == kind])


@pytest.mark.parametrize("profile", ["au", "us"])
@pytest.mark.parametrize("condition", ["stationary", "occluded", "moving", "handheld"])
def test_output_is_float32_mono_in_range_with_exact_length(profile, condition):
    x = crossing_track(make_cycle(3.5, 2), 3.5, SR, seed=5, profile=profile, condition=condition)
    assert x.dtype == np.float32 and x.ndim == 1
    assert len(x) == round(3.5 * SR)
    assert np.all(np.isfinite(x)) and np.abs(x).max() <= 1.0
    assert x.std() > 1e-3  # not silence


def test_same_seed_same_samples_and_events_other_seed_differs():
    a, ea = crossing_track(CYCLE, 8.0, SR, seed=3, condition="moving", return_events=True)
    b, eb = crossing_track(CYCLE, 8.0, SR, seed=3, condition="moving", return_events=True)
    c = crossing_track(CYCLE, 8.0, SR, seed=4, condition="moving")
    assert np.array_equal(a, b) and ea == eb
    assert not np.allclose(a, c)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_au_walk_ticks_at_the_device_rate_in_green_and_not_in_red(seed):
    track = render_crossing(CYCLE, 18.0, SR, seed, "au", "stationary", snr_db=10.0)
    period = track.device.walk_period_s
    assert 0.1 <= period <= 0.2  # the paper: the pattern repeats every 100-200 ms
    ticks = _times(track.events, "walk_tick")
    assert np.all((ticks >= 6.0) & (ticks < 14.0))
    assert abs(np.median(np.diff(ticks)) - period) < 1e-3
    x = track.samples
    found, strength = estimate_period(x[int(7.0 * SR) : int(14.0 * SR)], SR, 0.08, 0.3)
    assert abs(found - period) < 0.006, (found, period)
    assert strength > 0.25
    _, red_strength = estimate_period(x[: int(6.0 * SR)], SR, 0.08, 0.3)
    assert red_strength < 0.5 * strength


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_au_walk_onset_alert_then_ticks_after_300_to_600_ms(seed):
    track = render_crossing(CYCLE, 18.0, SR, seed, "au", "handheld", snr_db=12.0)
    alerts = _times(track.events, "alert")
    ticks = _times(track.events, "walk_tick")
    assert len(alerts) == 1 and 6.0 <= alerts[0] < 6.05
    delay = ticks.min() - 6.0
    assert 0.3 <= delay <= 0.6
    assert walk_onset_delays(track) == pytest.approx([delay], abs=1e-3)
    # In the audio: the alert's high burst is right after the change, then quiet until the first tick.
    x = track.samples

    def hf_energy(a, b):
        from scipy.signal import butter, sosfilt

        y = sosfilt(butter(4, 2000, "highpass", fs=SR, output="sos"), x[int(a * SR) : int(b * SR)])
        return float(np.mean(y**2))

    assert hf_energy(alerts[0], alerts[0] + 0.03) > 10 * hf_energy(5.5, 5.9)


def test_first_phase_already_walk_has_no_alert():
    phases = [Phase(0.0, 4.0, "walk"), Phase(4.0, 6.0, "clearance")]
    _, events = crossing_track(phases, 6.0, SR, seed=1, return_events=True)
    assert len(_times(events, "alert")) == 0
    assert _times(events, "walk_tick").min() < 0.2


def test_au_locator_pips_only_outside_walk_and_at_device_period():
    track = render_crossing(CYCLE, 18.0, SR, 7, "au", "stationary")
    loc = _times(track.events, "locator")
    assert len(loc) >= 3
    assert not np.any((loc >= 6.0) & (loc < 14.0))
    red = loc[loc < 6.0]
    if len(red) >= 2:
        assert np.allclose(np.diff(red), track.device.locator_period_s, atol=1e-6)
    assert 0.02 <= track.device.locator_duration_s <= 0.03


def test_us_locator_every_second_and_walk_at_8_to_10_per_second():
    phases = [Phase(0.0, 12.0, "red"), Phase(12.0, 18.0, "walk"), Phase(18.0, 22.0, "clearance")]
    track = render_crossing(phases, 22.0, SR, 2, "us", "stationary", snr_db=10.0)
    loc = _times(track.events, "locator")
    assert np.allclose(np.diff(loc[loc < 12.0]), 1.0, atol=1e-6)
    assert len(loc[loc >= 18.0]) >= 3  # again during the change interval
    assert track.device.locator_duration_s <= 0.15
    assert len(_times(track.events, "alert")) == 0
    assert 8.0 <= track.device.walk_rate_hz <= 10.0
    found, strength = estimate_period(track.samples[: int(12 * SR)], SR, 0.5, 1.5)
    assert abs(found - 1.0) < 0.01 and strength > 0.05
    found, _ = estimate_period(track.samples[int(12.5 * SR) : int(18 * SR)], SR, 0.08, 0.3)
    assert abs(found - track.device.walk_period_s) < 0.006


def test_device_draws_vary_around_the_reference_figures():
    rng = np.random.default_rng(0)
    devices = [draw_device("au", rng) for _ in range(50)]
    periods = np.array([d.walk_period_s for d in devices])
    assert periods.min() >= 0.1 and periods.max() <= 0.2 and periods.std() > 0.01
    assert all(450 <= d.alert_end_hz <= 600 and d.alert_start_hz > 2000 for d in devices)
    assert len({round(d.tick_hz) for d in devices}) > 40
    assert all(1.0 <= d.locator_period_s <= 2.5 for d in devices)
    with pytest.raises(ValueError):
        draw_device("uk", rng)


def test_moving_robot_adds_footsteps_at_4_to_6_per_second():
    track = render_crossing(CYCLE, 12.0, SR, 0, "au", "moving")
    steps = _times(track.events, "footstep")
    rate = len(steps) / 12.0
    assert 4.0 <= rate <= 6.2
    still = render_crossing(CYCLE, 12.0, SR, 0, "au", "stationary")
    assert len(_times(still.events, "footstep")) == 0


def test_snr_controls_the_tick_level_against_the_street():
    def walk_to_red_hf_ratio(snr):
        x = crossing_track(CYCLE, 14.0, SR, seed=9, snr_db=snr)
        from scipy.signal import butter, sosfilt

        y = sosfilt(butter(4, 1500, "highpass", fs=SR, output="sos"), x)
        return np.mean(y[int(7 * SR) : int(14 * SR)] ** 2) / np.mean(y[: int(6 * SR)] ** 2)

    assert walk_to_red_hf_ratio(20.0) > 5 * walk_to_red_hf_ratio(0.0)


def test_bad_options_raise_value_error(tmp_path):
    with pytest.raises(ValueError):
        crossing_track(CYCLE, 2.0, SR, 0, profile="uk")
    with pytest.raises(ValueError):
        crossing_track(CYCLE, 2.0, SR, 0, condition="flying")
    with pytest.raises(ValueError):
        generate_handheld(tmp_path, 2.0, 0, layout="zip")


def test_handheld_two_file_layout_durations_and_provenance(tmp_path):
    result = generate_handheld(tmp_path, 20.0, seed=1, profile="au", n_crossings=3)
    for label in ("red", "green"):
        x = read_audio(tmp_path / f"{label}.wav", sample_rate=SR)
        assert len(x) == 20 * SR
        assert np.abs(x).max() <= 1.0 and x.std() > 1e-3
    with open(tmp_path / "segments.csv") as f:
        rows = list(csv.DictReader(f))
    for label in ("red", "green"):
        total = sum(float(r["duration_s"]) for r in rows if r["class"] == label)
        assert total == pytest.approx(20.0, abs=1e-3)
    assert {r["crossing"] for r in rows} <= {"0", "1", "2"}
    assert (tmp_path / "handheld.json").exists()
    assert len(result.devices) == 3
    from avtl.datasets.audio_layout import find_two_file_layout

    assert set(find_two_file_layout(tmp_path)) == {"red", "green"}
    # The green stream holds WALK ticks; the red one does not.
    green = read_audio(tmp_path / "green.wav", sample_rate=SR)
    red = read_audio(tmp_path / "red.wav", sample_rate=SR)
    _, g = estimate_period(green[: 8 * SR], SR, 0.1, 0.2)
    _, r = estimate_period(red[: 8 * SR], SR, 0.1, 0.2)
    assert g > r


def test_handheld_is_deterministic(tmp_path):
    generate_handheld(tmp_path / "a", 6.0, seed=2, n_crossings=2)
    generate_handheld(tmp_path / "b", 6.0, seed=2, n_crossings=2)
    for name in ("red.wav", "green.wav", "segments.csv"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()


def test_handheld_folders_layout_clips(tmp_path):
    generate_handheld(tmp_path, 15.0, seed=3, profile="us", layout="folders", clip_s=4.0, n_crossings=2)
    for label in ("red", "green"):
        files = sorted((tmp_path / label).glob("*.wav"))
        assert files
        lengths = [len(read_audio(f, sample_rate=SR)) / SR for f in files]
        assert max(lengths) <= 4.0 + 0.25
        assert sum(lengths) == pytest.approx(15.0, abs=1e-3)
    from avtl.datasets.audio_layout import find_audio_sources

    sources = find_audio_sources(tmp_path)
    assert {c for _, c in sources} == {"red", "green"} and len(sources) >= 4


def test_cli_writes_layout_and_preview(tmp_path):
    import cv2

    from avtl.cli import main

    out = tmp_path / "set"
    assert main(["synth", "audio", "--out", str(out), "--seconds", "4", "--seed", "1", "--preview"]) == 0
    assert (out / "red.wav").exists() and (out / "green.wav").exists()
    img = cv2.imread(str(out / "preview.png"))
    assert img is not None and img.shape[0] > 200 and img.shape[1] > 600


@pytest.mark.parametrize("sample_rate", [8000, 22050, 44100, 48000])
@pytest.mark.parametrize("duration_s", [0.05, 1.5])
def test_any_sample_rate_and_short_durations(sample_rate, duration_s):
    x = crossing_track(make_cycle(duration_s + 5, 1), duration_s, sample_rate, 1, condition="moving")
    assert len(x) == round(duration_s * sample_rate)
    assert np.all(np.isfinite(x)) and np.abs(x).max() <= 1.0


def test_handheld_robot_share_records_some_sessions_from_the_robot(tmp_path):
    from avtl.synth.audio import ROBOT_CONDITIONS

    generate_handheld(tmp_path / "plain", 30.0, seed=5, n_crossings=2)
    generate_handheld(tmp_path / "zero", 30.0, seed=5, n_crossings=2, robot_share=0.0)
    generate_handheld(tmp_path / "robot", 30.0, seed=5, n_crossings=2, robot_share=1.0)
    for name in ("red.wav", "green.wav"):
        # share 0 draws nothing extra: the handheld set is unchanged
        assert (tmp_path / "plain" / name).read_bytes() == (tmp_path / "zero" / name).read_bytes()
        assert (tmp_path / "plain" / name).read_bytes() != (tmp_path / "robot" / name).read_bytes()

    def conditions(folder):
        with open(folder / "segments.csv") as f:
            return {r["condition"] for r in csv.DictReader(f)}

    assert conditions(tmp_path / "plain") == {"handheld"}
    robot = conditions(tmp_path / "robot")
    assert robot <= set(ROBOT_CONDITIONS) and robot
    with pytest.raises(ValueError, match="robot_share"):
        generate_handheld(tmp_path / "bad", 5.0, seed=5, robot_share=1.5)
