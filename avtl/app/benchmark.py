"""``benchmark``: measured speed of every stage and of the whole pipeline on this machine, with accuracy.

Two parts, both on one 1080p clip (generated in a temporary folder unless a video is given):

- **stages**, each timed alone on a real frame or real audio: per detector and backend the letterbox resize
  and the inference; the tracked path's region inference; HSV per box; MFCC per 250 ms in every shipped
  model's configuration; every audio classifier and fusion model with inputs of the size its manifest
  declares.
- **pipeline runs**, per frame policy x vision path x backend: the streaming pipeline over the clip as fast as
  it goes (real-time factor = media seconds / wall seconds, CPU seconds per media second, frames analysed
  per second, milliseconds per stage inside the run, and the accuracy of its decisions against the clip's
  labels), then the same clip replayed at its own pace (items pushed when their timestamp comes up, as a
  live camera would) for the decision latency after each 250 ms window closes.

Nothing is asserted here and nothing is written: :func:`run_benchmark` returns a :class:`BenchmarkResult`;
the CLI prints or writes it. JSON keys: docs/benchmark.md.
"""

from __future__ import annotations

import bisect
import os
import platform
import queue
import resource
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from avtl.models.registry import DEFAULT_AUDIO, DEFAULT_DETECTOR, DEFAULT_FUSION

POLICIES = ("paper", "all")
#: How far the paced replay reads ahead in the file to release items in time order (seconds).
LOOKAHEAD_S = 0.5
VISIONS = ("full", "tracked")
#: The methods whose accuracy each pipeline run reports (the paper's four and the default primary's filter).
ACCURACY_METHODS = ("vision", "audio", "feature", "decision", "decision+temporal")


# --------------------------------------------------------------------------- results


@dataclass
class StageTiming:
    """One stage timed alone: ``n`` calls, milliseconds per call."""

    stage: str
    unit: str
    mean_ms: float
    median_ms: float
    p95_ms: float
    n: int


@dataclass
class LatencySummary:
    """Milliseconds from the moment a window's end comes up on the (paced) media clock to its decision."""

    p50_ms: float | None
    p95_ms: float | None
    max_ms: float | None
    n: int


@dataclass
class PipelineRun:
    """One pass of the streaming pipeline over the clip (keys documented in docs/benchmark.md)."""

    policy: str
    vision: str
    backend: str
    detector: str
    audio_model: str | None
    fusion_model: str | None
    media_s: float
    wall_s: float
    cpu_s: float
    realtime_factor: float
    cpu_s_per_media_s: float
    frames_decoded: int
    frames_analysed: int
    frames_analysed_per_s: float
    points: int
    ms_per_stage: dict
    latency: LatencySummary | None
    accuracy: dict | None
    detections: dict


@dataclass
class BenchmarkResult:
    video: str
    video_generated: bool
    media: dict
    machine: dict
    stages: list[StageTiming] = field(default_factory=list)
    pipeline: list[PipelineRun] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    peak_rss_mb: float = 0.0
    cpu_s: float = 0.0
    wall_s: float = 0.0

    def to_dict(self) -> dict:
        return asdict(self)


# --------------------------------------------------------------------------- helpers


def time_calls(fn: Callable[[], object], repeats: int, warmup: int = 2) -> tuple[float, float, float]:
    """``(mean, median, p95)`` milliseconds of ``repeats`` calls after ``warmup`` untimed ones."""
    for _ in range(warmup):
        fn()
    ts = np.empty(repeats)
    for k in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts[k] = time.perf_counter() - t0
    ts *= 1000.0
    return float(ts.mean()), float(np.median(ts)), float(np.percentile(ts, 95))


def _stage(name: str, unit: str, fn, repeats: int) -> StageTiming:
    mean, median, p95 = time_calls(fn, repeats)
    return StageTiming(name, unit, round(mean, 3), round(median, 3), round(p95, 3), repeats)


def shipped_models(kind: str) -> list[str]:
    """Names of the shipped models of ``kind`` (``detector``, ``audio``, ``fusion``), from their manifests."""
    import json

    from avtl.models.registry import models_dir

    names = []
    for js in sorted(models_dir().glob("*.json")):
        try:
            d = json.loads(js.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(d, dict) and d.get("kind") == kind and (js.parent / str(d.get("onnx", ""))).is_file():
            names.append(js.stem)
    return names


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far (Linux reports KiB, macOS bytes)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return round(peak / (1024.0 * 1024.0 if platform.system() == "Darwin" else 1024.0), 1)


def machine_info() -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = None
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "load_average": load,
        "python": platform.python_version(),
        "avtl_threads": os.environ.get("AVTL_THREADS"),
    }


