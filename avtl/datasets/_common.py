"""Small helpers shared by the dataset readers."""

from __future__ import annotations

import os
from pathlib import Path

IMAGE_EXTS: tuple[str, ...] = (".jpg", ".jpeg", ".png", ".bmp", ".webp", ".tif", ".tiff")
AUDIO_EXTS: tuple[str, ...] = (".wav", ".flac", ".mp3", ".ogg", ".m4a", ".aac", ".opus")
VIDEO_EXTS: tuple[str, ...] = (".mp4", ".mov", ".mkv", ".avi", ".webm", ".m4v")


class DatasetFormatError(ValueError):
    """A dataset file does not follow its format; the message names the file (and line where it helps)."""

    def __init__(self, path: str | os.PathLike, reason: str, line: int | None = None) -> None:
        self.path = os.fspath(path)
        self.line = line
        where = f"{self.path}:{line}" if line is not None else self.path
        super().__init__(f"{where}: {' '.join(str(reason).split())}")


def image_size(path: str | os.PathLike) -> tuple[int, int]:
    """(width, height) of an image, reading only its header where possible."""
    try:
        from PIL import Image  # header-only read; Pillow comes with matplotlib

        with Image.open(path) as img:
            return int(img.width), int(img.height)
    except ImportError:
        pass
    except OSError as exc:
        raise DatasetFormatError(path, f"not a readable image ({exc})") from None
    import cv2

    img = cv2.imread(os.fspath(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise DatasetFormatError(path, "not a readable image")
    return int(img.shape[1]), int(img.shape[0])


def fmt_float(x: float) -> str:
    """Shortest text that reads back to the same float (so CSVs round-trip exactly)."""
    return repr(float(x))


def sorted_files(root: Path, exts: tuple[str, ...], recursive: bool = False) -> list[Path]:
    pattern = "**/*" if recursive else "*"
    lowered = tuple(e.lower() for e in exts)
    return sorted(p for p in root.glob(pattern) if p.is_file() and p.suffix.lower() in lowered)
