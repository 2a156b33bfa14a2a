"""The evaluation loop: both classification methods and the detectors' box metrics over one source.

Two classification methods are compared on every image (or video frame) whose truth is red or green:

* ``single+hsv``: the single-class housing detector's most confident box, classified by HSV pixel counting
  (one row per colour profile evaluated);
* ``multi``: the two-class (red, green) detector's most confident box's class.

No box means ``unavailable``, counted as wrong, as the paper does. Box metrics (precision and recall at the
operating confidence, AP50 and mAP50-95 from a low-confidence pass) use
:class:`~avtl.evaluation.metrics.BoxMatcher`, over all boxes and per box-size bucket (:data:`SIZE_BUCKETS`).
Only boxes of the signal count as truth for the detectors: a data set's other classes (``crosswalk``,
``countdown``) are left out of the box metrics (their number is reported).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from avtl.core.hsv import ColourProfile, HSVStateClassifier, crop_box
from avtl.core.types import Detections, LightState
from avtl.datasets.class_names import light_state_of
from avtl.datasets.ground_truth import is_known_class
from avtl.evaluation.metrics import SCORED_STATES, BoxMatcher, StateTally, box_iou, ground_truth_boxes

#: Confidence of the pass from which AP is computed (boxes below the operating threshold count for AP only).
AP_CONF = 0.001

#: Box-size buckets of the box metrics: housing height in px of a 1080p frame (:func:`height_at_1080p`).
SIZE_BUCKETS: tuple[tuple[str, float, float], ...] = (
    ("<32px", 0.0, 32.0),
    ("32-96px", 32.0, 96.0),
    (">96px", 96.0, float("inf")),
)


def height_at_1080p(heights, image_hw: tuple[int, int], input_hw: tuple[int, int]) -> np.ndarray:
    """Box heights as the height the same box would have in a 1920x1080 frame that the detector, with
    input ``input_hw``, sees at the same pixel size: so a 640x640 photo's 100 px box (letterboxed by 0.6
    into 384x640) counts as 180 px, the size a 1080p frame (scaled by 1/3) must show it at."""
    h0, w0 = image_hw
    ih, iw = input_hw
    return np.asarray(heights, np.float64) * min(ih / h0, iw / w0) / min(ih / 1080.0, iw / 1920.0)


def signal_boxes(truth: Detections) -> tuple[Detections, int]:
    """The boxes of the signal itself (a light state or the housing), and how many others were left out."""
    if not len(truth):
        return truth, 0
    keep = np.asarray([is_known_class(n) for n in truth.class_name], bool)
    return truth[keep], int((~keep).sum())


@dataclass
class VisionMethods:
    """The detectors and colour profiles to compare. ``multi`` may be None (single+HSV only)."""

    single: object  # OnnxDetector
    multi: object | None
    profiles: list[tuple[str, ColourProfile]]
    min_pixels: int = 1
    detection_metrics: bool = True


def _boxes_as_states(truth: Detections) -> Detections:
    """Ground truth with each box named by the light state its class stands for (``redlight`` -> ``red``),
    so a red/green detector's classes match it; other names are kept."""
    names = [(s.value if (s := light_state_of(n)) is not None else n) for n in truth.class_name]
    return ground_truth_boxes(truth.xyxy, names)


def _state_of_class(name: str) -> LightState:
    return LightState(name) if name in ("red", "green") else LightState.UNAVAILABLE


def _add_by_size(buckets: dict, det: Detections, truth: Detections, image_hw, input_hw) -> None:
    det_h = height_at_1080p(det.xyxy[:, 3] - det.xyxy[:, 1], image_hw, input_hw)
    gt_h = height_at_1080p(truth.xyxy[:, 3] - truth.xyxy[:, 1], image_hw, input_hw)
    for matcher in buckets.values():
        matcher.add(det, truth, det_h, gt_h)


def _without_per_class(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k != "per_class"}


def _timed_detect(detector, img) -> tuple[Detections, float]:
    t = time.perf_counter()
    det = detector.detect(img)
    return det, (time.perf_counter() - t) * 1000.0


