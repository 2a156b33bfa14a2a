"""The one metrics module of avtl: state tallies, box IoU / AP / matching, and classification metrics.

Every evaluator (vision, audio, fusion) and every trainer that reports a score uses these, so "accuracy"
means the same thing everywhere:

* :class:`StateTally`: decisions per true state (red, green); ``unavailable`` (no detection, a tie, an
  abstention) counts as wrong, as in the paper;
* :func:`box_iou`, :func:`average_precision` and :class:`BoxMatcher`: detector box metrics at one IoU, with
  ground truth carried as :class:`~avtl.core.types.Detections` like the detector's own output;
* :func:`classification_metrics` / :func:`format_metrics`: accuracy, per-class accuracy (recall) and the
  confusion matrix of class-index predictions (the audio classifiers), with :func:`predicted_indices`
  applying the one tie rule of :mod:`avtl.core.states` to probabilities.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from avtl.core.constants import DEFAULT_DETECTOR_CONF
from avtl.core.states import scored_state, states_from_scores
from avtl.core.types import BINARY_CLASSES, Detections, LightState

#: The true states that are scored; a ``none`` truth (no signal) is never in a tally.
SCORED_STATES: tuple[LightState, LightState] = (LightState.RED, LightState.GREEN)


# --------------------------------------------------------------------------------------------- state tally
@dataclass
class StateTally:
    """Counts of decisions per true state: how many, how many right, how many ``unavailable``.

    A ``flashing`` answer counts as red (:func:`avtl.core.states.scored_state`), so the paper's tables stay
    comparable with the paper, which has no flashing state."""

    counts: dict[str, dict[str, int]] = field(
        default_factory=lambda: {s.value: {"n": 0, "correct": 0, "unavailable": 0} for s in SCORED_STATES}
    )

    def add(self, truth: LightState, predicted: LightState) -> None:
        if truth not in SCORED_STATES:
            raise ValueError(f"only red or green truth is scored, not {truth!r}")
        c = self.counts[LightState(truth).value]
        predicted = scored_state(predicted)
        c["n"] += 1
        c["correct"] += int(predicted == truth)
        c["unavailable"] += int(predicted == LightState.UNAVAILABLE)

    def total(self) -> dict[str, int]:
        return {k: sum(c[k] for c in self.counts.values()) for k in ("n", "correct", "unavailable")}

    def summary(self) -> dict:
        """Per state and ``overall``: ``n``, ``correct``, ``unavailable`` and ``accuracy`` (a fraction, None
        without decisions)."""
        out = {
            s: {**c, "accuracy": c["correct"] / c["n"] if c["n"] else None} for s, c in self.counts.items()
        }
        total = self.total()
        out["overall"] = {**total, "accuracy": total["correct"] / total["n"] if total["n"] else None}
        return out

    def percent_table(self) -> dict:
        """The paper's table cells: accuracies in percent (2 decimals, None without decisions), counts and the
        number of unavailable decisions."""

        def pct(right: int, n: int) -> float | None:
            return round(100.0 * right / n, 2) if n else None

        red, green, total = self.counts["red"], self.counts["green"], self.total()
        return {
            "green_accuracy": pct(green["correct"], green["n"]),
            "red_accuracy": pct(red["correct"], red["n"]),
            "overall_accuracy": pct(total["correct"], total["n"]),
            "n_green": green["n"],
            "n_red": red["n"],
            "n_overall": total["n"],
            "unavailable": total["unavailable"],
        }


# --------------------------------------------------------------------------------------------- boxes
def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU matrix ``(len(a), len(b))`` of xyxy boxes."""
    a = np.asarray(a, np.float64).reshape(-1, 4)
    b = np.asarray(b, np.float64).reshape(-1, 4)
    if not len(a) or not len(b):
        return np.zeros((len(a), len(b)))
    tl = np.maximum(a[:, None, :2], b[None, :, :2])
    br = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.prod(np.clip(br - tl, 0, None), axis=2)
    area_a = np.prod(np.clip(a[:, 2:] - a[:, :2], 0, None), axis=1)
    area_b = np.prod(np.clip(b[:, 2:] - b[:, :2], 0, None), axis=1)
    return inter / np.maximum(area_a[:, None] + area_b[None, :] - inter, 1e-12)


def average_precision(recall: np.ndarray, precision: np.ndarray) -> float:
    """All-point interpolated AP (area under the monotone precision envelope)."""
    r = np.concatenate([[0.0], recall, [1.0]])
    p = np.concatenate([[1.0], precision, [0.0]])
    p = np.maximum.accumulate(p[::-1])[::-1]
    idx = np.nonzero(r[1:] != r[:-1])[0]
    return float(np.sum((r[idx + 1] - r[idx]) * p[idx + 1]))


def ground_truth_boxes(xyxy, names: list[str] | tuple[str, ...]) -> Detections:
    """Ground-truth boxes as :class:`Detections` (confidence 1), classes in order of first appearance."""
    class_names = tuple(dict.fromkeys(names)) or ("ptl",)
    ids = np.asarray([class_names.index(n) for n in names], np.int64)
    return Detections(
        np.asarray(xyxy, np.float32).reshape(-1, 4), np.ones(len(ids), np.float32), ids, class_names
    )


