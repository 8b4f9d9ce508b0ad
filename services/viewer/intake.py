"""The viewer's intake: bus messages in, body models and skeleton frames out (socket-free).

Inputs (by topic):

* ``net.scan``      net_scan -> ``bodycast.scancodec.decode`` -> BodyModel (the streamer's output)
* ``net.skeleton``  net_skeleton -> ``bodycast.skelcodec.Decoder`` -> :class:`SkeletonFrame`
* ``scan.body``     body_model -> BodyModel.from_msg (local input: the rigger's output, uncompressed)
* ``sensor.bodies`` bodies -> the tracked body (local input: straight from the sensor)
* ``scan.view``     scan_view -> the live raw mesh (compare mode)

A model goes to ``on_model(model, now, nbytes)`` (the viewer swaps it in); a usable frame of the
followed body goes into the jitter buffer. The intake follows one body: the first it sees, until
that body is gone (``gone`` frame or ``pause_after_s`` without frames while another body
streams). It counts frames lost (:meth:`Intake.count_lost`, by the rule of
:mod:`bodycast.freshness`) and asks for a keyframe after a gap. Anything that cannot be decoded is
counted in ``ViewerState.bad_counts`` by (topic, reason) and skipped: :meth:`Intake.handle` never
raises on bad content.
"""
from __future__ import annotations

import logging
import time

import numpy as np

from bodycast import freshness, skelcodec
from bodycast.errors import ReasonError
from bodycast.model import BodyModel

from .frame import SkeletonFrame

log = logging.getLogger("bodycast.viewer")

NET_TOPICS = ("net.scan", "net.skeleton")
LOCAL_TOPICS = ("scan.body", "sensor.bodies")
KEYFRAME_ASK_S = 0.5  # s between keyframe requests while the decoder waits for one
SEQ_MOD = 0x10000  # the frame count the intake sees: 16 bits (skelcodec), the bus header's seq locally
MAX_LOSS_GAP = 10_000  # a jump further ahead is a new count, not that many frames lost


class BadInput(ReasonError):
    """Input the viewer cannot use; ``reason`` names the counter."""


