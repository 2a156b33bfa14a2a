"""The PTL housing detector at run time: a YOLOv8 ONNX export run with ONNX Runtime (or OpenVINO).

No torch and no Ultralytics here: the letterbox, the decoding of YOLOv8's ``(1, 4 + nc, anchors)`` output
and the class-aware NMS are done in numpy, so robots and laptops without the training extra run it.

    det = OnnxDetector.load("ptl-detector-single")      # a shipped name, or a path to .onnx / .json
    boxes = det.detect(bgr)                              # avtl.core.types.Detections in bgr's pixels
"""

from __future__ import annotations

import functools
import logging
import threading
from pathlib import Path

import cv2
import numpy as np

from avtl.core.constants import DEFAULT_DETECTOR_BACKEND, DETECTOR_BACKENDS
from avtl.core.types import Detections
from avtl.models.manifest import Manifest
from avtl.models.onnx import OnnxModel, default_threads, make_session
from avtl.models.registry import DEFAULT_DETECTOR

log = logging.getLogger(__name__)

#: Every backend name a user may give (``auto`` among them) and the runtimes ``auto`` can stand for.
BACKEND_CHOICES = DETECTOR_BACKENDS
BACKENDS = tuple(b for b in DETECTOR_BACKENDS if b != "auto")
#: Ultralytics pads letterboxed images with grey 114; the model was trained on that padding.
PAD_VALUE = 114


def letterbox(bgr: np.ndarray, height: int, width: int) -> tuple[np.ndarray, float, tuple[float, float]]:
    """Resize keeping the aspect ratio and pad (centred, grey 114) to ``height x width``.

    Returns the padded image, the scale applied and the ``(pad_x, pad_y)`` offset of the resized image, so
    that ``original = (letterboxed - pad) / scale``.
    """
    h0, w0 = bgr.shape[:2]
    scale = min(height / h0, width / w0)
    new_w, new_h = max(1, round(w0 * scale)), max(1, round(h0 * scale))
    if (new_w, new_h) != (w0, h0):
        interp = cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR
        resized = cv2.resize(bgr, (new_w, new_h), interpolation=interp)
    else:
        resized = bgr
    pad_x, pad_y = (width - new_w) / 2.0, (height - new_h) / 2.0
    top, left = round(pad_y - 0.1), round(pad_x - 0.1)
    bottom, right = height - new_h - top, width - new_w - left
    out = cv2.copyMakeBorder(resized, top, bottom, left, right, cv2.BORDER_CONSTANT, value=(PAD_VALUE,) * 3)
    return out, scale, (float(left), float(top))


def to_blob(letterboxed_bgr: np.ndarray) -> np.ndarray:
    """``(1, 3, H, W)`` float32 RGB in [0, 1], the layout Ultralytics exports expect."""
    rgb = letterboxed_bgr[..., ::-1]
    return np.ascontiguousarray(rgb.transpose(2, 0, 1)[None], dtype=np.float32) / np.float32(255.0)


def nms(boxes_xyxy: np.ndarray, scores: np.ndarray, iou_threshold: float) -> np.ndarray:
    """Indices kept by greedy non-maximum suppression, highest score first."""
    order = np.argsort(-scores, kind="stable")
    x1, y1, x2, y2 = boxes_xyxy.T
    areas = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    keep: list[int] = []
    while order.size:
        i = int(order[0])
        keep.append(i)
        if order.size == 1:
            break
        rest = order[1:]
        iw = np.clip(np.minimum(x2[i], x2[rest]) - np.maximum(x1[i], x1[rest]), 0, None)
        ih = np.clip(np.minimum(y2[i], y2[rest]) - np.maximum(y1[i], y1[rest]), 0, None)
        inter = iw * ih
        iou = inter / np.maximum(areas[i] + areas[rest] - inter, 1e-9)
        order = rest[iou <= iou_threshold]
    return np.asarray(keep, dtype=np.int64)


