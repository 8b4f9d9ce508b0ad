"""The segmenter's four sensor topics of one capture instant, paired by header ``seq``
(:class:`bodycast.pairing.SeqPairer`: its docstring gives the rule and the drop reasons), as a
:class:`FrameSet`.

The sensor publishes depth, body index, colour and bodies of one instant with the same ``seq``
and ``stamp_ns`` on four sockets; an instant is complete when all four have arrived.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import cv2
import numpy as np

from bodycast.pairing import Instant, SeqPairer

TOPICS = ("sensor.depth", "sensor.body_index", "sensor.color", "sensor.bodies")


@dataclass
class FrameSet:
    """One capture instant (the same attributes as services.sensor.frame.SensorFrame, plus the
    colour as received). Arrays are read-only views of the received frames."""
    seq: int
    stamp_ns: int
    bodies: list[dict] | None = None
    color_bgr: np.ndarray | None = None  # (H, W, 3) uint8
    depth_mm: np.ndarray | None = None  # (H, W) uint16
    body_index: np.ndarray | None = None  # (H, W) uint8
    color_jpeg: bytes | None = None  # when the colour came as JPEG (decoded on demand)
    truth: dict | None = None
    frame_id: str = "kinect_camera"  # the depth message's header frame_id

    def color(self, reduce: int = 1) -> np.ndarray | None:
        """(H, W, 3) uint8 BGR colour, decoding the JPEG once if needed (``reduce`` 2, 4 or 8:
        at 1/reduce of the size, by libjpeg's DCT scaling, several times faster; raw colour is
        returned as it is); None when undecodable."""
        if self.color_bgr is None and self.color_jpeg is not None:
            flag = {2: cv2.IMREAD_REDUCED_COLOR_2, 4: cv2.IMREAD_REDUCED_COLOR_4,
                    8: cv2.IMREAD_REDUCED_COLOR_8}.get(int(reduce), cv2.IMREAD_COLOR)
            img = cv2.imdecode(np.frombuffer(self.color_jpeg, np.uint8), flag)
            self.color_bgr = img
            self.color_jpeg = None
        return self.color_bgr


def _put(fs: FrameSet, topic: str, f: dict) -> None:
    if topic == "sensor.depth":
        fs.depth_mm = f["depth_mm"]
    elif topic == "sensor.body_index":
        fs.body_index = f["body_index"]
    elif topic == "sensor.bodies":
        fs.bodies = list(f["bodies"])
    elif topic == "sensor.color":
        if f["encoding"] == "jpeg":
            fs.color_jpeg = bytes(f["jpeg"])
        else:
            fs.color_bgr = f["bgr8"]


def frame_set(inst: Instant) -> FrameSet:
    """A completed instant's parts ({topic: (fields, frame_id)}) -> FrameSet."""
    fs = FrameSet(seq=inst.seq, stamp_ns=inst.stamp_ns)
    for topic, (fields, frame_id) in inst.parts.items():
        _put(fs, topic, fields)
        if topic == "sensor.depth" and frame_id:
            fs.frame_id = frame_id
    return fs


class Pairer:
    """The sensor topics paired by seq (``by_seq``: :class:`bodycast.pairing.SeqPairer`, its
    counters and waiting instants), giving FrameSets."""

    def __init__(self, max_pending: int = 6, on_drop: Callable[[str, str], None] | None = None,
                 topics: tuple = TOPICS):
        self.by_seq = SeqPairer(topics, max_pending, on_drop)

    def add_message(self, msg) -> list[FrameSet]:
        """Add a decoded bus message (bodycast.codec.Message)."""
        return self.add(msg.topic, int(msg.header["seq"]), int(msg.header["stamp_ns"]), msg.fields,
                        msg.header.get("frame_id"))

    def add(self, topic: str, seq: int, stamp_ns: int, fields: dict, frame_id: str | None = None) -> list[FrameSet]:
        """Add one decoded message's fields; returns the instants completed by it, in seq order."""
        return [frame_set(i) for i in self.by_seq.add(topic, seq, stamp_ns, (fields, frame_id))]