#: IoU thresholds of mAP50-95 (COCO's 0.50:0.05:0.95).
COCO_IOUS: tuple[float, ...] = tuple(round(0.5 + 0.05 * i, 2) for i in range(10))


def _match(ious: np.ndarray, threshold: float, gt_ignored: np.ndarray) -> np.ndarray:
    """Greedy matching of detections (rows, highest confidence first) to ground truth (columns).

    Returns per detection 1 (true positive), 0 (false positive) or -1 (matched an ignored box: neither).
    """
    n_det, n_gt = ious.shape
    taken = np.zeros(n_gt, bool)
    out = np.zeros(n_det, np.int8)
    for k in range(n_det):
        if not n_gt:
            break
        cand = np.where(~taken, ious[k], -1.0)
        j = int(np.argmax(cand))
        if cand[j] >= threshold:
            taken[j] = True
            out[k] = -1 if gt_ignored[j] else 1
    return out


@dataclass
class BoxMatcher:
    """Accumulates detections against ground truth, per class, for precision / recall / AP.

    Detections are matched greedily by confidence: each takes the unmatched ground-truth box of its class
    with the highest IoU, and is a true positive when that IoU is at least ``iou`` (AP50 at 0.5; mAP50-95
    repeats the matching at each of :data:`COCO_IOUS`). Classes are matched by name, so ground truth may use
    a different class list than the detector.

    ``size_range`` (``(lo, hi)`` in the units of ``size_of``) scores one box-size bucket the way COCO scores
    its area ranges: ground truth outside the range is ignored (not counted, and a detection that matches
    it is neither right nor wrong), and so is an unmatched detection outside it.
    """

    class_names: tuple[str, ...]
    iou: float = 0.5
    operating_conf: float = DEFAULT_DETECTOR_CONF
    size_range: tuple[float, float] | None = None
    _scores: dict = field(default_factory=dict)
    #: class -> IoU threshold -> per image (scores, true positive), for ``iou`` and each of COCO_IOUS
    _tp: dict = field(default_factory=dict)
    _n_gt: dict = field(default_factory=dict)
    n_images: int = 0

    def _outside(self, sizes: np.ndarray) -> np.ndarray:
        if self.size_range is None:
            return np.zeros(len(sizes), bool)
        lo, hi = self.size_range
        return (sizes < lo) | (sizes >= hi)

    def add(self, det: Detections, truth: Detections, det_size=None, truth_size=None) -> None:
        """One image. ``det_size`` / ``truth_size``: each box's size for ``size_range`` (default: height)."""
        self.n_images += 1
        truth_names = truth.class_name
        det_h = np.asarray(det.xyxy[:, 3] - det.xyxy[:, 1] if det_size is None else det_size, np.float64)
        gt_h = np.asarray(
            truth.xyxy[:, 3] - truth.xyxy[:, 1] if truth_size is None else truth_size, np.float64
        )
        for ci, cname in enumerate(self.class_names):
            in_class = np.asarray([n == cname for n in truth_names], bool)
            g = truth.xyxy[in_class] if len(truth) else truth.xyxy[:0]
            g_ignored = self._outside(gt_h[in_class] if len(truth) else gt_h[:0])
            self._n_gt[cname] = self._n_gt.get(cname, 0) + int((~g_ignored).sum())
            sel = det.class_id == ci
            boxes, scores, sizes = det.xyxy[sel], det.confidence[sel], det_h[sel]
            order = np.argsort(-scores, kind="stable")
            boxes, scores, sizes = boxes[order], scores[order], sizes[order]
            ious = box_iou(boxes, g)
            d_outside = self._outside(sizes)
            for threshold in dict.fromkeys((self.iou, *COCO_IOUS)):
                result = _match(ious, threshold, g_ignored)
                keep = (result >= 0) & ~((result == 0) & d_outside)
                bucket = self._tp.setdefault(cname, {}).setdefault(threshold, [])
                bucket.append((scores[keep], result[keep] == 1))

    def _curve(self, cname: str, threshold: float) -> tuple[np.ndarray, np.ndarray]:
        parts = self._tp.get(cname, {}).get(threshold, [])
        scores = np.concatenate([s for s, _ in parts]) if parts else np.zeros(0)
        tp = np.concatenate([t for _, t in parts]) if parts else np.zeros(0, bool)
        order = np.argsort(-scores, kind="stable")
        return scores[order], tp[order]

    def _ap(self, tp: np.ndarray, n_gt: int) -> float:
        if not n_gt or not len(tp):
            return 0.0
        ctp, cfp = np.cumsum(tp), np.cumsum(~tp)
        return average_precision(ctp / n_gt, ctp / np.maximum(ctp + cfp, 1))

    def per_class(self) -> dict[str, dict]:
        out = {}
        for cname in self.class_names:
            n_gt = self._n_gt.get(cname, 0)
            scores, tp = self._curve(cname, self.iou)
            at_op = scores >= self.operating_conf
            tp_op, n_op = int(tp[at_op].sum()), int(at_op.sum())
            coco = [self._ap(self._curve(cname, t)[1], n_gt) for t in COCO_IOUS]
            out[cname] = {
                "n_gt": n_gt,
                "precision": tp_op / n_op if n_op else 0.0,
                "recall": tp_op / n_gt if n_gt else 0.0,
                "AP50": self._ap(tp, n_gt),
                "AP50-95": float(np.mean(coco)),
                "tp": tp_op,
                "fp": n_op - tp_op,
                "fn": n_gt - tp_op,
            }
        return out

    def summary(self) -> dict:
        """Means over the classes that have ground truth, and the per-class numbers."""
        pc = self.per_class()
        present = [c for c in self.class_names if pc[c]["n_gt"] > 0]

        def mean(key: str) -> float:
            return float(np.mean([pc[c][key] for c in present])) if present else 0.0

        return {
            "iou": self.iou,
            "conf": self.operating_conf,
            "n_images": self.n_images,
            "n_boxes": int(sum(pc[c]["n_gt"] for c in self.class_names)),
            "precision": mean("precision"),
            "recall": mean("recall"),
            "mAP50": mean("AP50"),
            "mAP50-95": mean("AP50-95"),
            "per_class": pc,
        }


