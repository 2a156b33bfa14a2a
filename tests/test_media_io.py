"""Media I/O on files the tests write themselves: real PyAV encode/decode, no mocks."""

from __future__ import annotations

import numpy as np
import pytest

from avtl.core.types import AudioChunk, VideoFrame
from avtl.media import (
    MediaError,
    MediaNotFoundError,
    NoAudioStreamError,
    NotMediaError,
    NoVideoStreamError,
    TruncatedMediaError,
    VideoWriter,
    iter_audio,
    iter_frames,
    iter_media,
    probe,
    read_audio,
    write_audio,
)

W, H, FPS, SR = 320, 180, 30, 48000
FLIP_FRAME = 37  # brightness flips and the click sounds at 37/30 s, off any chunk boundary


def _write_flip_video(path, sample_rate=SR, audio_chunk=None, frames=60):
    """Dark frames then bright from FLIP_FRAME on; silence with a click at the same instant."""
    flip_s = FLIP_FRAME / FPS
    audio = np.zeros(int(round(frames / FPS * sample_rate)), np.float32)
    click = int(round(flip_s * sample_rate))
    audio[click : click + 64] = 0.8
    per_frame = audio_chunk or sample_rate // FPS
    with VideoWriter(path, W, H, FPS, sample_rate=sample_rate) as writer:
        pos = 0
        for i in range(frames):
            image = np.full((H, W, 3), 200 if i >= FLIP_FRAME else 30, np.uint8)
            image[10:40, 10 + i : 40 + i] = (0, 0, 255)  # something moving, so frames differ
            writer.write_frame(image)
            # Deliberately not aligned with frames when audio_chunk is given: the writer must not care.
            while pos < (i + 1) * len(audio) // frames:
                writer.write_audio(audio[pos : pos + per_frame])
                pos += per_frame
        if pos < len(audio):
            writer.write_audio(audio[pos:])
    return flip_s


@pytest.fixture(scope="module")
def flip_video(tmp_path_factory):
    path = tmp_path_factory.mktemp("media") / "flip.mp4"
    flip_s = _write_flip_video(path)
    return path, flip_s


@pytest.fixture(scope="module")
def silent_video(tmp_path_factory):
    path = tmp_path_factory.mktemp("media") / "silent.mp4"
    rng = np.random.default_rng(0)
    with VideoWriter(path, W, H, FPS) as writer:
        for _ in range(30):
            writer.write_frame(rng.integers(0, 255, (H, W, 3), dtype=np.uint8))
    return path


@pytest.fixture(scope="module")
def tone_wav(tmp_path_factory):
    path = tmp_path_factory.mktemp("media") / "tone.wav"
    t = np.arange(22050) / 22050.0
    write_audio(path, 0.5 * np.sin(2 * np.pi * 440 * t), 22050)
    return path


def test_probe_reports_size_fps_duration_and_audio(flip_video):
    info = probe(flip_video[0])
    assert (info.width, info.height) == (W, H)
    assert info.fps == pytest.approx(FPS)
    assert info.n_frames == 60
    assert info.duration_s == pytest.approx(2.0, abs=0.05)
    assert info.has_video and info.has_audio
    assert info.audio_sample_rate == SR and info.audio_channels == 1


def test_decoded_frames_have_pts_times_and_the_written_content(flip_video):
    path, flip_s = flip_video
    frames = list(iter_frames(path))
    assert len(frames) == 60
    assert all(
        isinstance(f, VideoFrame) and f.image.shape == (H, W, 3) and f.image.dtype == np.uint8 for f in frames
    )
    assert [f.index for f in frames] == list(range(60))
    np.testing.assert_allclose([f.time_s for f in frames], np.arange(60) / FPS, atol=1e-6)
    # The red patch survives the BGR -> I420 -> BGR round trip as red.
    b, g, r = frames[0].image[25, 25].astype(int)
    assert r > 180 and g < 80 and b < 80
    brightness = np.array([f.image[100:, :].mean() for f in frames])
    assert np.all(brightness[:FLIP_FRAME] < 60) and np.all(brightness[FLIP_FRAME:] > 170)


def test_iter_frames_seeks_to_a_window(flip_video):
    frames = list(iter_frames(flip_video[0], start_s=1.0, end_s=1.5))
    assert [f.index for f in frames] == list(range(30, 45))
    assert frames[0].time_s == pytest.approx(1.0, abs=1e-6)


def test_audio_and_video_agree_within_one_frame(flip_video):
    path, flip_s = flip_video
    frames = list(iter_frames(path))
    brightness = np.array([f.image[100:, :].mean() for f in frames])
    video_flip = frames[int(np.argmax(brightness > 115))].time_s
    audio = read_audio(path, sample_rate=16000)
    audio_click = np.flatnonzero(np.abs(audio) > 0.3)[0] / 16000
    assert abs(video_flip - flip_s) < 1e-6
    assert abs(audio_click - video_flip) < 1.0 / FPS


