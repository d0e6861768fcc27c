"""Frame sampling from a video file (Stage-1 input), on a small video the test writes."""

from __future__ import annotations

import io
from pathlib import Path

import av
import numpy as np
import pytest
from PIL import Image

from video2stl.spec.video import (
    FrameSampling,
    file_sha256,
    frame_indices,
    probe,
    sample_frames,
)

WIDTH, HEIGHT, FRAMES, FPS = 96, 64, 30, 10


def _colour(index: int) -> tuple[int, int, int]:
    return (index * 8, 255 - index * 8, 100)


@pytest.fixture(scope="module")
def video(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("video") / "ramp.mp4"
    frames = []
    for index in range(FRAMES):
        frame = np.empty((HEIGHT, WIDTH, 3), dtype=np.uint8)
        frame[:] = _colour(index)
        frames.append(frame)
    write_video(path, frames, FPS)
    return path


def write_video(path: Path, frames: list[np.ndarray], fps: int) -> None:
    """Encode RGB frames as an H.264 MP4 with PyAV."""
    with av.open(str(path), "w") as container:
        stream = container.add_stream("libx264", rate=fps)
        stream.height, stream.width = frames[0].shape[:2]
        stream.pix_fmt = "yuv420p"
        for frame in frames:
            for packet in stream.encode(av.VideoFrame.from_ndarray(frame, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)


def test_probe(video: Path) -> None:
    info = probe(video)
    assert (info.frame_count, info.fps, info.width, info.height) == (FRAMES, FPS, WIDTH, HEIGHT)


def test_uniform_sampling_picks_spread_frames_downscaled(video: Path) -> None:
    frames = sample_frames(video, FrameSampling(num_frames=4, max_side=48))
    assert [f.index for f in frames] == [0, 10, 19, 29]
    assert [f.time_s for f in frames] == pytest.approx([0.0, 1.0, 1.9, 2.9])
    for frame in frames:
        assert (frame.width, frame.height) == (48, 32)
        assert frame.mime == "image/jpeg"
        assert frame.data_url().startswith("data:image/jpeg;base64,")
        image = Image.open(io.BytesIO(frame.data)).convert("RGB")
        assert image.size == (48, 32)
        pixel = np.array(image.getpixel((24, 16)), dtype=float)
        assert np.abs(pixel - np.array(_colour(frame.index))).max() < 12


def test_rate_sampling_and_png(video: Path) -> None:
    frames = sample_frames(video, FrameSampling(num_frames=None, fps=2.0, image_format="png"))
    assert [f.index for f in frames] == [0, 5, 10, 15, 20, 25]
    assert all(f.mime == "image/png" and (f.width, f.height) == (WIDTH, HEIGHT) for f in frames)


def test_more_frames_than_the_video_has(video: Path) -> None:
    info = probe(video)
    assert frame_indices(info, FrameSampling(num_frames=100)) == list(range(FRAMES))
    assert frame_indices(info, FrameSampling(num_frames=1)) == [0]


def test_hash_changes_with_content(video: Path, tmp_path: Path) -> None:
    copy = tmp_path / "copy.mp4"
    copy.write_bytes(video.read_bytes())
    assert file_sha256(copy) == file_sha256(video)
    copy.write_bytes(video.read_bytes() + b"\0")
    assert file_sha256(copy) != file_sha256(video)


def test_bad_inputs(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="missing.mp4"):
        sample_frames(tmp_path / "missing.mp4", FrameSampling())
    text = tmp_path / "notes.mp4"
    text.write_text("not a video")
    with pytest.raises(ValueError, match="cannot decode video"):
        sample_frames(text, FrameSampling())
    with pytest.raises(ValueError, match="exactly one of num_frames and fps"):
        FrameSampling(num_frames=4, fps=2.0)
    with pytest.raises(ValueError, match="num_frames must be at least 1"):
        FrameSampling(num_frames=0)
    with pytest.raises(ValueError, match="max_side"):
        FrameSampling(max_side=4)