def _generate_clip(path: str, seconds: float, seed: int) -> None:
    from avtl.synth.video import generate_video

    generate_video(path, "moving", seconds, seed, width=1920, height=1080)


def generate_clip(folder: Path, seconds: float, seed: int) -> Path:
    """A labelled 1080p30 'moving' clip, rendered in a child process so that its memory is not counted in
    the benchmark's peak RSS."""
    import multiprocessing

    path = folder / "benchmark-1080p.mp4"
    proc = multiprocessing.get_context("spawn").Process(
        target=_generate_clip, args=(str(path), seconds, seed)
    )
    proc.start()
    proc.join()
    if proc.exitcode != 0 or not path.is_file():
        raise RuntimeError(f"generating the benchmark clip failed (exit code {proc.exitcode})")
    return path


class _Accumulator:
    """Seconds and calls per stage, filled from several threads (the GIL makes ``+=`` on floats unsafe)."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self.calls: dict[str, int] = {}
        self._lock = threading.Lock()

    def add(self, stage: str, seconds: float) -> None:
        with self._lock:
            self.seconds[stage] = self.seconds.get(stage, 0.0) + seconds
            self.calls[stage] = self.calls.get(stage, 0) + 1

    def wrap(self, stage: str, fn):
        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.add(stage, time.perf_counter() - t0)

        return timed


def _instrument(vision, acc: _Accumulator) -> None:
    """Time the detector's resize and inference and the HSV step of one pipeline's vision analyser, by
    wrapping the bound methods of this pipeline's own objects (nothing global is patched)."""
    detectors = [getattr(vision, "detector", None), getattr(vision, "region_detector", None)]
    for det, prefix in zip(detectors, ("", "region_"), strict=True):
        if det is None:
            continue
        det.preprocess = acc.wrap(f"{prefix}resize", det.preprocess)
        det._runner = acc.wrap(f"{prefix}detect", det._runner)
    hsv = getattr(vision, "hsv", None)
    if hsv is not None:
        hsv.classify_box = acc.wrap("hsv", hsv.classify_box)


def _timed_source(source, acc: _Accumulator, counts: dict):
    """The media iterator with the time spent producing each item (demux, decode, colour conversion,
    resampling) charged to ``decode``."""
    from avtl.core.types import VideoFrame

    it = iter(source)
    while True:
        t0 = time.perf_counter()
        try:
            item = next(it)
        except StopIteration:
            return
        acc.add("decode", time.perf_counter() - t0)
        if isinstance(item, VideoFrame):
            counts["frames"] += 1
        yield item


def _isolated_models(models):
    """A private copy of ``models`` whose detector objects are this run's alone (so wrapping them for timing
    does not leak into another run)."""
    import copy

    clone = copy.copy(models)
    if models.detector is not None:
        clone.detector = copy.copy(models.detector)
    clone.hsv = copy.copy(models.hsv)
    return clone


def _make_pipeline(models, config, info, vision: str, region_detector):
    from avtl.pipeline.runner import make_pipeline

    pipeline = make_pipeline(
        models,
        config,
        fps=info.fps if info.has_video else None,
        has_video=info.has_video,
        has_audio=info.has_audio,
    )
    if vision == "tracked" and pipeline.vision is not None:
        from avtl.pipeline.tracked import TrackedVision

        pipeline.vision = TrackedVision(models.detector, models.hsv, region_detector=region_detector)
    return pipeline


def _accuracy(decisions, labels_path: Path | None) -> dict | None:
    if labels_path is None or not labels_path.is_file():
        return None
    from avtl.datasets.labelled_video import read_labels
    from avtl.evaluation.fusion import FusionEvaluator

    ev = FusionEvaluator(methods=ACCURACY_METHODS)
    ev.add_video("clip", decisions, read_labels(labels_path))
    conditions = ev.report()["conditions"]
    block = conditions.get("all") or (next(iter(conditions.values())) if conditions else None)
    if block is None:
        return {"points_scored": 0, "overall_accuracy": {m: None for m in ACCURACY_METHODS}}
    methods = block["methods"]
    return {
        "points_scored": block["counts"]["overall"],
        "overall_accuracy": {m: methods[m]["overall_accuracy"] for m in ACCURACY_METHODS if m in methods},
    }


