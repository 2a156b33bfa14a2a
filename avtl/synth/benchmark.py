"""The fixed benchmark suite: a few minutes of labelled robot video per test condition.

The paper evaluates on 85 min of robot video (50 stationary, 15 occluded, 20 moving). Its data are not public,
so later avtl evaluations run on this suite instead: for each condition several 30-60 s clips with different
seeds (so different light-cycle timings and signal devices), lighting (day, dusk, night) and housing sizes
(about 20-300 px tall at 1080p, moving clips growing as the robot approaches). Everything is a deterministic
function of ``seed`` and ``minutes_per_condition``; ``index.json`` holds no timings so that two runs give
identical files (generation timings go to ``timing.json``).

Layout::

    OUT/index.json, OUT/index.csv, OUT/timing.json
    OUT/<condition>/<condition>_<k>_s<seed>.mp4 (+ .labels.csv, .boxes.csv, .json)
"""

from __future__ import annotations

import csv
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

from avtl import __version__
from avtl.synth.video import CONDITIONS, generate_video

#: Housing heights (px at 1080 lines, at the clip's start) each condition's clips cycle through: the first
#: three of each row together span ~20-300 px (moving clips grow by up to ~1.8x).
HOUSING_LADDER: dict[str, tuple[float, ...]] = {
    "stationary": (45.0, 120.0, 230.0, 70.0, 28.0, 160.0, 90.0, 18.0, 300.0, 55.0),
    "occluded": (60.0, 150.0, 25.0, 95.0, 200.0, 40.0, 120.0, 75.0, 260.0, 33.0),
    "moving": (35.0, 85.0, 165.0, 50.0, 22.0, 120.0, 65.0, 140.0, 30.0, 100.0),
}
LIGHTING_CYCLE = ("day", "dusk", "night")
#: Relative clip lengths, cycled: the suite mixes short and long clips.
LENGTH_WEIGHTS = (1.0, 0.8, 1.2, 0.9, 1.1)
TARGET_CLIP_S = 40.0


@dataclass(frozen=True)
class BenchmarkClip:
    """One clip of the suite (all it takes to regenerate it with :func:`avtl.synth.video.generate_video`)."""

    name: str
    condition: str
    seconds: float
    seed: int
    lighting: str
    profile: str
    housing_px: float

    @property
    def relpath(self) -> str:
        return f"{self.condition}/{self.name}.mp4"


def suite_clips(
    seed: int = 0, minutes_per_condition: float = 2.0, profile: str = "au"
) -> list[BenchmarkClip]:
    """The suite's clips: per condition ``round(minutes * 60 / 40)`` clips (at least one) sharing the minutes,
    each 30-60 s long where the total allows."""
    if not minutes_per_condition > 0:
        raise ValueError(f"minutes_per_condition must be positive, not {minutes_per_condition}")
    total = minutes_per_condition * 60.0
    n = max(1, int(round(total / TARGET_CLIP_S)))
    weights = [LENGTH_WEIGHTS[k % len(LENGTH_WEIGHTS)] for k in range(n)]
    lengths = [round(total * w / sum(weights), 1) for w in weights]
    lengths[-1] = round(total - sum(lengths[:-1]), 1)  # the minutes add up exactly
    clips = []
    for ci, condition in enumerate(CONDITIONS):
        ladder = HOUSING_LADDER[condition]
        for k in range(n):
            clip_seed = 1000 * int(seed) + 100 * ci + k + 1
            clips.append(
                BenchmarkClip(
                    name=f"{condition}_{k:02d}_s{clip_seed}",
                    condition=condition,
                    seconds=lengths[k],
                    seed=clip_seed,
                    lighting=LIGHTING_CYCLE[(k + ci) % len(LIGHTING_CYCLE)],
                    profile=profile,
                    housing_px=ladder[k % len(ladder)],
                )
            )
    return clips


_CSV_COLUMNS = (
    "clip",
    "condition",
    "seconds",
    "seed",
    "lighting",
    "profile",
    "housing_px_start",
    "housing_px_end",
    "n_frames",
    "red_s",
    "green_s",
    "mean_visible",
)


