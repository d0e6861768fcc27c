"""Frame sampling of the source video for the Stage-1 request (paper Sec. 4.1, Algorithm 1 line 1).

Frames are decoded with PyAV (FFmpeg's libraries), chosen uniformly (``num_frames`` spread
evenly over the video, first and last included) or at a fixed rate (``fps``), shrunk so the
longer side is at most ``max_side`` pixels, and encoded as JPEG or PNG with Pillow for an
OpenAI-style ``image_url`` data URL. The frame count is taken by demuxing the video stream
(one packet per frame), so uniform sampling needs no guess from the container's metadata.
"""

from __future__ import annotations

import base64
import hashlib
import io
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from PIL import Image


@dataclass(frozen=True)
class FrameSampling:
    """How to pick and encode frames: exactly one of ``num_frames`` and ``fps`` is set."""

    num_frames: int | None = 16
    fps: float | None = None
    max_side: int = 512
    image_format: Literal["jpeg", "png"] = "jpeg"
    jpeg_quality: int = 85

    def __post_init__(self) -> None:
        if (self.num_frames is None) == (self.fps is None):
            raise ValueError("frame sampling needs exactly one of num_frames and fps")
        if self.num_frames is not None and self.num_frames < 1:
            raise ValueError(f"num_frames must be at least 1, got {self.num_frames}")
        if self.fps is not None and not self.fps > 0:
            raise ValueError(f"fps must be positive, got {self.fps}")
        if self.max_side < 16:
            raise ValueError(f"max_side must be at least 16 pixels, got {self.max_side}")
        if not 1 <= self.jpeg_quality <= 95:
            raise ValueError(f"jpeg_quality must lie in 1..95, got {self.jpeg_quality}")


@dataclass(frozen=True)
class Frame:
    """One sampled frame: its index and time in the video and the encoded image."""

    index: int
    time_s: float
    width: int
    height: int
    mime: str
    data: bytes

    def data_url(self) -> str:
        return f"data:{self.mime};base64,{base64.b64encode(self.data).decode('ascii')}"


@dataclass(frozen=True)
class VideoInfo:
    frame_count: int
    fps: float
    width: int
    height: int


def file_sha256(path: str | os.PathLike[str]) -> str:
    """SHA-256 of a file's bytes, read in chunks (the video part of the cache key)."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def _existing(path: str | os.PathLike[str]) -> Path:
    source = Path(path)
    if not source.is_file():
        raise FileNotFoundError(f"video file {source} does not exist")
    return source


def probe(path: str | os.PathLike[str]) -> VideoInfo:
    """Frame count (by demuxing), frame rate and size of a video's first video stream."""
    import av  # decoding only: the rest of the package imports without PyAV

    source = _existing(path)
    try:
        with av.open(str(source)) as container:
            if not container.streams.video:
                raise ValueError(f"{source} has no video stream")
            stream = container.streams.video[0]
            rate = stream.average_rate or stream.guessed_rate
            width, height = stream.codec_context.width, stream.codec_context.height
            frames = sum(1 for packet in container.demux(stream) if packet.size)
    except av.FFmpegError as error:
        raise ValueError(f"cannot decode video {source}: {error}") from error
    fps = float(rate) if rate else 0.0
    if frames < 1 or not fps > 0:
        raise ValueError(f"video {source} has no decodable frames (count {frames}, fps {fps})")
    return VideoInfo(frames, fps, int(width), int(height))


def frame_indices(info: VideoInfo, sampling: FrameSampling) -> list[int]:
    """The frame indices ``sampling`` picks from a video described by ``info``."""
    last = info.frame_count - 1
    if sampling.num_frames is not None:
        count = min(sampling.num_frames, info.frame_count)
        if count == 1:
            return [0]
        return sorted({round(k * last / (count - 1)) for k in range(count)})
    assert sampling.fps is not None
    step = info.fps / sampling.fps
    indices = set()
    k = 0
    while round(k * step) <= last:
        indices.add(round(k * step))
        k += 1
    return sorted(indices)


def _encode(image: Image.Image, sampling: FrameSampling) -> tuple[str, bytes]:
    buffer = io.BytesIO()
    if sampling.image_format == "png":
        image.save(buffer, format="PNG")
        return "image/png", buffer.getvalue()
    image.save(buffer, format="JPEG", quality=sampling.jpeg_quality)
    return "image/jpeg", buffer.getvalue()


def sample_frames(path: str | os.PathLike[str], sampling: FrameSampling) -> list[Frame]:
    """Decode the video once and return the sampled, downscaled, encoded frames in time order."""
    import av

    source = _existing(path)
    info = probe(source)
    wanted = frame_indices(info, sampling)
    chosen = set(wanted)
    frames: list[Frame] = []
    try:
        with av.open(str(source)) as container:
            stream = container.streams.video[0]
            stream.thread_type = "AUTO"
            for index, decoded in enumerate(container.decode(stream)):
                if index > wanted[-1]:
                    break
                if index not in chosen:
                    continue
                image = Image.fromarray(decoded.to_ndarray(format="rgb24"))
                image.thumbnail((sampling.max_side, sampling.max_side))
                mime, data = _encode(image, sampling)
                frames.append(Frame(index, index / info.fps, image.width, image.height, mime, data))
    except av.FFmpegError as error:
        raise ValueError(f"cannot decode video {source}: {error}") from error
    if len(frames) != len(wanted):
        raise ValueError(
            f"video {source}: decoded {len(frames)} of the {len(wanted)} sampled frames "
            f"(indices {wanted})"
        )
    return frames
