"""Media I/O adapters on PyAV: probe, stream frames and audio, write MP4 (H.264 + AAC) and WAV/FLAC.

Everything ffmpeg reads can be read; errors are :mod:`avtl.media.errors` types with one-line messages naming
the file.
"""

from .audio import iter_audio, iter_media, read_audio
from .errors import (
    MediaError,
    MediaNotFoundError,
    NoAudioStreamError,
    NotMediaError,
    NoVideoStreamError,
    TruncatedMediaError,
)
from .video import MediaInfo, iter_frames, probe
from .writer import VideoWriter, write_audio

__all__ = [
    "MediaError",
    "MediaInfo",
    "MediaNotFoundError",
    "NoAudioStreamError",
    "NoVideoStreamError",
    "NotMediaError",
    "TruncatedMediaError",
    "VideoWriter",
    "iter_audio",
    "iter_frames",
    "iter_media",
    "probe",
    "read_audio",
    "write_audio",
]
