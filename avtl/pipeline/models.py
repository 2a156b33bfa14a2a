"""The feature-level fusion model at run time: a Random Forest exported to ONNX, run by ONNX Runtime.

The manifest (kind ``fusion``) records the feature layout the forest was trained on:
``feature_config = {"vision": ["p_red", "p_green"], "mfcc": <MfccConfig.to_dict()>, "frame_s": 0.25,
"vision_averaging": ...}``; the model is never unpickled.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from avtl.core.mfcc import MfccConfig
from avtl.core.types import BINARY_CLASSES
from avtl.models.manifest import Manifest, load_manifest
from avtl.models.onnx import make_session
from avtl.models.registry import DEFAULT_FUSION, resolve_model

VISION_FEATURES = ("p_red", "p_green")


class FusionClassifier:
    """Red/green probabilities from ``[avg P_red, avg P_green] ‖ MFCC`` rows.

    Parameters
    ----------
    onnx_path : the ONNX file (a skl2onnx RandomForestClassifier with ``zipmap=False``).
    manifest : its manifest; ``classes`` must be ``["red", "green"]`` and ``feature_config`` as above.
    threads : ONNX Runtime intra-op threads.
    """

    def __init__(self, onnx_path: str | Path, manifest: Manifest, threads: int | None = 1):
        if manifest.kind != "fusion":
            raise ValueError(f"{onnx_path}: manifest kind is {manifest.kind!r}, not 'fusion'")
        if list(manifest.classes) != list(BINARY_CLASSES):
            raise ValueError(
                f"{onnx_path}: fusion classes {manifest.classes}, expected {list(BINARY_CLASSES)}"
            )
        self.onnx_path = Path(onnx_path)
        self.manifest = manifest
        self.mfcc_config = MfccConfig.from_dict(manifest.feature_config.get("mfcc", {}))
        self.frame_s = float(manifest.feature_config.get("frame_s", 0.25))
        self.n_features = len(VISION_FEATURES) + self.mfcc_config.n_features
        self._session = make_session(self.onnx_path, threads)
        self._input = self._session.get_inputs()[0].name
        outputs = [o.name for o in self._session.get_outputs()]
        self._prob_output = "probabilities" if "probabilities" in outputs else outputs[-1]

    @classmethod
    def load(cls, name_or_path: str | Path = DEFAULT_FUSION, threads: int | None = 1) -> FusionClassifier:
        manifest, onnx_path = load_manifest(resolve_model(name_or_path))
        return cls(onnx_path, manifest, threads)

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        """``(N, 2)`` probabilities in (red, green) order for ``(N, n_features)`` rows."""
        X = np.ascontiguousarray(np.asarray(X, np.float32).reshape(-1, self.n_features))
        (probs,) = self._session.run([self._prob_output], {self._input: X})
        return np.asarray(probs, np.float64).reshape(-1, 2)

    def __repr__(self) -> str:
        return f"FusionClassifier({self.onnx_path.name}, features={self.n_features})"
