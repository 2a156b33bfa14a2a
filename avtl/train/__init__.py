"""Training (needs the ``train`` extra: Ultralytics, torch, skl2onnx). Never imported on the runtime path."""

import os
from pathlib import Path


def configure_offline_ultralytics() -> None:
    """Keep Ultralytics off the network and writing its settings to a folder we can write.

    Must run before ``import ultralytics``.
    """
    os.environ.setdefault("YOLO_OFFLINE", "1")
    os.environ.setdefault("YOLO_AUTOINSTALL", "False")
    cache = Path(os.environ.get("AVTL_CACHE_DIR", Path.home() / ".cache" / "avtl"))
    os.environ.setdefault("YOLO_CONFIG_DIR", str(cache / "ultralytics"))
    Path(os.environ["YOLO_CONFIG_DIR"]).mkdir(parents=True, exist_ok=True)