def _latency(pipeline, path: Path, sample_rate: int) -> LatencySummary:
    """Replay ``path`` at its own pace through ``pipeline.push`` (decoding ahead in a thread, as a camera
    driver would) and time each decision against the moment its window's end came up."""
    from avtl.core.types import AudioChunk
    from avtl.media import iter_media

    items: queue.Queue = queue.Queue(maxsize=64)
    done = object()
    failure: list[BaseException] = []

    def reader() -> None:
        try:
            for it in iter_media(path, sample_rate=sample_rate):
                items.put(it)
        except BaseException as exc:  # re-raised below
            failure.append(exc)
        finally:
            items.put(done)

    threading.Thread(target=reader, name="avtl-paced-decode", daemon=True).start()

    def due_of(it) -> float:
        # an audio chunk exists once its last sample has been recorded; a frame at its timestamp
        return it.start_s + it.duration_s if isinstance(it, AudioChunk) else it.time_s

    # Files interleave audio ~0.1 s ahead of video; a live source delivers each stream on its own clock.
    # Items are released in order of their due time (each stream keeps its own order), looking ahead
    # LOOKAHEAD_S in the file so that a frame is not held back behind audio that is due later.
    pending: list = []  # (due, arrival number, item), sorted
    seq = 0
    exhausted = False
    latencies: list[float] = []
    t0 = None
    while True:
        while not exhausted and (not pending or pending[-1][0] < pending[0][0] + LOOKAHEAD_S):
            it = items.get()
            if it is done:
                exhausted = True
                break
            bisect.insort(pending, (due_of(it), seq, it))
            seq += 1
        if not pending:
            break
        due, _, it = pending.pop(0)
        if t0 is None:
            t0 = time.perf_counter() - due
        wait = t0 + due - time.perf_counter()
        if wait > 0:
            time.sleep(wait)
        for d in pipeline.push(it):
            latencies.append(time.perf_counter() - (t0 + d.end_s))
    if failure:
        raise failure[0]
    # points still open at the end of the stream close without a later item: not a latency a robot sees
    pipeline.finish()
    if not latencies:
        return LatencySummary(None, None, None, 0)
    ms = np.maximum(np.asarray(latencies) * 1000.0, 0.0)
    return LatencySummary(
        round(float(np.percentile(ms, 50)), 2),
        round(float(np.percentile(ms, 95)), 2),
        round(float(ms.max()), 2),
        int(len(ms)),
    )


# --------------------------------------------------------------------------- the two parts


