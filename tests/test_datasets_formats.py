"""Pascal VOC, ImVisible CSV (+ YOLO join), class folders and the two-file audio layout."""

from __future__ import annotations

import numpy as np
import pytest

from avtl.core.types import LightState
from avtl.datasets import AUDIO_EXTS, DatasetFormatError
from avtl.datasets.audio_layout import (
    detect_audio_layout,
    find_audio_sources,
    find_two_file_layout,
    write_two_file_layout,
)
from avtl.datasets.class_folders import list_class_files, write_class_audio, write_class_image
from avtl.datasets.imvisible import (
    ImVisibleRow,
    join_with_yolo,
    read_imvisible_csv,
    write_imvisible_csv,
)
from avtl.datasets.voc import read_voc, read_voc_folder, write_voc
from avtl.datasets.yolo import write_yolo_labels, write_yolo_sample
from avtl.media import read_audio


def test_voc_round_trip_and_one_based_pixels(tmp_path):
    boxes = np.array([[0, 0, 10, 20], [100.5, 40, 130.25, 99]], np.float32)
    image = write_class_image(tmp_path, "JPEGImages", "img", np.zeros((120, 160, 3), np.uint8))
    path = write_voc(
        tmp_path / "Annotations" / "img.xml", image, 160, 120, boxes, ["red", "green"], difficult=[0, 1]
    )
    text = path.read_text()
    assert "<xmin>1</xmin>" in text and "<xmax>10</xmax>" in text  # VOC is 1-based inclusive
    ann = read_voc(path)
    assert (ann.filename, ann.width, ann.height, ann.depth) == ("img.jpg", 160, 120, 3)
    np.testing.assert_allclose(ann.boxes_xyxy, boxes)
    assert ann.names == ["red", "green"] and ann.difficult.tolist() == [False, True]
    assert ann.image_path == image  # found through the sibling JPEGImages folder
    np.testing.assert_array_equal(ann.class_ids(["red", "green"]), [0, 1])
    assert [a.filename for a in read_voc_folder(tmp_path / "Annotations")] == ["img.jpg"]