def test_sync_holds_with_audio_written_in_odd_chunks(tmp_path):
    path = tmp_path / "odd.mp4"
    flip_s = _write_flip_video(path, sample_rate=44100, audio_chunk=777)
    audio = read_audio(path, sample_rate=16000)
    assert abs(np.flatnonzero(np.abs(audio) > 0.3)[0] / 16000 - flip_s) < 1.0 / FPS
    assert len(audio) / 16000 == pytest.approx(2.0, abs=0.1)


def test_read_audio_resamples_to_mono_float32_and_windows(flip_video):
    path, flip_s = flip_video
    audio = read_audio(path, sample_rate=8000)
    assert audio.dtype == np.float32 and audio.ndim == 1
    assert len(audio) / 8000 == pytest.approx(2.0, abs=0.05)
    assert np.abs(audio).max() <= 1.0
    window = read_audio(path, sample_rate=16000, start_s=1.0, end_s=1.5)
    assert len(window) == 8000
    click = np.flatnonzero(np.abs(window) > 0.3)[0] / 16000 + 1.0
    assert abs(click - flip_s) < 1.0 / FPS


def test_iter_audio_chunks_join_to_read_audio(flip_video):
    path, _ = flip_video
    chunks = list(iter_audio(path, sample_rate=16000, chunk_s=0.25))
    assert all(isinstance(c, AudioChunk) and c.sample_rate == 16000 for c in chunks)
    assert all(len(c.samples) == 4000 for c in chunks[:-1])
    np.testing.assert_allclose([c.start_s for c in chunks], np.arange(len(chunks)) * 0.25, atol=1e-9)
    np.testing.assert_array_equal(np.concatenate([c.samples for c in chunks]), read_audio(path, 16000))


def test_iter_media_interleaves_both_streams_on_one_clock(flip_video):
    path, flip_s = flip_video
    items = list(iter_media(path, sample_rate=16000))
    frames = [x for x in items if isinstance(x, VideoFrame)]
    chunks = [x for x in items if isinstance(x, AudioChunk)]
    assert len(frames) == 60 and len(chunks) > 10
    # Interleaved, not one stream after the other: audio is still arriving before the last frame.
    first_frame_pos = next(i for i, x in enumerate(items) if isinstance(x, VideoFrame))
    last_audio_pos = max(i for i, x in enumerate(items) if isinstance(x, AudioChunk))
    assert last_audio_pos > first_frame_pos
    audio = np.concatenate([c.samples for c in chunks])
    assert np.allclose(np.diff([c.start_s for c in chunks]), [c.duration_s for c in chunks[:-1]])
    click = chunks[0].start_s + np.flatnonzero(np.abs(audio) > 0.3)[0] / 16000
    flip = next(f.time_s for f in frames if f.image[100:].mean() > 115)
    assert abs(click - flip) < 1.0 / FPS


