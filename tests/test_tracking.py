"""Housing tracking: region geometry and the tracker's plan (pure), the YOLOv8 input re-targeting against the
shipped ONNX, the tracked vision path against the full-frame one on a real clip, and the OpenVINO backends."""

from __future__ import annotations

import numpy as np
import pytest

from avtl.core.tracking import HousingTracker, Region, TrackerConfig, region_around

# --------------------------------------------------------------------------- pure geometry and plan


def test_region_is_centred_sized_and_inside_the_frame():
    r = region_around((900, 400, 930, 460), 1920, 1080, 672, 672, context=3.0)
    assert (r.width, r.height) == (672, 672)
    assert abs((r.x1 + r.x2) / 2 - 915) <= 1 and abs((r.y1 + r.y2) / 2 - 430) <= 1
    # near a corner the region is shifted, not shrunk
    c = region_around((5, 5, 25, 45), 1920, 1080, 672, 672, context=3.0)
    assert (c.x1, c.y1, c.width, c.height) == (0, 0, 672, 672)
    e = region_around((1900, 1050, 1919, 1079), 1920, 1080, 672, 672, context=3.0)
    assert (e.x2, e.y2, e.width, e.height) == (1920, 1080, 672, 672)


def test_region_grows_with_a_big_box_keeping_the_aspect_and_clips_to_a_small_frame():
    r = region_around((800, 200, 900, 500), 1920, 1080, 336, 224, context=3.0)
    assert r.height >= 900 and abs(r.width / r.height - 1.5) < 0.01 or r.width == 1920
    small = region_around((10, 10, 50, 90), 320, 180, 672, 672, context=3.0)
    assert (small.x1, small.y1, small.x2, small.y2) == (0, 0, 320, 180)
    with pytest.raises(ValueError, match="positive"):
        region_around((0, 0, 1, 1), 100, 100, 0, 10, 3.0)


def test_tracker_plans_full_then_region_and_refreshes_on_time():
    t = HousingTracker(TrackerConfig(refresh_s=1.0))
    assert t.plan(0.0, 1920, 1080, 672, 672) is None  # no track yet
    t.update(0.0, (900, 400, 930, 460), full_frame=True, confidence=0.9)
    r = t.plan(0.1, 1920, 1080, 672, 672)
    assert isinstance(r, Region) and r.x1 <= 900 and r.x2 >= 930
    t.update(0.1, (902, 401, 932, 461), full_frame=False, confidence=0.8)
    assert t.box == (902.0, 401.0, 932.0, 461.0)
    assert t.plan(0.9, 1920, 1080, 672, 672) is not None
    assert t.plan(1.0, 1920, 1080, 672, 672) is None  # refresh due
    assert t.counts == {"full": 2, "region": 2}


def test_tracker_drops_the_track_after_misses_and_never_tracks_a_weak_box():
    t = HousingTracker(TrackerConfig(miss_tolerance=2))
    t.update(0.0, (900, 400, 930, 460), full_frame=True, confidence=0.9)
    t.update(0.1, None, full_frame=True)
    assert t.tracking  # one miss is tolerated
    t.update(0.2, None, full_frame=True)
    assert not t.tracking and t.plan(0.3, 1920, 1080, 672, 672) is None
    t.update(0.3, (900, 400, 930, 460), full_frame=True, confidence=0.3)
    assert not t.tracking and not t.accepts(0.3) and t.accepts(0.5)


def test_tracker_config_round_trips_and_refuses_nonsense():
    c = TrackerConfig(context=2.5, refresh_s=0.5, miss_tolerance=3, track_conf=0.4)
    assert TrackerConfig.from_dict(c.to_dict()) == c
    for bad in ({"context": 0.5}, {"refresh_s": 0}, {"miss_tolerance": 0}, {"track_conf": 1.5}):
        with pytest.raises(ValueError):
            TrackerConfig(**bad)
    with pytest.raises(ValueError, match="unknown"):
        TrackerConfig.from_dict({"contxt": 2})


# --------------------------------------------------------------------------- the re-targeted detector