def evaluate_source(
    name: str,
    kind: str,
    items,
    count: int,
    methods: VisionMethods,
    progress: Callable | None = None,
) -> tuple[dict, list[dict]]:
    """Run both methods over one source; returns its report section and per-item rows."""
    classifiers = [(label, HSVStateClassifier(p, methods.min_pixels)) for label, p in methods.profiles]
    tallies = {f"single+hsv[{label}]": StateTally() for label, _ in classifiers}
    if methods.multi is not None:
        tallies["multi"] = StateTally()
    single_conf = methods.single.conf
    multi_conf = methods.multi.conf if methods.multi is not None else None
    matchers = {}
    by_size: dict[str, dict[str, BoxMatcher]] = {}
    if methods.detection_metrics:
        matchers["single"] = BoxMatcher(tuple(methods.single.class_names), 0.5, single_conf)
        if methods.multi is not None:
            matchers["multi"] = BoxMatcher(tuple(methods.multi.class_names), 0.5, multi_conf)
        for key, m in matchers.items():
            by_size[key] = {
                b: BoxMatcher(m.class_names, 0.5, m.operating_conf, (lo, hi)) for b, lo, hi in SIZE_BUCKETS
            }
        # One low-confidence pass serves AP and, filtered, the operating point.
        methods.single.conf = min(single_conf, AP_CONF)
        if methods.multi is not None:
            methods.multi.conf = min(multi_conf, AP_CONF)
    times = {"single": [], "multi": []}
    rows: list[dict] = []
    n_skipped = 0
    n_other_boxes = 0
    iterable = progress(items, total=count, desc=name, unit="img") if progress else items
    try:
        for item in iterable:
            img = item.load()
            signal, n_other = signal_boxes(item.boxes)
            n_other_boxes += n_other
            truth_xyxy = signal.xyxy
            image_hw = img.shape[:2]
            row: dict = {"source": name, "item": item.key, "truth": item.truth.value if item.truth else ""}
            det_s, ms = _timed_detect(methods.single, img)
            times["single"].append(ms)
            if "single" in matchers:
                # the single-class detector finds housings whatever their state
                truth_s = ground_truth_boxes(truth_xyxy, ["ptl"] * len(truth_xyxy))
                matchers["single"].add(det_s, truth_s)
                _add_by_size(by_size["single"], det_s, truth_s, image_hw, methods.single.input_size)
            det_s = det_s[det_s.confidence >= single_conf]
            best = det_s.best()
            best_box = best.xyxy[0] if len(best) else None
            row["single_conf"] = float(best.confidence[0]) if len(best) else 0.0
            row["single_iou"] = (
                float(box_iou(best.xyxy, truth_xyxy).max()) if len(best) and len(truth_xyxy) else 0.0
            )
            crop = crop_box(img, best_box) if best_box is not None else None
            for label, clf in classifiers:
                r = clf.classify(crop)
                row[f"hsv[{label}]"] = r.state.value
                row[f"p_red[{label}]"] = round(r.p_red, 3)
                row[f"p_green[{label}]"] = round(r.p_green, 3)
                if item.truth in SCORED_STATES:
                    tallies[f"single+hsv[{label}]"].add(item.truth, r.state)
            if methods.multi is not None:
                det_m, ms = _timed_detect(methods.multi, img)
                times["multi"].append(ms)
                if "multi" in matchers:
                    truth = _boxes_as_states(signal)
                    if kind == "video":  # video boxes are housings: their class is the frame's state
                        truth = ground_truth_boxes(truth_xyxy, [item.truth.value] * len(truth_xyxy))
                    matchers["multi"].add(det_m, truth)
                    _add_by_size(by_size["multi"], det_m, truth, image_hw, methods.multi.input_size)
                det_m = det_m[det_m.confidence >= multi_conf]
                bm = det_m.best()
                state = _state_of_class(bm.class_name[0]) if len(bm) else LightState.UNAVAILABLE
                row["multi"] = state.value
                row["multi_conf"] = float(bm.confidence[0]) if len(bm) else 0.0
                if item.truth in SCORED_STATES:
                    tallies["multi"].add(item.truth, state)
            if item.truth not in SCORED_STATES:
                n_skipped += 1
            rows.append(row)
    finally:
        methods.single.conf = single_conf
        if methods.multi is not None:
            methods.multi.conf = multi_conf
    section = {
        "name": name,
        "kind": kind,
        "n_items": len(rows),
        "n_without_red_green_truth": n_skipped,
        "accuracy": {m: t.summary() for m, t in tallies.items()},
        "detection": {m: mt.summary() for m, mt in matchers.items()},
        "detection_by_size": {
            m: {b: _without_per_class(mt.summary()) for b, mt in buckets.items()}
            for m, buckets in by_size.items()
        },
        "n_other_boxes": n_other_boxes,
        "detect_ms": {k: float(np.mean(v)) if v else None for k, v in times.items()},
    }
    return section, rows
