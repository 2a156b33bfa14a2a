"""Dataset formats users already have: YOLO, Pascal VOC, ImVisible CSV, class folders, labelled video."""
