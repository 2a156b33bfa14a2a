"""The JSON manifest that travels beside every ONNX model.

A manifest says what the model is (kind, classes, input or feature configuration), how it was made (data,
command, seed) and how well it did (metrics), and pins the ONNX file by sha256 so a swapped or truncated
file is refused at load time.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

from avtl import __version__

MANIFEST_SUFFIX = ".json"


def sha256_of(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@dataclass
class Manifest:
    """Description of one exported model.

    kind: ``detector`` (YOLO housing or red/green detector), ``audio`` (MFCC classifier) or ``fusion``.
    classes: output class names in output order.
    input: model input description (e.g. ``{"height": 384, "width": 640}`` or ``{"features": 26}``).
    feature_config: the feature extraction the model expects (MFCC parameters, vision feature layout, ...).
    metrics: evaluation numbers measured at training time, keyed by split.
    training: data, command line, seed and library versions used to make the model.
    """

    name: str
    kind: str
    classes: list[str]
    onnx: str
    sha256: str = ""
    input: dict = field(default_factory=dict)
    feature_config: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)
    training: dict = field(default_factory=dict)
    created: str = ""
    avtl_version: str = __version__

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> Manifest:
        known = {k: d[k] for k in cls.__dataclass_fields__ if k in d}
        return cls(**known)


def manifest_path_for(onnx_path: str | Path) -> Path:
    return Path(onnx_path).with_suffix(MANIFEST_SUFFIX)


def write_manifest(onnx_path: str | Path, manifest: Manifest) -> Path:
    """Fill in ``onnx``, ``sha256`` and ``created`` from the file and write ``<model>.json`` beside it."""
    onnx_path = Path(onnx_path)
    manifest.onnx = onnx_path.name
    manifest.sha256 = sha256_of(onnx_path)
    if not manifest.created:
        manifest.created = _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat()
    out = manifest_path_for(onnx_path)
    out.write_text(json.dumps(manifest.to_dict(), indent=2, sort_keys=False) + "\n")
    return out


def load_manifest(path: str | Path, verify: bool = True) -> tuple[Manifest, Path]:
    """Load a manifest given the ``.onnx`` or the ``.json`` path; returns it and the ONNX file's path.

    Raises ``FileNotFoundError`` when either file is missing and ``ValueError`` when the checksum differs.
    """
    path = Path(path)
    json_path = path if path.suffix == MANIFEST_SUFFIX else manifest_path_for(path)
    if not json_path.is_file():
        raise FileNotFoundError(f"no manifest at {json_path}")
    manifest = Manifest.from_dict(json.loads(json_path.read_text()))
    onnx_path = json_path.parent / manifest.onnx
    if not onnx_path.is_file():
        raise FileNotFoundError(f"manifest {json_path} names {manifest.onnx}, which is missing")
    if verify and manifest.sha256 and sha256_of(onnx_path) != manifest.sha256:
        raise ValueError(f"{onnx_path}: sha256 does not match its manifest (file changed or truncated)")
    return manifest, onnx_path