# --------------------------------------------------------------------------------------------- classes
#: Class index of a prediction that is no class: a tie (or NaN) under :mod:`avtl.core.states`' rule.
UNAVAILABLE_INDEX = -1


def predicted_indices(proba: np.ndarray, classes: tuple[str, ...] = BINARY_CLASSES) -> np.ndarray:
    """Class index per row of ``(N, 2)`` red/green probabilities by the one tie rule
    (:func:`avtl.core.states.states_from_scores`): :data:`UNAVAILABLE_INDEX` where the answer is
    ``unavailable``."""
    index = {c: i for i, c in enumerate(classes)}
    return np.asarray(
        [index.get(s.value, UNAVAILABLE_INDEX) for s in states_from_scores(proba)], np.int64
    ).reshape(-1)


def classification_metrics(
    y_true: np.ndarray, y_pred: np.ndarray, classes: tuple[str, ...] = BINARY_CLASSES
) -> dict:
    """Overall and per-class accuracy (recall) and the confusion matrix (rows truth, columns prediction) of
    class-index labels, in ``classes`` order.

    A prediction of :data:`UNAVAILABLE_INDEX` counts in ``n`` and as wrong, as in the paper, and is reported
    in ``unavailable`` instead of a confusion-matrix column.
    """
    y_true = np.asarray(y_true, np.int64).reshape(-1)
    y_pred = np.asarray(y_pred, np.int64).reshape(-1)
    k = len(classes)
    answered = y_pred != UNAVAILABLE_INDEX
    confusion = np.zeros((k, k), dtype=np.int64)
    np.add.at(confusion, (y_true[answered], y_pred[answered]), 1)
    unavailable = np.bincount(y_true[~answered], minlength=k)[:k]
    n_per_class = confusion.sum(axis=1) + unavailable
    per_class = {}
    for i, cls in enumerate(classes):
        per_class[cls] = float(confusion[i, i] / n_per_class[i]) if n_per_class[i] else None
    n = int(n_per_class.sum())
    return {
        "accuracy": float(np.trace(confusion) / n) if n else None,
        "per_class_accuracy": per_class,
        "confusion_matrix": confusion.tolist(),
        "confusion_labels": list(classes),
        "n": n,
        "n_per_class": {cls: int(n_per_class[i]) for i, cls in enumerate(classes)},
        "unavailable": int(unavailable.sum()),
    }


def format_metrics(metrics: dict, title: str = "") -> str:
    """Human-readable accuracy lines and confusion matrix of :func:`classification_metrics`' result."""
    lines = [title] if title else []
    acc = metrics["accuracy"]
    lines.append(
        f"  accuracy {100 * acc:.2f}% over {metrics['n']} frames" if acc is not None else "  no frames"
    )
    for cls, a in metrics["per_class_accuracy"].items():
        n = metrics["n_per_class"][cls]
        lines.append(
            f"  {cls:>6}: {100 * a:.2f}% ({n} frames)" if a is not None else f"  {cls:>6}: no frames"
        )
    if metrics.get("unavailable"):
        lines.append(f"  unavailable (ties, counted as wrong): {metrics['unavailable']} frames")
    labels = metrics["confusion_labels"]
    width = max(8, *(len(x) for x in labels)) + 2
    lines.append("  confusion (rows truth, columns predicted):")
    lines.append("  " + " " * width + "".join(f"{x:>{width}}" for x in labels))
    for name, row in zip(labels, metrics["confusion_matrix"], strict=True):
        lines.append("  " + f"{name:>{width}}" + "".join(f"{v:>{width}}" for v in row))
    return "\n".join(lines)


__all__ = [
    "SCORED_STATES",
    "UNAVAILABLE_INDEX",
    "BoxMatcher",
    "StateTally",
    "average_precision",
    "box_iou",
    "classification_metrics",
    "format_metrics",
    "ground_truth_boxes",
    "predicted_indices",
]
