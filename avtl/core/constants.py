"""Numbers the whole package shares, defined once.

Pure data, no imports beyond the standard library: the core, the adapters, the application layer and the CLI
all read their defaults from here, so a default changes in one place.
"""

from __future__ import annotations

#: Data point length in seconds: one audio frame (250 ms as in the paper), the unit of every decision.
DEFAULT_POINT_S = 0.25

#: Detector confidence threshold used at run time (boxes below it are dropped before HSV).
DEFAULT_DETECTOR_CONF = 0.25

#: Class-aware NMS IoU threshold of the detector's post-processing.
DEFAULT_NMS_IOU = 0.45
#: Detector runtimes; ``auto`` is resolved per machine (:func:`avtl.models.detector.resolve_backend`).
DETECTOR_BACKENDS: tuple[str, ...] = ("auto", "onnxruntime", "openvino", "openvino-bf16")
DEFAULT_DETECTOR_BACKEND = "auto"

#: Fewest coloured (red + green) pixels inside a box for the HSV step to decide; the paper's rule is 1.
DEFAULT_MIN_PIXELS = 1

#: Shipped model names the runtime loads when nothing else is asked for.
DEFAULT_DETECTOR = "ptl-detector-single"
DEFAULT_AUDIO_MODEL = "audio-rf-au"
DEFAULT_FUSION_MODEL = "fusion-rf"

#: Colour profile used by the HSV step when none is given (a shipped profile name).
DEFAULT_COLOUR_PROFILE = "default"

#: Sample rate (Hz) the pipeline's audio features are computed at.
DEFAULT_SAMPLE_RATE = 16000
