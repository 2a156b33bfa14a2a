"""MFCC features: parity with librosa, shapes, layout and input checks."""

from __future__ import annotations

import numpy as np
import pytest

from avtl.core.mfcc import (
    MfccConfig,
    delta_frames,
    mfcc_features,
    mfcc_features_batch,
    mfcc_frames,
)

SR = 16000


def beeping_clip(seconds=0.25, freq=880.0, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * SR)) / SR
    gate = np.sin(2 * np.pi * 6 * t) > 0
    return (0.3 * np.sin(2 * np.pi * freq * t) * gate + 0.05 * rng.standard_normal(len(t))).astype(np.float32)


@pytest.mark.parametrize("center", [False, True])
@pytest.mark.parametrize("htk", [False, True])
@pytest.mark.parametrize("include_c0", [False, True])
def test_per_window_coefficients_match_librosa(center, htk, include_c0):
    librosa = pytest.importorskip("librosa")
    cfg = MfccConfig(center=center, htk=htk, include_c0=include_c0, n_mfcc=20)
    y = beeping_clip()
    mine = mfcc_frames(y, cfg)
    ref = librosa.feature.mfcc(
        y=y,
        sr=SR,
        n_mfcc=21,
        n_fft=cfg.n_fft,
        win_length=cfg.win_length,
        hop_length=cfg.hop_length,
        n_mels=cfg.n_mels,
        fmin=cfg.fmin,
        fmax=cfg.fmax_hz,
        htk=htk,
        center=center,
        power=2.0,
        dct_type=2,
        norm="ortho",
        lifter=0,
        window="hann",
        pad_mode="constant",
    )
    ref = ref[:20] if include_c0 else ref[1:21]
    assert mine.shape == ref.shape
    # float32 arithmetic on coefficients of magnitude ~10-400 dB-units: 1e-3 absolute is ~1e-5 relative.
    np.testing.assert_allclose(mine, ref, atol=1e-3, rtol=1e-4)


def test_deltas_and_summary_match_librosa():
    librosa = pytest.importorskip("librosa")
    cfg = MfccConfig(deltas=2, summary="mean+std")
    y = beeping_clip(seconds=0.5, seed=3)
    coeffs = librosa.feature.mfcc(
        y=y,
        sr=SR,
        n_mfcc=25,
        n_fft=512,
        win_length=400,
        hop_length=160,
        n_mels=40,
        fmin=50.0,
        fmax=8000.0,
        center=False,
    )[1:]
    d1 = librosa.feature.delta(coeffs, width=9, order=1)
    d2 = librosa.feature.delta(coeffs, width=9, order=2)
    np.testing.assert_allclose(delta_frames(coeffs, cfg, 1), d1, atol=1e-4)
    np.testing.assert_allclose(delta_frames(coeffs, cfg, 2), d2, atol=1e-4)
    stacked = np.concatenate([coeffs, d1, d2])
    expected = np.concatenate([stacked.mean(axis=1), stacked.std(axis=1)])
    got = mfcc_features(y, cfg)
    assert got.shape == (cfg.n_features,) == (24 * 3 * 2,)
    np.testing.assert_allclose(got, expected, atol=2e-3)


def test_batch_equals_single_and_features_separate_sounds():
    cfg = MfccConfig(deltas=1)
    clips = np.stack([beeping_clip(seed=s, freq=f) for s, f in [(0, 880.0), (1, 500.0), (2, 2500.0)]])
    batch = mfcc_features_batch(clips, cfg)
    assert batch.shape == (3, 48) and batch.dtype == np.float32
    for i in range(3):
        np.testing.assert_allclose(batch[i], mfcc_features(clips[i], cfg), atol=1e-4)
    # Different tones must give clearly different features (a constant output would pass the shape checks).
    assert np.linalg.norm(batch[0] - batch[1]) > 1.0 and np.linalg.norm(batch[0] - batch[2]) > 1.0


def test_c0_is_left_out_by_default_so_gain_barely_moves_features():
    y = beeping_clip()
    quiet = mfcc_features(0.1 * y)
    loud = mfcc_features(y)
    with_c0 = MfccConfig(include_c0=True)
    # Without c0 a 20 dB level change leaves the cepstral shape (almost) unchanged; c0 moves a lot.
    assert np.abs(quiet - loud).max() < 1.0
    assert abs(mfcc_features(y, with_c0)[0] - mfcc_features(0.1 * y, with_c0)[0]) > 10.0


def test_config_round_trip_names_and_validation():
    cfg = MfccConfig(n_mfcc=12, deltas=2, summary="mean+std")
    assert MfccConfig.from_dict(cfg.to_dict()) == cfg
    names = cfg.feature_names()
    assert len(names) == cfg.n_features == 72
    assert names[0] == "mean_c1" and names[12] == "mean_d_c1" and names[36] == "std_c1"
    with pytest.raises(ValueError):
        MfccConfig(deltas=3)
    with pytest.raises(ValueError):
        MfccConfig(n_mfcc=40, n_mels=40)
    with pytest.raises(ValueError):
        MfccConfig(summary="median")


def test_short_clips_are_padded_and_short_delta_width_shrinks():
    cfg = MfccConfig(deltas=2)
    out = mfcc_features(beeping_clip(seconds=0.05), cfg)  # 800 samples: 2 windows only
    assert out.shape == (72,) and np.all(np.isfinite(out))
    silence = mfcc_features(np.zeros(4000, np.float32))
    assert np.all(np.isfinite(silence))
