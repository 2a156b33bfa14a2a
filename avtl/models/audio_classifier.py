"""Run-time audio classifier: MFCC features (numpy) + the exported classifier on ONNX Runtime.

Loads an ``.onnx`` + manifest written by ``avtl train audio`` (never a pickle). The manifest's
``feature_config`` fixes the MFCC parameters and the audio frame length ``frame_s``; probabilities come back
with columns in :data:`avtl.core.types.BINARY_CLASSES` order ("red", "green").
"""

from __future__ import annotations

import time
from math import gcd
from pathlib import Path

import numpy as np

from avtl.core.mfcc import MfccConfig, get_extractor
from avtl.core.types import BINARY_CLASSES, LightState
from avtl.models.manifest import Manifest, load_manifest
from avtl.models.onnx import make_session
from avtl.models.registry import DEFAULT_AUDIO, resolve_model


def resample(samples: np.ndarray, from_rate: int, to_rate: int) -> np.ndarray:
    """Polyphase resampling (scipy) for callers that hand over audio at another rate."""
    if from_rate == to_rate:
        return np.asarray(samples, np.float32)
    from scipy.signal import resample_poly

    g = gcd(int(from_rate), int(to_rate))
    return resample_poly(np.asarray(samples, np.float32), int(to_rate) // g, int(from_rate) // g).astype(
        np.float32
    )


class AudioClassifier:
    """Red/green probabilities for audio frames of ``frame_s`` seconds.

    ``threads`` defaults to 1: one frame is a single small tree-ensemble (or k-NN) evaluation, where extra
    intra-op threads only add synchronisation cost.
    """

    def __init__(self, manifest: Manifest, onnx_path: Path, threads: int = 1):
        if manifest.kind != "audio":
            raise ValueError(f"{onnx_path}: manifest kind is {manifest.kind!r}, not 'audio'")
        fc = dict(manifest.feature_config)
        self.manifest = manifest
        self.path = Path(onnx_path)
        self.frame_s = float(fc.get("frame_s", 0.25))
        self.config = MfccConfig.from_dict(fc)
        self.classes = tuple(manifest.classes)
        unknown = set(self.classes) - set(BINARY_CLASSES)
        if unknown:
            raise ValueError(f"{onnx_path}: classes {sorted(unknown)} are not in {BINARY_CLASSES}")
        # Columns of the ONNX output, reordered to BINARY_CLASSES.
        self._columns = [self.classes.index(c) for c in BINARY_CLASSES]
        self._extractor = get_extractor(self.config)
        self._session = make_session(self.path, threads=threads)
        self._input = self._session.get_inputs()[0].name
        outputs = [o.name for o in self._session.get_outputs()]
        self._output = "probabilities" if "probabilities" in outputs else outputs[-1]
        n_in = self._session.get_inputs()[0].shape[-1]
        if isinstance(n_in, int) and n_in != self.config.n_features:
            raise ValueError(
                f"{onnx_path}: model takes {n_in} features, manifest config gives {self.config.n_features}"
            )
        self.last_timings: dict[str, float] = {}

    @classmethod
    def load(cls, name_or_path: str | Path = DEFAULT_AUDIO, threads: int = 1) -> AudioClassifier:
        """A shipped model by name (``audio-rf-au``) or a path to ``MODEL.onnx`` / ``MODEL.json``."""
        manifest, onnx_path = load_manifest(resolve_model(name_or_path))
        return cls(manifest, onnx_path, threads=threads)

    @property
    def sample_rate(self) -> int:
        return self.config.sample_rate

    @property
    def frame_samples(self) -> int:
        return int(round(self.frame_s * self.config.sample_rate))

    def features(self, samples: np.ndarray, sample_rate: int | None = None) -> np.ndarray:
        """MFCC feature vector of one frame (resampled to the model's rate if needed)."""
        if sample_rate is not None and sample_rate != self.config.sample_rate:
            samples = resample(samples, sample_rate, self.config.sample_rate)
        return self._extractor.features(samples)

    def predict_proba_features(self, features: np.ndarray) -> np.ndarray:
        """``(N, D)`` features -> ``(N, 2)`` float32 probabilities, columns ("red", "green")."""
        X = np.asarray(features, np.float32)
        if X.ndim == 1:
            X = X[None]
        if len(X) == 0:
            return np.zeros((0, len(BINARY_CLASSES)), np.float32)
        proba = self._session.run([self._output], {self._input: X})[0]
        return np.asarray(proba, np.float32)[:, self._columns]

    def predict_proba(self, samples: np.ndarray, sample_rate: int | None = None) -> np.ndarray:
        """``(2,)`` probabilities for one audio frame; ``last_timings`` gets the MFCC and classifier ms."""
        t0 = time.perf_counter()
        feats = self.features(samples, sample_rate)
        t1 = time.perf_counter()
        proba = self.predict_proba_features(feats)[0]
        t2 = time.perf_counter()
        self.last_timings = {"mfcc_ms": 1e3 * (t1 - t0), "classifier_ms": 1e3 * (t2 - t1)}
        return proba

    def predict(self, samples: np.ndarray, sample_rate: int | None = None) -> LightState:
        proba = self.predict_proba(samples, sample_rate)
        return LightState(BINARY_CLASSES[int(np.argmax(proba))])

    def frame_starts(self, n_samples: int) -> np.ndarray:
        """Start samples of the whole, non-overlapping frames that fit in ``n_samples``."""
        return np.arange(0, n_samples - self.frame_samples + 1, self.frame_samples, dtype=np.int64)

    def predict_proba_signal(
        self, samples: np.ndarray, sample_rate: int | None = None, batch: int = 1024
    ) -> tuple[np.ndarray, np.ndarray]:
        """Consecutive ``frame_s`` frames of a long signal -> ``(start_s (N,), proba (N, 2))``."""
        if sample_rate is not None and sample_rate != self.config.sample_rate:
            samples = resample(samples, sample_rate, self.config.sample_rate)
        samples = np.ascontiguousarray(samples, np.float32)
        starts = self.frame_starts(len(samples))
        L = self.frame_samples
        probs = []
        for lo in range(0, len(starts), batch):
            clips = np.stack([samples[s : s + L] for s in starts[lo : lo + batch]])
            probs.append(self.predict_proba_features(self._extractor.features_batch(clips)))
        proba = np.concatenate(probs) if probs else np.zeros((0, 2), np.float32)
        return starts / float(self.config.sample_rate), proba
