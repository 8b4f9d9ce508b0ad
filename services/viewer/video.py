"""Headless output: frames -> MP4 (H.264 through PyAV's libx264, mpeg4 when the wheel lacks it)
or animated GIF (PyAV's gif encoder), and single PNG screenshots."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def _codec_available(name: str) -> bool:
    import av
    return name in av.codecs_available


class VideoWriter:
    """``VideoWriter(path, fps, (w, h))``; ``write(rgb (h, w, 3) uint8)``; ``close()``.
    The suffix picks the format: .mp4 / .mkv / .mov (H.264, yuv420p: w and h are rounded down to
    even numbers) or .gif."""

    def __init__(self, path, fps: float = 30.0, size=(1280, 720), crf: int = 21):
        import av
        self.path = Path(path)
        self.fps = fps
        self.gif = self.path.suffix.lower() == ".gif"
        w, h = int(size[0]), int(size[1])
        if not self.gif:
            w, h = w - w % 2, h - h % 2
        self.size = (w, h)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.container = av.open(str(self.path), mode="w")
        rate = int(round(fps))
        if self.gif:
            self.stream = self.container.add_stream("gif", rate=rate)
            self.stream.pix_fmt = "rgb8"
        else:
            codec = "libx264" if _codec_available("libx264") else "mpeg4"
            self.stream = self.container.add_stream(codec, rate=rate)
            self.stream.pix_fmt = "yuv420p"
            if codec == "libx264":
                self.stream.options = {"crf": str(crf), "preset": "veryfast"}
            else:
                self.stream.bit_rate = 4_000_000
            self.codec = codec
        self.stream.width, self.stream.height = w, h
        self.frames = 0

    def write(self, rgb: np.ndarray) -> None:
        import av
        w, h = self.size
        img = np.ascontiguousarray(np.asarray(rgb, np.uint8)[:h, :w, :3])
        frame = av.VideoFrame.from_ndarray(img, format="rgb24")
        for pkt in self.stream.encode(frame):
            self.container.mux(pkt)
        self.frames += 1

    def close(self) -> None:
        for pkt in self.stream.encode():
            self.container.mux(pkt)
        self.container.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def save_png(path, rgb: np.ndarray) -> None:
    import cv2
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), np.ascontiguousarray(np.asarray(rgb)[..., ::-1])):
        raise OSError(f"could not write {path}")


def read_video(path) -> tuple[int, np.ndarray | None, float]:
    """(frame count, one middle frame (h, w, 3) uint8 RGB, fps) of a video file (checks, tests)."""
    import av
    frames = []
    with av.open(str(path)) as c:
        s = c.streams.video[0]
        fps = float(s.average_rate or s.base_rate or 0)
        for f in c.decode(video=0):
            frames.append(f)
    mid = frames[len(frames) // 2].to_ndarray(format="rgb24") if frames else None
    return len(frames), mid, fps