class Intake:
    """Messages -> models (``on_model``) and frames (``jitter``). ``state``: the ViewerState (bad
    counts, arrivals); ``hud``: the HudStats (bytes, network latency, frames lost);
    ``request_keyframe()``: asks the streamer for a keyframe (None: never asked); ``on_raw_view(view)``:
    a scan.view message's view (compare mode)."""

    def __init__(self, state, hud, jitter, on_model, request_keyframe=None, on_raw_view=None):
        self.state = state
        self.hud = hud
        self.jitter = jitter
        self.on_model = on_model
        self.request_keyframe = request_keyframe
        self.on_raw_view = on_raw_view
        self.decoder = skelcodec.Decoder()
        self.body_id = None  # the body followed
        self._body_seen: dict = {}  # body_id -> when its last frame came (monotonic s)
        self._newest: dict = {}  # body_id -> (seq, stamp_ns) of the newest frame seen
        self.keyframe_requests = 0
        self._keyframe_asked = -1e9
        self._waited_s = 0.0

    def handle(self, msg, now: float | None = None, waited_s: float = 0.0) -> None:
        """One bus Message (fields, header, nbytes, recv_wall_ns), read at ``now``; ``waited_s``: it
        may have arrived this long before (it was waiting when the loop came back from a render)."""
        now = time.monotonic() if now is None else now
        self._waited_s = waited_s
        try:
            fn = {"net.scan": self._net_scan, "scan.body": self._scan_body, "net.skeleton": self._net_skeleton,
                  "sensor.bodies": self._sensor_bodies, "scan.view": self._scan_view}.get(msg.topic)
            if fn is None:
                self.state.bad(msg.topic, "unexpected_topic")
                return
            fn(msg, now)
        except Exception as e:  # bad input: counted, logged, skipped
            reason = getattr(e, "reason", None) or type(e).__name__
            self.state.bad(msg.topic, reason)
            log.warning("skipped a %s message: %s: %s", msg.topic, reason, str(e)[:200])

    # -- models
    def _net_scan(self, msg, now):
        from bodycast import scancodec
        f = msg.fields
        model = scancodec.decode(f["codec"], bytes(f["payload"]), int(f["scan_id"]))
        check_model(model)
        self.on_model(model, now, msg.nbytes)

    def _scan_body(self, msg, now):
        model = BodyModel.from_msg(msg.fields)
        check_model(model)
        self.on_model(model, now, msg.nbytes)

    def _scan_view(self, msg, now):
        if self.on_raw_view is not None:
            self.on_raw_view(msg.fields["view"])

    # -- skeleton frames
    def _net_skeleton(self, msg, now):
        try:
            d = self.decoder.decode(bytes(msg.fields["payload"]))
        finally:
            self.hud.on_skeleton(msg.nbytes, _latency_ms(msg), now, self._read_promptly())
        if d is None:  # a delta frame after a gap: waits for the next keyframe (counted by seq below)
            self._ask_keyframe(now)
            return
        if d.get("gone"):
            if d["body_id"] == self.body_id:
                self.body_id = None
            return
        self._offer(SkeletonFrame.from_decoded(d), now, msg.recv_wall_ns)

    def _sensor_bodies(self, msg, now):
        self.hud.on_skeleton(msg.nbytes, _latency_ms(msg), now, self._read_promptly())
        for b in msg.fields["bodies"]:
            self._offer(SkeletonFrame.from_body(b, msg.header["stamp_ns"], msg.header["seq"]), now, msg.recv_wall_ns)

    def _read_promptly(self) -> bool:
        """The message being handled was read as it arrived (within the jitter buffer's
        ``exact_ms``), not after waiting unread through a render."""
        return self._waited_s * 1e9 <= self.jitter.exact_ns

    def _ask_keyframe(self, now: float) -> None:
        """After a gap, ask for a keyframe at once instead of waiting up to a keyframe interval; at
        most every KEYFRAME_ASK_S (monotonic s), since every delta until it comes lands here."""
        if self.request_keyframe is not None and now - self._keyframe_asked >= KEYFRAME_ASK_S:
            self._keyframe_asked = now
            self.keyframe_requests += 1
            self.request_keyframe()

    def count_lost(self, body_id, seq: int, stamp_ns: int) -> bool:
        """Frames lost = gaps in the followed body's frame numbers (16-bit wrap) + late drops, by
        :func:`bodycast.freshness.judge`. True for a ``REPEAT`` (behind the newest frame seen and
        stamped no later: it came after a later one, the two TCP paths can reorder, and was counted
        lost in that gap already; the newest never moves back, so it is never counted twice). A
        ``RESTART`` (behind, but stamped later: the sender counts from the start again) starts a
        new count, and so does a jump of MAX_LOSS_GAP or more."""
        last = self._newest.get(body_id)
        v = freshness.judge(seq, stamp_ns, *(last or (None, None)), modulus=SEQ_MOD)
        if v.kind == freshness.REPEAT:
            return True
        if v.kind == freshness.NEW and v.gap < MAX_LOSS_GAP:
            self.hud.lost += v.gap
        self._newest[body_id] = (seq, stamp_ns)
        return False

    def _offer(self, frame: SkeletonFrame, now: float, recv_wall_ns=None) -> None:
        body_id = frame.body_id
        self._body_seen[body_id] = now
        if self.body_id is not None and self.body_id != body_id:
            last = self._body_seen.get(self.body_id, -1e9)
            if now - last <= self.state.pause_after_s:
                return  # following another body
            self.jitter.reset()
        self.body_id = body_id
        pos = frame.position_m
        if pos.shape != (25, 3) or not np.all(np.isfinite(pos)):
            raise BadInput("bad_skeleton", "not 25 finite joints")
        if np.ptp(pos, axis=0).max() < 0.05:
            raise BadInput("degenerate_skeleton", "all joints within 5 cm")
        counted = self.count_lost(body_id, frame.seq, frame.stamp_ns)
        frame.arrival_s = now
        frame.arrival_exact = self._read_promptly()
        frame.recv_wall_ns = recv_wall_ns
        self.state.on_arrival(now)  # the stream's clock, apart from when the renderer applies it
        if self.jitter.push(frame.stamp_ns, frame, int(now * 1e9), int(self._waited_s * 1e9)):
            if counted:  # it arrived after all, in time to be shown
                self.hud.lost -= 1
        elif not counted:
            self.hud.lost += 1


def _latency_ms(msg) -> float | None:
    try:
        return (int(msg.recv_wall_ns) - int(msg.header["stamp_ns"])) / 1e6 if msg.recv_wall_ns else None
    except (KeyError, TypeError, ValueError):
        return None


def check_model(m: BodyModel) -> None:
    """Reject a model the viewer cannot draw (raises BadInput; the caller counts it)."""
    v = np.asarray(m.vertices_m)
    f = np.asarray(m.faces)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise BadInput("bad_model", "no vertices")
    if f.ndim != 2 or f.shape[1] != 3 or (len(f) and (f.min() < 0 or f.max() >= len(v))):
        raise BadInput("bad_model", "faces index outside the vertices")
    if np.asarray(m.skin_joints).shape != (len(v), 4) or np.asarray(m.skin_weights).shape != (len(v), 4):
        raise BadInput("bad_model", "skin arrays do not match the vertices")
    if np.asarray(m.skin_joints).max(initial=0) > 24:
        raise BadInput("bad_model", "skin joint index > 24")
    if np.asarray(m.joints_m).shape != (25, 3) or np.asarray(m.bind_rotation_xyzw).shape != (25, 4):
        raise BadInput("bad_model", "skeleton is not 25 joints")