@pytest.mark.parametrize("ext", [".wav", ".flac"])
@pytest.mark.parametrize("rate", [16000, 44100])
def test_wav_and_flac_round_trip(tmp_path, ext, rate):
    rng = np.random.default_rng(rate)
    samples = np.clip(rng.normal(0, 0.2, rate // 2), -1, 1).astype(np.float32)
    path = write_audio(tmp_path / f"x{ext}", samples, rate)
    info = probe(path)
    assert info.audio_sample_rate == rate and info.audio_channels == 1 and not info.has_video
    back = read_audio(path, sample_rate=rate)
    assert len(back) == len(samples)
    assert np.abs(back - samples).max() <= 2.0 / 32767  # PCM16 quantisation only


def _write_stereo_wav(path, left, right, rate):
    import av

    with av.open(str(path), "w") as container:
        stream = container.add_stream("pcm_s16le", rate=rate, layout="stereo")
        pcm = np.round(np.stack([left, right]).T * 32767).astype(np.int16).reshape(1, -1)
        frame = av.AudioFrame.from_ndarray(pcm, format="s16", layout="stereo")
        frame.sample_rate = rate
        for packet in stream.encode(frame):
            container.mux(packet)
        for packet in stream.encode(None):
            container.mux(packet)


def test_read_audio_averages_channels_and_resamples(tmp_path, tone_wav):
    t = np.arange(22050) / 22050.0
    tone = 0.9 * np.sin(2 * np.pi * 440 * t)
    _write_stereo_wav(tmp_path / "same.wav", tone, tone, 22050)
    _write_stereo_wav(tmp_path / "left.wav", tone, np.zeros_like(t), 22050)
    assert probe(tmp_path / "same.wav").audio_channels == 2
    same = read_audio(tmp_path / "same.wav", sample_rate=16000)
    left = read_audio(tmp_path / "left.wav", sample_rate=16000)
    assert len(same) == 16000  # 1 s at 22.05 kHz -> 16 kHz
    # A centred recording keeps its level (no +3 dB, no clipping); one silent channel halves it.
    assert np.abs(same[1000:15000]).max() == pytest.approx(0.9, abs=0.01)
    assert np.abs(left[1000:15000]).max() == pytest.approx(0.45, abs=0.01)
    spectrum = np.abs(np.fft.rfft(same))
    assert np.argmax(spectrum) * 16000 / len(same) == pytest.approx(440, abs=2)
    mixed = write_audio(tmp_path / "mix.flac", np.stack([tone, np.zeros_like(t)], axis=1), 22050)
    assert probe(mixed).audio_channels == 1  # written mono by design
    np.testing.assert_allclose(read_audio(mixed, 22050), tone / 2, atol=1e-3)


@pytest.mark.parametrize("ext", ["mkv", "ts", "mov"])
def test_other_containers_decode_on_one_clock(flip_video, tmp_path, ext):
    """Remuxed into containers with other time bases and start times, audio and video still agree."""
    import av

    path, flip_s = flip_video
    out = tmp_path / f"flip.{ext}"
    with av.open(str(path)) as src, av.open(str(out), "w") as dst:
        streams = {s.index: dst.add_stream_from_template(s) for s in src.streams}
        for packet in src.demux():
            if packet.dts is None:
                continue
            packet.stream = streams[packet.stream.index]
            dst.mux(packet)
    frames = list(iter_frames(out))
    assert len(frames) == 60 and probe(out).fps == pytest.approx(FPS)
    assert 0.0 <= frames[0].time_s < 1.0 / FPS  # relative to the container start, even for MPEG-TS
    flip = next(f.time_s for f in frames if f.image[100:].mean() > 115)
    audio = read_audio(out, 16000)
    assert abs(np.flatnonzero(np.abs(audio) > 0.3)[0] / 16000 - flip) < 1.0 / FPS


def test_missing_file(tmp_path):
    missing = tmp_path / "nope.mp4"
    for call in (probe, read_audio, lambda p: list(iter_frames(p))):
        with pytest.raises(MediaNotFoundError) as info:
            call(missing)
        assert isinstance(info.value, FileNotFoundError) and isinstance(info.value, MediaError)
        assert str(missing) in str(info.value) and "\n" not in str(info.value)


def test_text_file_is_not_media(tmp_path):
    path = tmp_path / "notes.mp4"
    path.write_text("these are not the frames you are looking for\n" * 20)
    with pytest.raises(NotMediaError, match="notes.mp4") as info:
        list(iter_frames(path))
    assert "\n" not in str(info.value)
    with pytest.raises(NotMediaError):
        probe(path)


def test_wav_has_no_video_stream(tone_wav):
    with pytest.raises(NoVideoStreamError, match="tone.wav") as info:
        next(iter_frames(tone_wav))
    assert "\n" not in str(info.value)


def test_silent_mp4_has_no_audio_stream(silent_video):
    assert not probe(silent_video).has_audio
    for call in (read_audio, lambda p: next(iter_audio(p))):
        with pytest.raises(NoAudioStreamError, match="silent.mp4") as info:
            call(silent_video)
        assert "\n" not in str(info.value)
    # iter_media accepts a video-only file.
    assert all(isinstance(x, VideoFrame) for x in iter_media(silent_video))


def test_mp4_cut_in_half_is_truncated(flip_video, tmp_path):
    data = flip_video[0].read_bytes()
    half = tmp_path / "half.mp4"
    half.write_bytes(data[: len(data) // 2])
    for call in (probe, read_audio, lambda p: list(iter_frames(p)), lambda p: list(iter_media(p))):
        with pytest.raises(TruncatedMediaError, match="half.mp4") as info:
            call(half)
        assert "\n" not in str(info.value)


def test_wav_cut_in_half_is_truncated(tone_wav, tmp_path):
    data = tone_wav.read_bytes()
    half = tmp_path / "half.wav"
    half.write_bytes(data[: len(data) // 2])
    with pytest.raises(TruncatedMediaError, match="half.wav"):
        read_audio(half)


def test_mp4_with_damaged_tail_stops_decoding_early(flip_video, tmp_path):
    """Sizes intact but the last half of the media data zeroed: the early end is reported, not hidden."""
    data = bytearray(flip_video[0].read_bytes())
    mdat = data.find(b"mdat")
    moov = data.find(b"moov")
    assert 0 < mdat < moov  # the writer puts the index last
    start = mdat + 4 + (moov - mdat) // 2
    data[start : moov - 4] = bytes(moov - 4 - start)
    damaged = tmp_path / "damaged.mp4"
    damaged.write_bytes(bytes(data))
    frames = []
    with pytest.raises(TruncatedMediaError):
        for frame in iter_frames(damaged):
            frames.append(frame)


def test_writer_rejects_bad_frames_and_odd_sizes(tmp_path):
    with pytest.raises(ValueError, match="even"):
        VideoWriter(tmp_path / "odd.mp4", 321, 180)
    with VideoWriter(tmp_path / "v.mp4", W, H) as writer:
        with pytest.raises(ValueError, match="frame must be"):
            writer.write_frame(np.zeros((H, W), np.uint8))
        with pytest.raises(ValueError, match="without sample_rate"):
            writer.write_audio(np.zeros(100, np.float32))
    with pytest.raises(ValueError, match=".wav or .flac"):
        write_audio(tmp_path / "x.mp3", np.zeros(10), 16000)