def test_anchor_grid_matches_the_shipped_export_and_same_size_retarget_is_identical():
    import onnx
    import onnxruntime as ort
    from onnx import numpy_helper

    from avtl.models.registry import resolve_model
    from avtl.models.yolo_input import anchor_grid, resize_yolov8

    path = resolve_model("ptl-detector-single")
    consts = [numpy_helper.to_array(i) for i in onnx.load(str(path)).graph.initializer]
    points, strides = anchor_grid(384, 640)
    assert any(c.shape == (1, 2, 5040) and np.array_equal(c[0], points) for c in consts)
    assert any(c.shape == (1, 5040) and np.array_equal(c[0], strides) for c in consts)
    x = np.random.default_rng(0).random((1, 3, 384, 640), dtype=np.float32)
    a = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"]).run(None, {"images": x})[0]
    same = resize_yolov8(path, 384, 640)
    b = ort.InferenceSession(same, providers=["CPUExecutionProvider"]).run(None, {"images": x})[0]
    assert np.array_equal(a, b)
    small = resize_yolov8(path, 224, 224)
    c = ort.InferenceSession(small, providers=["CPUExecutionProvider"]).run(
        None, {"images": x[:, :, :224, :224]}
    )
    assert c[0].shape == (1, 5, anchor_grid(224, 224)[0].shape[1])
    with pytest.raises(ValueError, match="multiple"):
        resize_yolov8(path, 200, 224)


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    from avtl.synth.video import generate_video

    out = tmp_path_factory.mktemp("tracking") / "clip.mp4"
    generate_video(out, "stationary", 2.0, 1, width=640, height=360, housing_px=150, lighting="day")
    return out


@pytest.fixture(scope="module")
def detector():
    from avtl.models.detector import OnnxDetector

    return OnnxDetector.load("ptl-detector-single", threads=2)


def test_region_detection_finds_the_housing_where_the_full_frame_does(clip, detector):
    from avtl.media import iter_frames

    frame = next(iter(iter_frames(clip, start_s=0.5))).image
    full = detector.detect(frame)
    assert len(full) >= 1
    x1, y1, x2, y2 = full.best().xyxy[0]
    region = region_around((x1, y1, x2, y2), frame.shape[1], frame.shape[0], 224 / 1.0, 224 / 1.0, 3.0)
    small = detector.with_input_size(224, 224)
    assert small.input_size == (224, 224) and detector.input_size == (384, 640)
    found = small.detect(frame[region.y1 : region.y2, region.x1 : region.x2])
    assert len(found) >= 1
    bx = found.best().xyxy[0] + [region.x1, region.y1, region.x1, region.y1]
    assert np.abs(bx - full.best().xyxy[0]).max() < 0.25 * (y2 - y1)


def test_tracked_vision_detects_on_the_same_frames_as_the_full_path(clip, detector):
    from avtl.media import iter_frames
    from avtl.pipeline.analyzers import DetectorVision
    from avtl.pipeline.tracked import TrackedVision

    full, tracked = DetectorVision(detector), TrackedVision(detector)
    same_state = n = 0
    for frame in iter_frames(clip):
        a, b = full.analyze(frame), tracked.analyze(frame)
        assert a.detected == b.detected, frame.index
        n += 1
        same_state += int((a.p_red > a.p_green) == (b.p_red > b.p_green))
    counts = tracked.tracker.counts
    assert counts["region"] > counts["full"] > 0  # it did track, and it did refresh
    assert same_state >= 0.9 * n


def test_openvino_backends_agree_with_onnxruntime(clip, detector):
    pytest.importorskip("openvino")
    from avtl.media import iter_frames
    from avtl.models.detector import OnnxDetector

    frame = next(iter(iter_frames(clip, start_s=0.5))).image
    ref = OnnxDetector.load("ptl-detector-single", backend="onnxruntime", threads=2).detect(frame).best()
    for backend, tol in (("openvino", 0.05), ("openvino-bf16", 2.0)):
        other = OnnxDetector.load("ptl-detector-single", backend=backend, threads=2).detect(frame).best()
        assert len(other) == 1, backend
        assert np.abs(other.xyxy - ref.xyxy).max() < tol, backend
        assert abs(float(other.confidence[0]) - float(ref.confidence[0])) < (0.001 if tol < 1 else 0.05)
