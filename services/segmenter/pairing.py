"""Pair the sensor topics of one capture instant by header ``seq`` (small buffer).

The sensor publishes depth, body index, colour and bodies of one instant with the same ``seq``
and ``stamp_ns`` on four sockets. Each socket keeps its order, the four do not keep each other's,
so an instant is complete when all four have arrived. An instant still missing a topic is
dropped (reason ``incomplete``, counted) as soon as that topic has delivered a later ``seq``
(it can never come: per-topic order) or when more than ``max_pending`` instants wait.
A ``seq`` lower than one already seen on that topic means the source restarted (or a replay
looped): the buffer is cleared (reason ``restart``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import cv2
import numpy as np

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


@dataclass
class _Pending:
    fs: FrameSet
    have: set = field(default_factory=set)


class Pairer:
    def __init__(self, max_pending: int = 6, on_drop: Callable[[str, str], None] | None = None,
                 topics: tuple = TOPICS):
        self.max_pending = max_pending
        self.on_drop = on_drop or (lambda reason, detail: None)
        self.topics = topics
        self.pending: dict[int, _Pending] = {}
        self.last_seq: dict[str, int] = {}
        self.completed = 0
        self.dropped = 0

    def add_message(self, msg) -> list[FrameSet]:
        """Add a decoded bus message (bodycast.codec.Message)."""
        out = self.add(msg.topic, int(msg.header["seq"]), int(msg.header["stamp_ns"]), msg.fields,
                       msg.header.get("frame_id"))
        return out

    def add(self, topic: str, seq: int, stamp_ns: int, fields: dict, frame_id: str | None = None) -> list[FrameSet]:
        """Add one decoded message; returns the instants completed by it, in seq order."""
        if topic not in self.topics:
            return []
        last = self.last_seq.get(topic)
        if last is not None and seq <= last:
            if seq == last:
                self._drop_one("duplicate", f"{topic} seq {seq} twice")
                return []
            self._restart(f"{topic} seq {seq} after {last}")
        self.last_seq[topic] = seq
        p = self.pending.get(seq)
        if p is None:
            p = self.pending[seq] = _Pending(FrameSet(seq=seq, stamp_ns=stamp_ns))
        _put(p.fs, topic, fields)
        if topic == "sensor.depth" and frame_id:
            p.fs.frame_id = frame_id
        p.have.add(topic)
        out = []
        if len(p.have) == len(self.topics):
            del self.pending[seq]
            self.completed += 1
            out.append(p.fs)
        self._expire()
        return out

    def _drop_one(self, reason: str, detail: str) -> None:
        self.dropped += 1
        self.on_drop(reason, detail)

    def _restart(self, detail: str) -> None:
        for s in sorted(self.pending):
            self._drop_one("restart", detail)
        self.pending.clear()
        self.last_seq.clear()

    def _expire(self) -> None:
        for s in sorted(self.pending):
            p = self.pending[s]
            missing = [t for t in self.topics if t not in p.have]
            hopeless = all(self.last_seq.get(t, -1) > s for t in missing)
            if hopeless or len(self.pending) > self.max_pending:
                del self.pending[s]
                self._drop_one("incomplete", f"seq {s} missing {','.join(missing)}")