def test_voc_rejects_malformed_xml(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<annotation><size><width>10</width></size>")
    with pytest.raises(DatasetFormatError, match="bad.xml"):
        read_voc(bad)
    bad.write_text(
        "<annotation><size><width>10</width><height>5</height></size><object><name>x</name></object></annotation>"
    )
    with pytest.raises(DatasetFormatError, match="no <bndbox>"):
        read_voc(bad)


ROWS = [
    ImVisibleRow("a.jpg", 0, (1464.0, 2070.0, 1568.0, 1002.0), False),
    ImVisibleRow("b.jpg", 1, (10.5, 20.0, 30.0, 40.25), True),
    ImVisibleRow("c.jpg", 2, (1.0, 2.0, 3.0, 4.0), False),
    ImVisibleRow("d.jpg", 3, (1.0, 2.0, 3.0, 4.0), False),
    ImVisibleRow("e.jpg", 4, (5.0, 6.0, 7.0, 8.0), False),
]


def test_imvisible_csv_round_trip_with_bom(tmp_path):
    path = write_imvisible_csv(tmp_path / "train.csv", ROWS)
    raw = path.read_bytes()
    assert raw.startswith(b"\xef\xbb\xbffile,mode,x1,y1,x2,y2,block\n")
    assert read_imvisible_csv(path) == ROWS
    assert [r.state for r in ROWS] == [LightState.RED, LightState.GREEN, None, None, LightState.NONE]


def test_imvisible_csv_reads_without_bom_and_original_header(tmp_path):
    path = tmp_path / "validation.csv"
    path.write_text("file, mode, x1, y1, x2, y2, blocked\nheshan_0.jpg, 1, 10, 20, 30, 40, 1\n")
    assert read_imvisible_csv(path) == [ImVisibleRow("heshan_0.jpg", 1, (10.0, 20.0, 30.0, 40.0), True)]
    path.write_text("file,mode,x1,y1,x2,y2,block\nx.jpg,7,1,2,3,4,0\n")
    with pytest.raises(DatasetFormatError, match=r"validation\.csv:2: mode must be 0-4"):
        read_imvisible_csv(path)


def test_imvisible_join_with_yolo_boxes(tmp_path):
    images = tmp_path / "images" / "train"
    rng = np.random.default_rng(0)
    housing = {
        "a.jpg": ([[100, 50, 120, 100]], [0]),
        "b.jpg": ([[10, 10, 20, 40], [200, 60, 215, 95]], [1, 1]),
    }
    for row in ROWS:
        stem = row.file[:-4]
        boxes, ids = housing.get(row.file, (np.zeros((0, 4)), []))
        if row.file != "e.jpg":  # the 'none' image has no label file at all
            write_yolo_sample(
                tmp_path, "train", stem, rng.integers(0, 255, (180, 240, 3), np.uint8), boxes, ids
            )
        else:
            write_class_image(tmp_path / "images", "train", stem, np.zeros((180, 240, 3), np.uint8))
    csv_path = write_imvisible_csv(tmp_path / "train.csv", ROWS)
    joined = join_with_yolo(csv_path, images)
    assert [s.row.file for s in joined] == ["a.jpg", "b.jpg", "e.jpg"]  # countdown modes dropped
    assert [s.state for s in joined] == [LightState.RED, LightState.GREEN, LightState.NONE]
    np.testing.assert_allclose(joined[1].boxes_xyxy, housing["b.jpg"][0], atol=0.01)
    assert joined[1].box_states(["red", "green"]) == ["green", "green"]
    assert (joined[0].width, joined[0].height) == (240, 180)
    assert not joined[2].has_labels and len(joined[2].boxes_xyxy) == 0
    kept = join_with_yolo(ROWS, images, keep_countdown=True)
    assert [s.state for s in kept][2:4] == [LightState.UNAVAILABLE] * 2
    with pytest.raises(DatasetFormatError, match="no YOLO labels"):
        join_with_yolo(ROWS, images, require_labels=True)
    # An explicit labels folder works as well as the images -> labels rule.
    other = tmp_path / "housing_labels"
    write_yolo_labels(other / "a.txt", [[1, 2, 3, 4]], [0], 240, 180)
    np.testing.assert_allclose(
        join_with_yolo(ROWS[:1], images, other)[0].boxes_xyxy, [[1, 2, 3, 4]], atol=1e-3
    )


def test_class_folder_images_and_audio(tmp_path):
    for cls in ("red", "green"):
        for i in range(2):
            write_class_image(tmp_path / "img", cls, f"{cls}{i}", np.full((8, 8, 3), i, np.uint8))
            write_class_audio(tmp_path / "aud", cls, f"{cls}{i}", np.zeros(160), 16000)
    (tmp_path / "img" / "red" / "notes.txt").write_text("ignored")
    (tmp_path / "img" / ".cache").mkdir()
    files = list_class_files(tmp_path / "img")
    assert [(p.name, c) for p, c in files] == [
        ("green0.jpg", "green"),
        ("green1.jpg", "green"),
        ("red0.jpg", "red"),
        ("red1.jpg", "red"),
    ]
    audio = list_class_files(tmp_path / "aud", AUDIO_EXTS, classes=["red", "green"])
    assert [c for _, c in audio] == ["red", "red", "green", "green"]
    with pytest.raises(DatasetFormatError, match="no class folder"):
        list_class_files(tmp_path / "img", classes=["red", "amber"])
    with pytest.raises(DatasetFormatError, match="no .wav"):
        list_class_files(tmp_path / "img", (".wav",))


def test_two_file_audio_layout(tmp_path):
    t = np.arange(8000) / 8000
    recordings = {"red": 0.3 * np.sin(2 * np.pi * 500 * t), "green": 0.3 * np.sin(2 * np.pi * 880 * t)}
    written = write_two_file_layout(tmp_path / "hand", recordings, 8000)
    layout = find_two_file_layout(tmp_path / "hand")
    assert layout == written and detect_audio_layout(tmp_path / "hand") == "two-file"
    np.testing.assert_allclose(read_audio(layout["green"], 8000), recordings["green"], atol=1e-4)
    assert sorted(c for _, c in find_audio_sources(tmp_path / "hand")) == ["green", "red"]
    # Case and extension do not matter; a duplicate class or a missing one is an error naming the folder.
    (tmp_path / "hand" / "green.wav").rename(tmp_path / "hand" / "GREEN.flac")
    assert find_two_file_layout(tmp_path / "hand")["green"].name == "GREEN.flac"
    write_two_file_layout(tmp_path / "hand", {"red": recordings["red"]}, 8000, ext=".flac")
    with pytest.raises(DatasetFormatError, match="more than one recording"):
        find_two_file_layout(tmp_path / "hand")
    (tmp_path / "solo").mkdir()
    write_two_file_layout(tmp_path / "solo", {"red": recordings["red"]}, 8000)
    with pytest.raises(DatasetFormatError, match="green.wav"):
        find_two_file_layout(tmp_path / "solo")


def test_audio_sources_from_class_folders(tmp_path):
    for cls in ("red", "green"):
        write_class_audio(tmp_path, cls, "clip", np.zeros(100), 16000, ext=".flac")
    assert detect_audio_layout(tmp_path) == "folders"
    assert [c for _, c in find_audio_sources(tmp_path)] == ["red", "green"]
    with pytest.raises(DatasetFormatError, match="neither"):
        detect_audio_layout(tmp_path / "red")
