"""Colour profiles (HSV ranges per light class) on disk: JSON or YAML, by extension.

The file holds ``ColourProfile.to_dict()``::

    {"name": "calibrated", "description": "...",
     "classes": {"red": [{"lo": 170, "hi": 180, "s_min": 0, "s_max": 255, "v_min": 0, "v_max": 255}],
                 "green": [{"lo": 75, "hi": 100, ...}]}}

or the short form ``{"red": [[170, 180]], "green": [[75, 100]]}``. ``avtl vision hue-histogram
--write-config`` writes it; every ``--ranges`` option reads it. A built-in profile may be named instead of a
path: ``paper-au`` (= ``default``) or ``north-america``.
"""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from avtl.core.hsv import PROFILES, ColourProfile


def load_profile(path_or_name: str | Path) -> ColourProfile:
    """A profile from a ``.json`` / ``.yaml`` / ``.yml`` file, or a built-in profile's name."""
    text = str(path_or_name)
    if text in PROFILES and not Path(text).exists():
        return PROFILES[text]
    path = Path(path_or_name)
    if not path.is_file():
        raise FileNotFoundError(
            f"no colour profile file {path} (built-in profiles: {', '.join(sorted(PROFILES))})"
        )
    raw = path.read_text()
    try:
        data = json.loads(raw) if path.suffix.lower() == ".json" else yaml.safe_load(raw)
    except (json.JSONDecodeError, yaml.YAMLError) as exc:
        raise ValueError(f"{path}: not a readable colour profile ({exc})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a colour profile must be a mapping of classes to hue ranges")
    try:
        return ColourProfile.from_dict(data)
    except (TypeError, KeyError) as exc:
        raise ValueError(f"{path}: malformed colour profile ({exc})") from exc


def save_profile(path: str | Path, profile: ColourProfile) -> Path:
    """Write ``profile`` as JSON (``.json``) or YAML (any other extension)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    d = profile.to_dict()
    if path.suffix.lower() == ".json":
        path.write_text(json.dumps(d, indent=2) + "\n")
    else:
        path.write_text(yaml.safe_dump(d, sort_keys=False))
    return path
