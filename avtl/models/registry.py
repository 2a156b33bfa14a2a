"""Where shipped and user models are found.

A model argument may be a path to an ``.onnx`` or ``.json`` file, or the name of a shipped model (e.g.
``ptl-detector-single``). Shipped models live in the repository's ``models/`` folder; ``AVTL_MODELS_DIR``
points elsewhere.
"""

from __future__ import annotations

import os
from pathlib import Path

# Names of the models avtl ships, by role. The CLI's defaults refer to these.
DEFAULT_DETECTOR = "ptl-detector-single"
DEFAULT_MULTI_DETECTOR = "ptl-detector-multi"
DEFAULT_AUDIO = "audio-rf-au"
DEFAULT_AUDIO_US = "audio-rf-us"
DEFAULT_FUSION = "fusion-rf"


def models_dir() -> Path:
    env = os.environ.get("AVTL_MODELS_DIR")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2] / "models"


def resolve_model(name_or_path: str | Path) -> Path:
    """Path of the ONNX file for a shipped model name or a user path; ``FileNotFoundError`` if absent."""
    p = Path(name_or_path)
    if p.suffix in (".onnx", ".json"):
        onnx = p.with_suffix(".onnx")
        if not onnx.is_file():
            raise FileNotFoundError(f"model not found: {onnx}")
        return onnx
    candidate = models_dir() / f"{p.name}.onnx"
    if candidate.is_file():
        return candidate
    raise FileNotFoundError(
        f"no model named {name_or_path!r} in {models_dir()} (pass a path to an .onnx file)"
    )