def generate_benchmark(
    out_dir: str | Path,
    seed: int = 0,
    minutes_per_condition: float = 2.0,
    width: int = 1920,
    height: int = 1080,
    fps: int = 30,
    profile: str = "au",
    preview: bool = False,
    overwrite: bool = False,
    on_frame: Callable[[], None] | None = None,
    on_clip: Callable[[dict], None] | None = None,
) -> dict:
    """Write the suite under ``out_dir`` and return its index (also written as ``index.json``/``index.csv``).

    Clips already present (video, labels, boxes and metadata) are kept unless ``overwrite``, so an interrupted
    run resumes. ``on_frame()`` is called per rendered frame, ``on_clip(entry)`` per finished clip.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    clips = suite_clips(seed, minutes_per_condition, profile)
    entries, timings = [], []
    t_start = time.perf_counter()
    for clip in clips:
        video = out / clip.relpath
        meta_path = video.with_suffix(".json")
        stem = video.with_suffix("")
        done = all(
            p.exists() for p in (video, Path(f"{stem}.labels.csv"), Path(f"{stem}.boxes.csv"), meta_path)
        )
        if done and not overwrite:
            entry = json.loads(meta_path.read_text())
            for _ in range(int(round(clip.seconds * fps))):
                if on_frame:
                    on_frame()
        else:
            result = generate_video(
                video,
                clip.condition,
                clip.seconds,
                clip.seed,
                width=width,
                height=height,
                fps=fps,
                profile=clip.profile,
                lighting=clip.lighting,
                housing_px=clip.housing_px,
                preview=preview,
                on_frame=(lambda i: on_frame()) if on_frame else None,
            )
            durations = {"red": 0.0, "green": 0.0}
            for iv in result.intervals:
                durations[iv.state.value] = durations.get(iv.state.value, 0.0) + iv.end_s - iv.start_s
            entry = {
                "clip": clip.relpath,
                "labels": f"{clip.condition}/{clip.name}.labels.csv",
                "boxes": f"{clip.condition}/{clip.name}.boxes.csv",
                "condition": clip.condition,
                "seconds": clip.seconds,
                "seed": clip.seed,
                "lighting": result.lighting,
                "profile": clip.profile,
                "housing_px_start": round(result.housing_px[0], 1),
                "housing_px_end": round(result.housing_px[1], 1),
                "n_frames": result.n_frames,
                "width": width,
                "height": height,
                "fps": fps,
                "sample_rate": result.sample_rate,
                "red_s": round(durations["red"], 3),
                "green_s": round(durations["green"], 3),
                "mean_visible": round(result.mean_visible, 4),
            }
            if result.preview_path is not None:
                entry["preview"] = f"{clip.condition}/{result.preview_path.name}"
            meta_path.write_text(json.dumps(entry, indent=2) + "\n")
            timings.append(
                {
                    "clip": clip.relpath,
                    "wall_s": round(result.wall_s, 2),
                    "realtime_factor": round(result.realtime_factor, 3),
                }
            )
        entries.append(entry)
        if on_clip:
            on_clip(entry)
    wall = time.perf_counter() - t_start
    per_condition = {
        c: round(sum(e["seconds"] for e in entries if e["condition"] == c), 3) for c in CONDITIONS
    }
    index = {
        "generator": f"avtl {__version__} synth benchmark",
        "seed": int(seed),
        "minutes_per_condition": float(minutes_per_condition),
        "width": width,
        "height": height,
        "fps": fps,
        "profile": profile,
        "suite": [asdict(c) for c in clips],
        "clips": entries,
        "total_seconds": round(sum(e["seconds"] for e in entries), 3),
        "seconds_per_condition": per_condition,
    }
    (out / "index.json").write_text(json.dumps(index, indent=2) + "\n")
    with open(out / "index.csv", "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(
            handle, fieldnames=list(_CSV_COLUMNS), extrasaction="ignore", lineterminator="\n"
        )
        writer.writeheader()
        for e in entries:
            writer.writerow(e)
    timing = {"wall_s": round(wall, 2), "generated": timings}
    if timings:
        gen_s = sum(t["wall_s"] for t in timings)
        vid_s = sum(e["seconds"] for e in entries if e["clip"] in {t["clip"] for t in timings})
        timing["realtime_factor"] = round(vid_s / gen_s, 3) if gen_s > 0 else None
    (out / "timing.json").write_text(json.dumps(timing, indent=2) + "\n")
    return {**index, "wall_s": wall, "timing": timing}
