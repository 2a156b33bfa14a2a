"""Dataset formats users already have: YOLO, Pascal VOC, ImVisible CSV, class folders, labelled video.

Each module reads and writes one format; see docs/formats.md for the layouts and examples.
"""

from ._common import AUDIO_EXTS, IMAGE_EXTS, VIDEO_EXTS, DatasetFormatError

__all__ = ["AUDIO_EXTS", "IMAGE_EXTS", "VIDEO_EXTS", "DatasetFormatError"]
