import os

# Tests never show progress bars and never let Ultralytics reach the network.
os.environ.setdefault("AVTL_NO_PROGRESS", "1")
os.environ.setdefault("YOLO_OFFLINE", "1")
os.environ.setdefault("YOLO_AUTOINSTALL", "False")
os.environ.setdefault("AVTL_THREADS", "2")
