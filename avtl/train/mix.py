"""One detector training set from several YOLO data sets: real photos beside the synthetic world.

Real photos (ptl-korea, a user's own street) teach the network what real housings, lenses and JPEG look
like; the synthetic world brings the small, distant, occluded and night housings the photos rarely show.
:func:`mix_detector_datasets` takes any number of YOLO data YAMLs, each with the number (or share) of its
training images to use, and writes one data set whose classes are the detector's:

* ``single``: every light class (``red``, ``greenlight``, ``dont_walk``... see
  :mod:`avtl.datasets.class_names`) and a data set's own ``ptl`` become ``ptl``;
* ``multi``: ``red`` and ``green``.

Boxes of other classes (``crosswalk``, ``countdown``) are dropped, so an image that shows only those is a
background image. Images are linked, never copied (the real set stays where its licence and README are);
labels are rewritten. ``mix.json`` beside ``data.yaml`` records what went in, for the model card.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from avtl.core.types import LightState
from avtl.datasets.class_names import light_state_of
from avtl.datasets.ground_truth import is_known_class
from avtl.datasets.yolo import read_data_yaml, read_yolo_dataset, write_data_yaml, write_yolo_labels

SPLITS = ("train", "val", "test")
MULTI_NAMES = ("red", "green")


@dataclass(frozen=True)
class MixSource:
    """One data set of a mix: its YAML and how much of its train split to use (val/test are used whole).

    ``take`` is a number of images when above 1, a share of the split when in (0, 1]; the images are a
    seeded random sample, the same for the same seed.
    """

    data: Path
    take: float = 1.0
    name: str | None = None

    @classmethod
    def parse(cls, text: str) -> MixSource:
        """``PATH`` or ``PATH:TAKE`` (``real/data.yaml:0.5``, ``synth/data.yaml:800``)."""
        path, sep, take = str(text).rpartition(":")
        if sep and path and not take.startswith(("/", "\\")) and _is_number(take):
            value = float(take)
            if value <= 0:
                raise ValueError(f"--data {text}: the share after ':' must be above 0")
            return cls(Path(path), value)
        return cls(Path(text))

    def label(self) -> str:
        if self.name:
            return self.name
        p = Path(self.data).resolve()
        if p.name not in ("data.yaml", "data.yml"):
            return p.stem
        # avtl synth images writes OUT/single/data.yaml and OUT/multi/data.yaml: name those by OUT.
        return (
            f"{p.parent.parent.name}-{p.parent.name}"
            if p.parent.name in ("single", "multi")
            else p.parent.name
        )


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def class_map(names: list[str], kind: str) -> dict[int, int]:
    """Source class id -> mixed class id for the detector ``kind``; classes left out are dropped."""
    mapping: dict[int, int] = {}
    for i, name in enumerate(names):
        if kind == "single":
            if is_known_class(name):  # a light state or the housing itself
                mapping[i] = 0
        elif (state := light_state_of(name)) in (LightState.RED, LightState.GREEN):
            mapping[i] = MULTI_NAMES.index(state.value)
    return mapping


def _take(count: int, take: float, rng: np.random.Generator) -> np.ndarray:
    n = min(count, int(take)) if take > 1 else max(1, round(count * take)) if count else 0
    if n >= count:
        return np.arange(count)
    return np.sort(rng.choice(count, size=n, replace=False))


def mix_detector_datasets(
    sources: list[MixSource], out_root: Path, kind: str = "single", seed: int = 0
) -> Path:
    """Write the mixed data set under ``out_root``; returns its ``data.yaml``."""
    if kind not in ("single", "multi"):
        raise ValueError(f"kind must be 'single' or 'multi', got {kind!r}")
    if not sources:
        raise ValueError("a mix needs at least one data set")
    labels = [s.label() for s in sources]
    if len(set(labels)) != len(labels):
        raise ValueError(f"two data sets of the mix have the same name {labels}: give each its own folder")
    out_root = Path(out_root)
    rng = np.random.default_rng(seed)
    record: dict = {"kind": kind, "seed": seed, "sources": []}
    splits_written: dict[str, str] = {}
    for source, label in zip(sources, labels, strict=True):
        _, names, doc = read_data_yaml(source.data)
        mapping = class_map(names, kind)
        if not mapping:
            raise ValueError(
                f"{source.data}: none of its classes {names} is a light state a {kind} detector learns"
            )
        entry = {
            "data": str(Path(source.data).resolve()),
            "name": label,
            "classes": {
                names[i]: (["ptl"] if kind == "single" else list(MULTI_NAMES))[j] for i, j in mapping.items()
            },
            "dropped_classes": [n for i, n in enumerate(names) if i not in mapping],
            "take": source.take,
            "images": {},
            "boxes": {},
        }
        for split in SPLITS:
            if not doc.get(split):
                continue
            _, samples = read_yolo_dataset(source.data, split=split)
            chosen = _take(len(samples), source.take, rng) if split == "train" else np.arange(len(samples))
            boxes = 0
            for index in chosen:
                sample = samples[int(index)]
                image = Path(sample.image_path).resolve()
                stem = f"{label}-{image.stem}"
                link = out_root / "images" / split / f"{stem}{image.suffix.lower()}"
                link.parent.mkdir(parents=True, exist_ok=True)
                if link.is_symlink() or link.exists():
                    link.unlink()
                os.symlink(image, link)
                keep = [k for k, c in enumerate(sample.class_ids) if int(c) in mapping]
                ids = np.asarray([mapping[int(sample.class_ids[k])] for k in keep], np.int64)
                box = np.asarray(sample.boxes_xyxy, np.float64).reshape(-1, 4)[keep]
                write_yolo_labels(
                    out_root / "labels" / split / f"{stem}.txt", box, ids, sample.width, sample.height
                )
                boxes += len(keep)
            entry["images"][split] = int(len(chosen))
            entry["boxes"][split] = boxes
            splits_written[split] = f"images/{split}"
        record["sources"].append(entry)
    if "train" not in splits_written:
        raise ValueError("no data set of the mix has a train split")
    names_out = ["ptl"] if kind == "single" else list(MULTI_NAMES)
    data_yaml = write_data_yaml(out_root, names_out, splits_written)
    (out_root / "mix.json").write_text(json.dumps(record, indent=2) + "\n")
    return data_yaml