def decode_yolov8(
    output: np.ndarray,
    conf: float,
    iou: float,
    class_filter: np.ndarray | None = None,
    max_det: int = 100,
    agnostic: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Boxes (xyxy, input pixels), confidences and class ids from a YOLOv8 head output ``(1, 4+nc, N)``.

    The first four rows are centre-x, centre-y, width, height; the others are per-class scores (already
    sigmoid in Ultralytics exports). NMS is class-aware unless ``agnostic``.
    """
    pred = np.asarray(output)
    if pred.ndim == 3:
        pred = pred[0]
    pred = pred.T  # (N, 4 + nc)
    scores_all = pred[:, 4:]
    class_id = np.argmax(scores_all, axis=1)
    score = scores_all[np.arange(len(pred)), class_id]
    keep = score >= conf
    if class_filter is not None:
        keep &= np.isin(class_id, class_filter)
    if not np.any(keep):
        return np.zeros((0, 4), np.float32), np.zeros(0, np.float32), np.zeros(0, np.int64)
    cxcywh, score, class_id = pred[keep, :4], score[keep], class_id[keep]
    xyxy = np.empty_like(cxcywh)
    xyxy[:, :2] = cxcywh[:, :2] - cxcywh[:, 2:] / 2
    xyxy[:, 2:] = cxcywh[:, :2] + cxcywh[:, 2:] / 2
    # Offsetting each class into its own coordinate block makes one NMS pass class-aware.
    offset = 0.0 if agnostic else class_id[:, None].astype(np.float32) * 8192.0
    kept = nms(xyxy + offset, score, iou)[:max_det]
    return xyxy[kept].astype(np.float32), score[kept].astype(np.float32), class_id[kept].astype(np.int64)


class _OrtRunner:
    """ONNX Runtime on the CPU. ``model`` is a path or serialized bytes (a re-targeted input size)."""

    def __init__(self, model: Path | bytes, threads: int | None) -> None:
        if isinstance(model, bytes):
            import onnxruntime as ort

            opts = ort.SessionOptions()
            opts.intra_op_num_threads = threads or default_threads()
            opts.inter_op_num_threads = 1
            opts.log_severity_level = 3
            self.session = ort.InferenceSession(model, sess_options=opts, providers=["CPUExecutionProvider"])
        else:
            self.session = make_session(model, threads)
        self.input_name = self.session.get_inputs()[0].name
        self.input_shape = self.session.get_inputs()[0].shape

    def __call__(self, blob: np.ndarray) -> np.ndarray:
        return self.session.run(None, {self.input_name: blob})[0]


class _OpenVinoRunner:
    """OpenVINO on the CPU at ``precision`` ``f32`` (matches ONNX Runtime to float rounding) or ``bf16``
    (AMX / AVX512-BF16 CPUs: measured faster, boxes within bf16 rounding; see docs/benchmark.md)."""

    def __init__(self, model: Path | bytes, threads: int | None, precision: str = "f32") -> None:
        import openvino as ov

        core = ov.Core()
        config = {
            "INFERENCE_PRECISION_HINT": precision,
            "INFERENCE_NUM_THREADS": int(threads or default_threads()),
            # one frame at a time, answer as soon as possible (the pipeline keeps frames in order)
            "PERFORMANCE_HINT": "LATENCY",
        }
        if isinstance(model, bytes):
            ov_model = core.read_model(model=model, weights=b"")
        else:
            ov_model = core.read_model(str(model))
        self.input_shape = list(ov_model.inputs[0].get_partial_shape().to_shape())
        self.compiled = core.compile_model(ov_model, "CPU", config)
        # An infer request runs one inference at a time ("Infer Request is busy" otherwise), and one detector
        # serves several threads (the server's sessions): each thread gets its own request, as ONNX Runtime's
        # session.run may be called from several threads at once.
        self._local = threading.local()

    def __call__(self, blob: np.ndarray) -> np.ndarray:
        request = getattr(self._local, "request", None)
        if request is None:
            request = self._local.request = self.compiled.create_infer_request()
        request.infer({0: blob})
        # the output tensor is reused by the next inference: hand back a copy
        return np.array(request.get_output_tensor(0).data)


#: Detector backends: name -> (runner class, keyword arguments).
_RUNNERS = {
    "onnxruntime": (_OrtRunner, {}),
    "openvino": (_OpenVinoRunner, {"precision": "f32"}),
    "openvino-bf16": (_OpenVinoRunner, {"precision": "bf16"}),
}


def _cpu_has_amx() -> bool:
    """Whether the CPU has AMX bf16 tiles (Linux ``/proc/cpuinfo``; elsewhere no)."""
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("flags"):
                    return "amx_bf16" in line.split()
    except OSError:
        pass
    return False


@functools.cache
def _auto_backend() -> str:
    if _cpu_has_amx():
        try:
            import openvino  # noqa: F401
        except ImportError:
            pass
        else:
            return "openvino-bf16"
    return "onnxruntime"


def resolve_backend(backend: str) -> str:
    """The backend ``auto`` stands for here: ``openvino-bf16`` where OpenVINO is installed and the CPU has
    AMX, else ``onnxruntime``.

    bf16 was measured 2.3x faster than f32 on an AMX CPU with the same benchmark accuracy
    (docs/benchmark.md); without AMX OpenVINO emulates bf16 and gains nothing, so ONNX Runtime, which
    always works, is kept. Boxes differ from f32 by bf16 rounding (about 0.4 % of a box side): pass
    ``onnxruntime`` for results that are the same on every machine.
    """
    return _auto_backend() if backend == "auto" else backend


def make_runner(backend: str, model: Path | bytes, threads: int | None):
    """The inference callable ``blob -> raw output`` of ``backend`` for ``model`` (path or bytes)."""
    backend = resolve_backend(backend)
    if backend not in _RUNNERS:
        raise ValueError(f"unknown detector backend {backend!r}; choose from {', '.join(BACKEND_CHOICES)}")
    cls, kwargs = _RUNNERS[backend]
    return cls(model, threads, **kwargs)


class DetectorModel(OnnxModel):
    """YOLOv8 detector exported to ONNX with a fixed ``(1, 3, H, W)`` input.

    Parameters
    ----------
    onnx_path : path of the ONNX file.
    manifest : its manifest (classes, input size).
    conf : minimum class score kept.
    iou : NMS IoU threshold (class-aware).
    classes : keep only these classes (names or ids); ``None`` keeps all.
    backend : ``"auto"`` (default: :func:`resolve_backend`), ``"onnxruntime"``, ``"openvino"`` (f32) or
        ``"openvino-bf16"``; :attr:`backend` holds the one in use.
    threads : intra-op threads (default: ``AVTL_THREADS`` or up to 4).
    max_det : most boxes returned per image.

    The model contract (:class:`avtl.models.onnx.OnnxModel`) is checked before any backend opens the file.
    """

    kind = "detector"
    default_name = DEFAULT_DETECTOR

    def __init__(
        self,
        onnx_path: str | Path,
        manifest: Manifest,
        conf: float = 0.25,
        iou: float = 0.45,
        classes=None,
        backend: str = DEFAULT_DETECTOR_BACKEND,
        threads: int | None = None,
        max_det: int = 100,
    ) -> None:
        if backend not in BACKEND_CHOICES:
            raise ValueError(f"unknown detector backend {backend!r}; choose from {BACKEND_CHOICES}")
        backend = resolve_backend(backend)
        OnnxModel.__init__(self, onnx_path, manifest)  # kind, sha256, ONNX graph vs manifest
        self.onnx_path = Path(onnx_path)
        self.manifest = manifest
        self.conf = float(conf)
        self.iou = float(iou)
        self.backend = backend
        self.max_det = int(max_det)
        self.class_names: tuple[str, ...] = tuple(manifest.classes)
        self.threads = threads
        self._runner = make_runner(backend, self.onnx_path, threads)
        self.input_size = self._resolve_input_size(manifest, self._runner.input_shape)
        self.class_filter = self._resolve_classes(classes)

    @classmethod
    def load(
        cls,
        name_or_path: str | Path = DEFAULT_DETECTOR,
        conf: float = 0.25,
        iou: float = 0.45,
        classes=None,
        backend: str = DEFAULT_DETECTOR_BACKEND,
        threads: int | None = None,
        max_det: int = 100,
    ) -> OnnxDetector:
        """A shipped model by name (``ptl-detector-single``, ``-multi``) or an .onnx / .json path."""
        manifest, onnx_path = cls.read(name_or_path)
        return cls(onnx_path, manifest, conf, iou, classes, backend, threads, max_det)

    @staticmethod
    def _resolve_input_size(manifest: Manifest, shape) -> tuple[int, int]:
        h, w = manifest.input.get("height"), manifest.input.get("width")
        if h is None or w is None:
            if len(shape) == 4 and isinstance(shape[2], int) and isinstance(shape[3], int):
                h, w = shape[2], shape[3]
            else:
                raise ValueError(
                    "detector manifest gives no input height/width and the ONNX input is dynamic"
                )
        return int(h), int(w)

    def check_graph(self, graph) -> None:
        """One ``(1, 3, H, W)`` float32 input matching the manifest's size; a YOLOv8 ``(1, 4 + nc, anchors)``
        output with ``nc`` the manifest's class count."""
        if len(graph.inputs) != 1 or len(graph.outputs) < 1:
            self._fail(f"expected one image input, the graph has {[i.describe() for i in graph.inputs]}")
        image = graph.inputs[0]
        if (
            image.elem_type != "float32"
            or image.shape is None
            or len(image.shape) != 4
            or image.shape[1] != 3
        ):
            self._fail(f"input {image.describe()} is not a (1, 3, H, W) float32 image")
        size = (self.manifest.input.get("height"), self.manifest.input.get("width"))
        if None not in size and None not in image.shape[2:] and tuple(image.shape[2:]) != tuple(size):
            self._fail(
                f"graph input is {image.shape[2]}x{image.shape[3]}, the manifest says {size[0]}x{size[1]}"
            )
        out = graph.outputs[0]
        rows = out.shape[1] if out.shape is not None and len(out.shape) == 3 else None
        if rows is not None and rows != 4 + len(self.manifest.classes):
            self._fail(
                f"output {out.describe()} has {rows - 4} class rows, the manifest names "
                f"{len(self.manifest.classes)} classes {self.manifest.classes}"
            )

    def _resolve_classes(self, classes) -> np.ndarray | None:
        if classes is None:
            return None
        if isinstance(classes, (str, int)):
            classes = [classes]
        ids = []
        for c in classes:
            if isinstance(c, str) and not c.isdigit():
                if c not in self.class_names:
                    raise ValueError(f"class {c!r} not in the detector's classes {self.class_names}")
                ids.append(self.class_names.index(c))
            else:
                i = int(c)
                if not 0 <= i < len(self.class_names):
                    raise ValueError(f"class id {i} out of range for {self.class_names}")
                ids.append(i)
        return np.asarray(sorted(set(ids)), dtype=np.int64)

    def preprocess(self, bgr: np.ndarray) -> tuple[np.ndarray, float, tuple[float, float]]:
        h, w = self.input_size
        boxed, scale, pad = letterbox(bgr, h, w)
        return to_blob(boxed), scale, pad

    def raw(self, blob: np.ndarray) -> np.ndarray:
        """The model's raw output for a prepared blob."""
        return self._runner(blob)

    def detect(self, bgr: np.ndarray) -> Detections:
        """Boxes of one BGR uint8 image in its own pixel coordinates, most confident first."""
        if bgr is None or bgr.ndim != 3 or bgr.shape[2] != 3:
            raise ValueError(
                f"detect expects a (H, W, 3) BGR image, got {None if bgr is None else bgr.shape}"
            )
        blob, scale, (pad_x, pad_y) = self.preprocess(bgr)
        out = self._runner(blob)
        xyxy, score, cls = decode_yolov8(out, self.conf, self.iou, self.class_filter, self.max_det)
        if len(score):
            xyxy[:, [0, 2]] = (xyxy[:, [0, 2]] - pad_x) / scale
            xyxy[:, [1, 3]] = (xyxy[:, [1, 3]] - pad_y) / scale
            h0, w0 = bgr.shape[:2]
            xyxy[:, [0, 2]] = np.clip(xyxy[:, [0, 2]], 0, w0)
            xyxy[:, [1, 3]] = np.clip(xyxy[:, [1, 3]], 0, h0)
        return Detections(xyxy, score, cls, self.class_names)

    def with_input_size(self, height: int, width: int) -> OnnxDetector:
        """The same network (same weights, manifest, thresholds, backend) at a ``height x width`` input,
        re-targeted in memory (:func:`avtl.models.yolo_input.resize_yolov8`): for small regions."""
        from avtl.models.yolo_input import resize_yolov8

        clone = object.__new__(type(self))
        clone.__dict__.update(self.__dict__)
        clone._runner = make_runner(self.backend, resize_yolov8(self.onnx_path, height, width), self.threads)
        clone.input_size = (int(height), int(width))
        return clone

    def __repr__(self) -> str:
        h, w = self.input_size
        return (
            f"{type(self).__name__}({self.onnx_path.name}, classes={self.class_names}, input={h}x{w}, "
            f"conf={self.conf}, iou={self.iou}, backend={self.backend})"
        )


#: The old name, kept for one release.
OnnxDetector = DetectorModel