def stage_timings(
    frame: np.ndarray,
    detectors: Sequence[str],
    audio_models: Sequence[str],
    fusion_models: Sequence[str],
    backends: Sequence[str],
    repeats: int,
    threads: int | None,
    skipped: list[str],
    seed: int = 0,
) -> list[StageTiming]:
    """Every stage timed alone (see the module docstring)."""
    import cv2

    from avtl.core.hsv import HSVStateClassifier
    from avtl.core.mfcc import MfccConfig, mfcc_features
    from avtl.models.detector import OnnxDetector
    from avtl.pipeline.tracked import DEFAULT_REGION_SIZE

    rows: list[StageTiming] = []
    for name in detectors:
        for backend in backends:
            try:
                det = OnnxDetector.load(name, backend=backend, threads=threads)
            except (FileNotFoundError, ValueError, ImportError, RuntimeError) as exc:
                skipped.append(f"detector {name} ({backend}): {exc}")
                continue
            h, w = det.input_size
            blob, _, _ = det.preprocess(frame)
            tag = f"{name} {h}x{w} ({backend})"
            rows.append(
                _stage(f"resize {tag}", "per 1080p frame", lambda d=det: d.preprocess(frame), repeats)
            )
            rows.append(
                _stage(f"detect {tag}", "per frame (inference)", lambda d=det, b=blob: d.raw(b), repeats)
            )
            rows.append(
                _stage(f"resize+detect+NMS {tag}", "per 1080p frame", lambda d=det: d.detect(frame), repeats)
            )
            try:
                region = det.with_input_size(*DEFAULT_REGION_SIZE)
            except ValueError as exc:
                skipped.append(f"region detector {name}: {exc}")
                continue
            rh, rw = DEFAULT_REGION_SIZE
            crop = frame[: 3 * rh, : 3 * rw]
            rows.append(
                _stage(
                    f"region resize+detect+NMS {name} {rh}x{rw} ({backend})",
                    f"per {crop.shape[1]}x{crop.shape[0]} region",
                    lambda d=region, c=crop: d.detect(c),
                    repeats,
                )
            )
    hsv = HSVStateClassifier()
    for bh in (40, 120, 300):
        crop = np.ascontiguousarray(cv2.resize(frame[:bh, : max(8, bh // 2)], (max(8, bh // 2), bh)))
        rows.append(
            _stage(f"HSV {bh // 2}x{bh} box", "per box", lambda c=crop: hsv.classify(c), repeats * 10)
        )

    rng = np.random.default_rng(seed)
    configs: dict[str, MfccConfig] = {}
    classifiers = []
    for name in audio_models:
        try:
            from avtl.models.audio_classifier import AudioClassifier

            clf = AudioClassifier.load(name)
        except (FileNotFoundError, ValueError, ImportError) as exc:
            skipped.append(f"audio model {name}: {exc}")
            continue
        classifiers.append((name, clf))
        configs.setdefault(_mfcc_label(clf.config), clf.config)
    fusions = []
    for name in fusion_models:
        try:
            from avtl.pipeline.models import FusionClassifier

            fus = FusionClassifier.load(name)
        except (FileNotFoundError, ValueError, ImportError) as exc:
            skipped.append(f"fusion model {name}: {exc}")
            continue
        fusions.append((name, fus))
        configs.setdefault(_mfcc_label(fus.mfcc_config), fus.mfcc_config)
    features: dict[str, np.ndarray] = {}
    for label, cfg in configs.items():
        clip = (0.05 * rng.standard_normal(int(round(0.25 * cfg.sample_rate)))).astype(np.float32)
        rows.append(
            _stage(f"MFCC {label}", "per 250 ms", lambda c=clip, k=cfg: mfcc_features(c, k), repeats * 10)
        )
        features[label] = mfcc_features(clip, cfg)[None, :].astype(np.float32)
    for name, clf in classifiers:
        x = features[_mfcc_label(clf.config)]
        rows.append(
            _stage(
                f"classify {name} ({x.shape[1]} features)",
                "per window",
                lambda c=clf, v=x: c.predict_proba_features(v),
                repeats * 10,
            )
        )
    for name, fus in fusions:
        x = np.concatenate([[[80.0, 20.0]], features[_mfcc_label(fus.mfcc_config)]], axis=1).astype(
            np.float32
        )
        rows.append(
            _stage(
                f"fuse {name} ({x.shape[1]} features)",
                "per data point",
                lambda f=fus, v=x: f.predict_proba(v),
                repeats * 10,
            )
        )
    return rows


def _mfcc_label(cfg) -> str:
    return f"{cfg.n_mfcc} {cfg.summary} ({cfg.n_features} features, {cfg.sample_rate // 1000} kHz)"


def pipeline_run(
    video: Path,
    labels_path: Path | None,
    models,
    model_names: dict,
    policy: str,
    vision: str,
    backend: str,
    region_detector,
    latency: bool = True,
) -> PipelineRun:
    """The whole pipeline over ``video`` once as fast as it goes, then once paced (see module docstring)."""
    from avtl.media import iter_media, probe
    from avtl.pipeline.stream import PipelineConfig

    info = probe(video)
    config = PipelineConfig(policy=policy)
    run_models = _isolated_models(models)
    region = None
    if vision == "tracked" and region_detector is not None:
        import copy

        region = copy.copy(region_detector)
    pipeline = _make_pipeline(run_models, config, info, vision, region)
    acc = _Accumulator()
    if pipeline.vision is not None:
        _instrument(pipeline.vision, acc)
    counts = {"frames": 0}
    source = _timed_source(iter_media(video, sample_rate=pipeline.sample_rate), acc, counts)
    c0, t0 = time.process_time(), time.perf_counter()
    decisions = list(pipeline.run_overlapped(source))
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0

    media_s = float(info.duration_s) or (decisions[-1].end_s if decisions else 0.0)
    analysed = int(sum(d.n_selected for d in decisions))
    detected = int(sum(d.n_detected for d in decisions))
    per_frame = {
        k: acc.seconds.get(k, 0.0) for k in ("resize", "detect", "region_resize", "region_detect", "hsv")
    }
    ms = {
        "decode": _per(acc.seconds.get("decode", 0.0), counts["frames"]),
        "resize": _per(per_frame["resize"] + per_frame["region_resize"], analysed),
        "detect": _per(per_frame["detect"] + per_frame["region_detect"], analysed),
        "hsv": _per(per_frame["hsv"], analysed),
        "vision_total": _per(sum(d.timings.get("vision", 0.0) for d in decisions), analysed),
        "mfcc": _per(sum(d.timings.get("audio_mfcc", 0.0) for d in decisions), len(decisions)),
        "classify": _per(sum(d.timings.get("audio_classifier", 0.0) for d in decisions), len(decisions)),
        "fuse": _per(sum(d.timings.get("fusion", 0.0) for d in decisions), len(decisions)),
    }
    detections = {
        "frames_with_housing": detected,
        "full_frame_searches": acc.calls.get("detect", 0),
        "region_searches": acc.calls.get("region_detect", 0),
    }
    lat = None
    if latency:
        paced = _make_pipeline(models, config, info, vision, region_detector)
        lat = _latency(paced, video, paced.sample_rate)
    return PipelineRun(
        policy=policy,
        vision=vision,
        backend=backend,
        detector=model_names["detector"],
        audio_model=model_names["audio"],
        fusion_model=model_names["fusion"],
        media_s=round(media_s, 3),
        wall_s=round(wall, 3),
        cpu_s=round(cpu, 3),
        realtime_factor=round(media_s / wall, 3) if wall > 0 else 0.0,
        cpu_s_per_media_s=round(cpu / media_s, 3) if media_s > 0 else 0.0,
        frames_decoded=counts["frames"],
        frames_analysed=analysed,
        frames_analysed_per_s=round(analysed / wall, 2) if wall > 0 else 0.0,
        points=len(decisions),
        ms_per_stage=ms,
        latency=lat,
        accuracy=_accuracy(decisions, labels_path),
        detections=detections,
    )


def _per(seconds: float, n: int) -> float | None:
    return round(1000.0 * seconds / n, 3) if n else None


def run_benchmark(
    video: str | Path | None = None,
    policies: Sequence[str] = POLICIES,
    visions: Sequence[str] = ("full",),
    backends: Sequence[str] = ("auto",),
    detectors: Sequence[str] = (),
    audio_models: Sequence[str] = (),
    fusion_models: Sequence[str] = (),
    seconds: float = 10.0,
    repeats: int = 30,
    threads: int | None = None,
    seed: int = 0,
    latency: bool = True,
    stages: bool = True,
    work_dir: Path | None = None,
    on_step: Callable[[str], None] | None = None,
) -> BenchmarkResult:
    """Time the stages and the pipeline runs (see the module docstring).

    Stages run with every shipped model plus the ones named in ``detectors`` / ``audio_models`` /
    ``fusion_models``; pipeline runs use the first one named of each, or the pipeline's defaults
    (``ptl-detector-single``, ``audio-rf-au``, ``fusion-rf``). ``auto`` in ``backends`` is reported as the
    backend it stands for on this machine. Without ``video`` a labelled 1080p30 clip of
    ``seconds`` is rendered into ``work_dir`` (default: a temporary folder, removed afterwards).
    """
    from avtl.media import iter_frames, probe
    from avtl.pipeline.runner import Models

    for p in policies:
        if p not in POLICIES:
            raise ValueError(f"unknown frame policy {p!r}; choose from {', '.join(POLICIES)}")
    for v in visions:
        if v not in VISIONS:
            raise ValueError(f"unknown vision path {v!r}; choose from {', '.join(VISIONS)}")
    from avtl.models.detector import resolve_backend

    backends = list(dict.fromkeys(resolve_backend(b) for b in backends))
    step = on_step or (lambda _msg: None)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    with tempfile.TemporaryDirectory(prefix="avtl-benchmark-") as tmp:
        generated = video is None
        if generated:
            step(f"rendering a {seconds:g} s 1080p clip")
            video = generate_clip(Path(work_dir or tmp), seconds, seed)
        video = Path(video)
        info = probe(video)
        labels_path = video.with_name(f"{video.stem}.labels.csv")
        result = BenchmarkResult(
            video=str(video)
            if not generated
            else f"generated: moving, {seconds:g} s, seed {seed}, 1920x1080",
            video_generated=generated,
            media={
                "duration_s": round(info.duration_s, 3),
                "width": info.width,
                "height": info.height,
                "fps": round(info.fps, 3),
                "has_audio": info.has_audio,
                "labelled": labels_path.is_file(),
            },
            machine=machine_info(),
        )
        if stages:
            step("timing the stages")
            frame = next(iter(iter_frames(video, start_s=min(1.0, info.duration_s / 2)))).image
            result.stages = stage_timings(
                frame,
                _unique([*shipped_models("detector"), *detectors]),
                _unique([*shipped_models("audio"), *audio_models]),
                _unique([*shipped_models("fusion"), *fusion_models]),
                backends,
                repeats,
                threads,
                result.skipped,
                seed,
            )
        names = {
            "detector": detectors[0] if detectors else DEFAULT_DETECTOR,
            "audio": audio_models[0] if audio_models else DEFAULT_AUDIO,
            "fusion": fusion_models[0] if fusion_models else DEFAULT_FUSION,
        }
        for backend in backends if policies else ():
            models = Models.load(
                detector=names["detector"],
                audio=names["audio"],
                fusion=names["fusion"],
                detector_backend=backend,
                threads=threads,
            )
            region = None
            if "tracked" in visions:
                from avtl.pipeline.tracked import DEFAULT_REGION_SIZE

                region = models.detector.with_input_size(*DEFAULT_REGION_SIZE)
            for policy in policies:
                for vision in visions:
                    step(f"pipeline frames={policy}, vision={vision}, backend={backend}")
                    result.pipeline.append(
                        pipeline_run(
                            video, labels_path, models, names, policy, vision, backend, region, latency
                        )
                    )
        result.machine["load_average_end"] = machine_info()["load_average"]
    result.peak_rss_mb = peak_rss_mb()
    result.wall_s = round(time.perf_counter() - wall0, 2)
    result.cpu_s = round(time.process_time() - cpu0, 2)
    return result


def _unique(names) -> list[str]:
    out: list[str] = []
    for n in names:
        if n and n != "none" and n not in out:
            out.append(n)
    return out


# --------------------------------------------------------------------------- rendering


def markdown(result: BenchmarkResult) -> str:
    """The stage table and the pipeline table as Markdown."""
    m = result.machine
    lines = [
        f"Machine: {m['cpu']}, {m['cores']} cores, load average {m['load_average']} at the start, "
        f"{m.get('load_average_end')} at the end; AVTL_THREADS={m['avtl_threads']}.",
        f"Clip: {result.video} ({result.media['duration_s']} s, {result.media['width']}x"
        f"{result.media['height']} at {result.media['fps']} fps).",
        "",
    ]
    if result.stages:
        lines += ["| Stage | Unit | Mean (ms) | Median (ms) | p95 (ms) |", "|---|---|---|---|---|"]
        for s in result.stages:
            lines.append(f"| {s.stage} | {s.unit} | {s.mean_ms:.3f} | {s.median_ms:.3f} | {s.p95_ms:.3f} |")
        lines.append("")
    if result.pipeline:
        lines += [
            "| Frames | Vision | Backend | Real-time factor | CPU s per media s | Analysed frames/s | "
            "ms/frame decode, resize, detect, HSV | ms/point MFCC, classify, fuse | "
            "Latency p50/p95/max (ms) | Accuracy vision, audio, feature, decision |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in result.pipeline:
            s = r.ms_per_stage
            lat = r.latency
            acc = (r.accuracy or {}).get("overall_accuracy", {})
            lines.append(
                f"| {r.policy} | {r.vision} | {r.backend} | {r.realtime_factor:.2f} | "
                f"{r.cpu_s_per_media_s:.2f} | "
                f"{r.frames_analysed_per_s:.1f} | {_f(s['decode'])}, {_f(s['resize'])}, {_f(s['detect'])}, "
                f"{_f(s['hsv'])} | {_f(s['mfcc'])}, {_f(s['classify'])}, {_f(s['fuse'])} | "
                + (f"{_f(lat.p50_ms)} / {_f(lat.p95_ms)} / {_f(lat.max_ms)}" if lat else "n/a")
                + " | "
                + ", ".join(_f(acc.get(k)) for k in ("vision", "audio", "feature", "decision"))
                + " |"
            )
        lines.append("")
    lines.append(
        f"Peak RSS {result.peak_rss_mb} MB; CPU {result.cpu_s} s over {result.wall_s} s wall for the whole "
        "benchmark."
    )
    for s in result.skipped:
        lines.append(f"Skipped: {s}")
    return "\n".join(lines)


def _f(v) -> str:
    return "n/a" if v is None else f"{v:.2f}" if isinstance(v, float) else str(v)
