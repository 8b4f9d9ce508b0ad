"""VMC in: a VMC performer's datagrams -> sensor.bodies bodies (bodycast.vmc, bodycast.vmc_osc).

:class:`Receiver` reads every datagram into a :class:`bodycast.vmc_osc.Reader` and says when a
frame is complete: at ``/VMC/Ext/T``, or ``1 / rate_hz`` after the first bone of a frame from a
performer that never sends it. The body's joints come from forward kinematics on the rest skeleton
(bone lengths of the latched body model with ``skeleton="model"`` once it has arrived, the default
body until then; the performer's own bone positions with ``skeleton="performer"``).
"""
from __future__ import annotations

import logging
import socket
import time

import numpy as np

from bodycast import vmc, vmc_osc
from bodycast.log import event
from bodycast.skeleton import N_JOINTS, TRACKED

from .send import ModelRest, model_joints

log = logging.getLogger("vmc")

#: Datagrams read per wake-up at most (the loop gets back to the bus in between).
BATCH = 256


def udp_listener(bind: str, port: int) -> socket.socket:
    """A non-blocking UDP socket bound on ``bind:port`` (OSError when taken)."""
    fam = socket.AF_INET6 if ":" in bind else socket.AF_INET
    s = socket.socket(fam, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    s.bind((bind, port))
    s.setblocking(False)
    return s


class Receiver(ModelRest):
    def __init__(self, drop, origin_m, skeleton: str = "model", rate_hz: float = 30.0, lost_s: float = 1.0,
                 orientations: bool = True):
        """drop(topic, reason, detail): counts a refusal (topic ``vmc.in`` for VMC input); origin_m: camera-space Unity origin;
        skeleton: model | default | performer; lost_s: silence after which the performer is a new
        person (new tracking id); orientations: publish Kinect-convention orientations from the
        performer's rotations (bodycast.vmc.kinect_orientations), else positions only."""
        self.orientations = orientations
        self._drop = drop
        self.reader = vmc_osc.Reader(lambda reason, detail: drop("vmc.in", reason, detail))
        self.origin_m = origin_m
        self.skeleton = skeleton
        self.period_s = 1.0 / rate_hz
        self.lost_s = lost_s
        self.rest = vmc.DEFAULT_REST
        self.rest_from = "default"
        self.tracking_id = 0
        self.last_rx = -1e9
        self.pending_since: float | None = None
        self.published = 0

    def on_model(self, m) -> None:
        """A scan.body message: its bind-pose joints become the rest skeleton (skeleton=model)."""
        got = model_joints(m, self._drop)
        if got is not None and self.set_model_joints(*got):
            event(log, logging.INFO, "rest skeleton from the body model", scan_id=got[1])

    def read(self, sock: socket.socket, now: float) -> None:
        """Every datagram waiting on ``sock`` (up to :data:`BATCH`)."""
        for _ in range(BATCH):
            try:
                dgram = sock.recv(65536)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # an ICMP error queued on the socket: nothing to read
                break
            if now - self.last_rx > self.lost_s:
                self.tracking_id += 1
            self.last_rx = now
            self.reader.feed(dgram)
        if self.reader.pending and self.pending_since is None:
            self.pending_since = now

    def due(self, now: float) -> bool:
        """A frame is complete: publish :meth:`body` now."""
        r = self.reader
        return r.pending and (r.frame_ended or (self.pending_since is not None and now - self.pending_since >= self.period_s))

    def body(self) -> dict | None:
        """The current pose as one sensor.bodies body (schemas/body.json), or None when the
        result is not finite (a pose a broken performer made; counted by the caller)."""
        pose = self.reader.take()
        self.pending_since = None
        P, W = vmc.vmc_to_kinect(pose, self.rest, self.origin_m, use_positions=self.skeleton == "performer")
        if not np.isfinite(P).all() or np.abs(P).max() > 1e4:
            self._drop("vmc.in", "bad_pose", "joints not finite or beyond 10 km")
            return None
        self.published += 1
        O = vmc.kinect_orientations(P, W, self.rest) if self.orientations else np.zeros((N_JOINTS, 4), np.float32)
        return {"tracking_id": self.tracking_id, "body_number": 0, "position_m": P.astype(np.float32),
                "orientation_xyzw": O, "tracking_state": np.full(N_JOINTS, TRACKED, np.uint8),
                "has_orientation": self.orientations}

    def idle_for(self, now: float) -> float:
        return now - self.last_rx

    def status(self) -> dict:
        r = self.reader
        return {"vmc_datagrams": r.datagrams, "vmc_messages": r.messages, "vmc_ignored_messages": r.ignored,
                "bodies_published": self.published, "tracking_id": self.tracking_id, "rest_skeleton": self.rest_from,
                "performer_idle_s": round(time.monotonic() - self.last_rx, 3) if self.published else None}
