"""VMC out: bodies from the bus -> one VMC bundle per frame (bodycast.vmc, bodycast.vmc_osc).

:class:`Sender` follows one body (VMC moves one avatar): the body it already follows while it is
seen, else the first one of a frame. It takes the rest skeleton's bone lengths from the body
model when ``skeleton="model"`` and one has arrived (net.scan or scan.body), the default body
until then.
"""
from __future__ import annotations

import logging
import socket
import time

import numpy as np

from bodycast import scancodec, skelcodec, vmc, vmc_osc
from bodycast.log import event
from bodycast.model import BodyModel
from bodycast.skeleton import N_JOINTS

log = logging.getLogger("vmc")

#: A followed body not seen for this long is let go (the next body seen is followed), seconds.
LOST_S = 1.0


def parse_target(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (``[v6]:PORT`` too) -> (host, port); ValueError naming what is wrong."""
    host, sep, port = text.strip().rpartition(":")
    host = host.strip("[]")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"{text!r}: expected HOST:PORT (a VMC receiver, commonly port 39539)")
    return host, int(port)


def udp_socket(host: str, port: int) -> tuple[socket.socket, tuple]:
    """A non-blocking UDP socket and the resolved address of ``host:port`` (OSError when the
    host does not resolve)."""
    fam, _, _, _, addr = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)[0]
    s = socket.socket(fam, socket.SOCK_DGRAM)
    s.setblocking(False)
    return s, addr


def body_ok(body: dict) -> bool:
    """A body's joints are usable: (25, 3), finite, within 1 km of the camera."""
    p = np.asarray(body.get("position_m", ()))
    return p.shape == (N_JOINTS, 3) and bool(np.isfinite(p).all()) and float(np.abs(p).max()) < 1000.0


def model_joints(m, drop) -> tuple[np.ndarray, int] | None:
    """A net.scan (decoded with bodycast.scancodec) or scan.body message -> ((25, 3) bind-pose
    joints, metres; scan id), or None (counted with ``drop(topic, reason, detail)``)."""
    try:
        model = (scancodec.decode(m["codec"], m["payload"], m["scan_id"]) if m.topic == "net.scan"
                 else BodyModel.from_msg(m.fields))
    except (scancodec.ScanCodecError, KeyError, ValueError, TypeError) as e:
        drop(m.topic, getattr(e, "reason", "bad_model"), str(e)[:200])
        return None
    j = np.asarray(model.joints_m, np.float64)
    if j.shape != (N_JOINTS, 3) or not np.isfinite(j).all():
        drop(m.topic, "bad_model", f"joints_m {j.shape}")
        return None
    return j, int(model.scan_id)


class ModelRest:
    """The rest skeleton both ends use: ``rest`` (bodycast.vmc), from the body model's bone lengths
    when ``skeleton`` is ``model``; ``rest_from`` says where it came from."""
    skeleton: str
    rest: object
    rest_from: str

    def set_model_joints(self, joints_m: np.ndarray, scan_id: int) -> bool:
        """Take the bone lengths of a body model's (25, 3) bind-pose joints (skeleton=model)."""
        if self.skeleton != "model":
            return False
        self.rest = vmc.rest_from_joints(joints_m)
        self.rest_from = f"scan {scan_id}"
        return True


class Sender(ModelRest):
    def __init__(self, drop, origin_m, positions: str = "rest", skeleton: str = "model"):
        """drop(topic, reason, detail): counts a refused input; origin_m: camera-space Unity origin
        (bodycast.vmc); positions: rest | measured; skeleton: model | default (where the rest
        skeleton's bone lengths come from)."""
        self._drop = drop
        self.decoder = skelcodec.Decoder()
        self.origin_m = origin_m
        self.positions = positions
        self.skeleton = skeleton
        self.rest = vmc.DEFAULT_REST
        self.rest_from = "default"
        self.following: int | None = None  # tracking id of the body sent
        self.following_number: int | None = None  # its body number (net.skeleton gone frames name that)
        self.last_seen = 0.0
        self.t0 = time.monotonic()
        self.frames = 0
        self.idle = 0


    def on_message(self, m, now: float) -> bytes | None:
        """One bus message (net.skeleton, net.scan, sensor.bodies, scan.body) -> the datagram to
        send now, or None."""
        if m.topic in ("net.scan", "scan.body"):
            got = model_joints(m, self._drop)
            if got is not None and self.set_model_joints(*got):
                event(log, logging.INFO, "rest skeleton from the body model", scan_id=got[1])
            return None
        if m.topic == "net.skeleton":
            try:
                d = self.decoder.decode(m["payload"])
            except skelcodec.CorruptFrame as e:
                self._drop(m.topic, e.reason, e.detail)
                return None
            if d is None:
                return None
            if d.get("gone"):  # the followed body left: tell the receiver tracking is lost
                return self.datagram(None) if self.gone(d.get("body_number")) else None
            bodies = [d]
        else:
            bodies = m["bodies"]
        good = [b for b in bodies if body_ok(b)]
        if len(good) < len(bodies):
            self._drop(m.topic, "bad_joints", f"{len(bodies) - len(good)} of {len(bodies)} bodies")
        body = self.choose(good, now, complete=m.topic == "sensor.bodies")
        if body is None and good and self.following is not None:
            return None  # another body's frame: the followed one comes in its own
        return self.datagram(body)

    def choose(self, bodies: list[dict], now: float, complete: bool = False) -> dict | None:
        """The body to send among one frame's, or None (the followed body is elsewhere or none).
        ``complete``: ``bodies`` is every body tracked at that instant (sensor.bodies), so the
        followed one is gone when missing; net.skeleton carries one body per message."""
        ids = [b.get("tracking_id") for b in bodies]
        if self.following is not None and (now - self.last_seen > LOST_S or (complete and self.following not in ids)):
            self.following = None
        for b in bodies:
            if b.get("tracking_id") == self.following:
                break
        else:
            if self.following is not None or not bodies:
                return None
            b = bodies[0]
            self.following, self.following_number = b.get("tracking_id"), b.get("body_number")
        self.last_seen = now
        return b

    def gone(self, body_number) -> bool:
        """The body in slot ``body_number`` left (a net.skeleton ``gone`` frame): True when it was
        the one followed."""
        if self.following is not None and body_number == self.following_number:
            self.following = None
            return True
        return False

    def datagram(self, body: dict | None) -> bytes | None:
        """One frame's bundle: the body's bones, or OK/T only (tracking 0) without a body; None
        for a body without bone frames (counted)."""
        t = time.monotonic() - self.t0
        if body is None:
            self.idle += 1
            return vmc_osc.status_bundle(t)
        try:
            pose = vmc.kinect_to_vmc(body["position_m"], self.rest, self.origin_m, body.get("orientation_xyzw"),
                                     bool(body.get("has_orientation")), self.positions)
        except ValueError as e:  # coincident joints: nothing to send for this frame
            self._drop("vmc.out", "bad_joints", str(e))
            return None
        self.frames += 1
        return vmc_osc.bundle(pose, t, tracking=True)

    def status(self) -> dict:
        return {"vmc_frames_sent": self.frames, "vmc_idle_frames": self.idle, "following": self.following,
                "rest_skeleton": self.rest_from}
