"""One skeleton frame as it travels through the viewer: intake -> jitter buffer -> the shown pose
(scene, web page, frame log), with the times each stage adds declared here instead of keys a dict
gains on the way; and :class:`Pose`, the one place a frame's bone matrices are worked out."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(eq=False)  # compared by identity: "is this the frame shown last?"
class SkeletonFrame:
    body_id: int
    position_m: np.ndarray  # (25, 3) float32, metres, the sensor's camera space
    stamp_ns: int  # capture stamp, the sensor's clock (wall clock), ns
    seq: int = 0  # the body's frame count (16 bits from the skeleton codec; the bus header's seq locally)
    orientation_xyzw: np.ndarray | None = None  # (25, 4) float32 Kinect joint orientations, or None
    has_orientation: bool = False
    tracking_id: int = 0
    tracking_state: np.ndarray | None = None  # (25,) uint8
    # set by the intake when it reaches the viewer
    arrival_s: float | None = None  # the loop read it (monotonic s); the web page's latency starts here
    arrival_exact: bool = True  # read as it arrived, not after waiting unread through a render
    recv_wall_ns: int | None = None  # the bus's receive stamp (wall clock, ns)
    # set when the jitter buffer hands it out
    applied_s: float | None = None  # out of the jitter buffer (monotonic s)
    buffer_delay_ms: float | None = None  # the playout delay it was due by, ms

    @classmethod
    def from_decoded(cls, d: dict) -> "SkeletonFrame":
        """A frame of :meth:`bodycast.skelcodec.Decoder.decode` (not a ``gone`` one)."""
        return cls(body_id=int(d["body_id"]), position_m=np.asarray(d["position_m"], np.float32),
                   stamp_ns=int(d["stamp_ns"]), seq=int(d.get("seq", 0)),
                   orientation_xyzw=_or_none(d.get("orientation_xyzw"), (25, 4)),
                   has_orientation=bool(d.get("has_orientation")), tracking_id=int(d.get("tracking_id", 0)),
                   tracking_state=d.get("tracking_state"))

    @classmethod
    def from_body(cls, b: dict, stamp_ns: int, seq: int) -> "SkeletonFrame":
        """One body of a ``sensor.bodies`` message (the schema's field names) with the message's
        header stamp and seq."""
        return cls(body_id=int(b["body_number"]), position_m=np.asarray(b["position_m"], np.float32),
                   stamp_ns=int(stamp_ns), seq=int(seq), orientation_xyzw=_or_none(b.get("orientation_xyzw"), (25, 4)),
                   has_orientation=bool(b.get("has_orientation")), tracking_id=int(b.get("tracking_id", 0)),
                   tracking_state=b.get("tracking_state"))


def _or_none(a, shape):
    return None if a is None else np.asarray(a, np.float32).reshape(shape)


@dataclass(eq=False)
class Pose:
    """The shown frame's bone matrices, worked out once per applied frame for every model on
    screen (:meth:`services.viewer.animate.Skinner.bones` / ``matrices_from``): the scene skins
    with ``skin[scan_id]``, the web page sends ``bones[scan_id]``'s rotations. ``frame`` None: the
    bind pose."""
    frame: SkeletonFrame | None
    bones: dict = field(default_factory=dict)  # scan_id -> (25, 3, 3) float64 bone rotations (camera space)
    skin: dict = field(default_factory=dict)  # scan_id -> (25, 4, 4) float64 skinning transforms
