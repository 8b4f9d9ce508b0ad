"""The viewer's work, socket-free: messages in (:meth:`Viewer.handle`), one display step out
(:meth:`Viewer.step`). ``main.py`` only reads the settings, wires the bus and loops.

Inputs (by topic):

* ``net.scan``      net_scan -> ``bodycast.scancodec.decode`` -> BodyModel (the streamer's output)
* ``net.skeleton``  net_skeleton -> ``bodycast.skelcodec.Decoder`` -> skeleton frame
* ``scan.body``     body_model -> BodyModel.from_msg (local input: the rigger's output, uncompressed)
* ``sensor.bodies`` bodies -> the tracked body (local input: straight from the sensor)
* ``scan.view``     scan_view -> the live raw mesh (compare mode)

The viewer follows one body: the first it sees, until that body is gone (``gone`` frame or
``pause_after_s`` without frames while another body streams). Anything that cannot be decoded
is counted in ``ViewerState.bad_counts`` by (topic, reason) and skipped.
"""
from __future__ import annotations

import logging
import math
import time

import numpy as np

from bodycast import skelcodec
from bodycast.errors import ReasonError
from bodycast.model import BodyModel

from .animate import Skinner
from .camera_path import CameraPath
from .controls import help_lines
from .hud import HudStats
from .jitter import JitterBuffer
from .room import Navigator, Room
from .states import LIVE, ViewerState

log = logging.getLogger("bodycast.viewer")

NET_TOPICS = ("net.scan", "net.skeleton")
LOCAL_TOPICS = ("scan.body", "sensor.bodies")
KEYFRAME_ASK_S = 0.5  # s between keyframe requests while the decoder waits for one


class BadInput(ReasonError):
    """Input the viewer cannot use; ``reason`` names the counter."""


def default_room() -> Room:
    """Before any model: a room around where a person usually stands (2.1 m in front of a sensor
    0.9 m above the floor)."""
    return Room(0.0, 2.1, -0.9)


class Viewer:
    def __init__(self, renderer=None, method: str = "dqs", jitter_ms: float = 50.0, pause_after_s: float = 0.5,
                 swap_s: float = 0.8, hud: bool = True, room: bool = True, camera: "str | CameraPath" = "front",
                 jitter: JitterBuffer | None = None):
        """``jitter_ms``: the jitter buffer's ceiling (0: frames at once), unless ``jitter`` gives
        the buffer itself (main.py makes it from the settings)."""
        self.renderer = renderer
        self.method = method
        self.state = ViewerState(pause_after_s, swap_s)
        self.jitter = jitter if jitter is not None else JitterBuffer(jitter_ms)
        self.hud = HudStats()
        self.hud.method = method
        self.hud_visible = hud
        self.help_visible = False  # key '?': the controls overlay
        self.quit_requested = False  # key Escape (the window loop stops)
        self.camera_path = camera if isinstance(camera, CameraPath) else CameraPath(camera)  # --camera
        self.camera_t: float | None = None  # the camera path's clock (s); None: since the first live pose
        self._live_t0: float | None = None
        self.decoder = skelcodec.Decoder()
        self.skinners: dict[int, Skinner] = {}  # scan_id -> Skinner
        self.body_id = None
        self._body_seen: dict = {}
        self._last_seq: dict = {}
        self.bus_drops = lambda: 0  # invalid messages the bus dropped before they reached us (main sets it)
        # asks the streamer for a keyframe (main sets it: bodycast.bus.request_keyframe on net.skeleton)
        self.request_keyframe = None
        self.keyframe_requests = 0
        self._keyframe_asked = -1e9
        self._hud_t = -1e9
        self._hud_lines = None
        self.room = default_room()
        self.nav = Navigator(self.room, target=(0.0, 0.0, 2.1))
        self._posed_frame = None  # the frame the shown vertices were skinned from
        self._shown: dict[int, object] = {}  # scan_id -> PersonActor
        self.raw_view = None
        self.last_skin_ms = 0.0
        self.show_room = room
        self.web = None  # --web: a services.viewer.web.bridge.WebBridge (main.py sets it)
        self.on_shown = None  # fn(frame, shown_s, shown_wall_ns) after a render with a new frame (frame_log)
        self._shown_frame = None  # the frame the last render showed
        self._render_t = -1e9
        self._waited_s = 0.0
        self.read_s = 0.0  # when the loop last read the bus (monotonic s; loops.pump keeps it)
        if renderer is not None:
            if room:
                renderer.set_room(self.room)
            self._camera()

    # ------------------------------------------------------------------ inputs
    def handle(self, msg, now: float | None = None, waited_s: float = 0.0) -> None:
        """One bus Message (fields, header, nbytes, recv_wall_ns), read at ``now``; ``waited_s``: it
        may have arrived this long before (it was waiting when the loop came back from a render).
        Never raises on bad content."""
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

    def _net_scan(self, msg, now):
        from bodycast import scancodec
        f = msg.fields
        model = scancodec.decode(f["codec"], bytes(f["payload"]), int(f["scan_id"]))
        self.set_model(model, now, msg.nbytes)

    def _scan_body(self, msg, now):
        self.set_model(BodyModel.from_msg(msg.fields), now, msg.nbytes)

    def set_model(self, model: BodyModel, now: float, nbytes: int = 0) -> bool:
        _check_model(model)
        if self.state.model is not None and int(model.scan_id) == self.state.scan_id:
            return False  # latched re-send of the scan we show
        skinner = Skinner(model, self.method)  # raises on a model it cannot animate: counted, old kept
        self.state.on_model(model, now)
        self.skinners[model.scan_id] = skinner
        for sid in [s for s in self.skinners if s not in (model.scan_id, getattr(self.state.old_model, "scan_id", None))]:
            del self.skinners[sid]
        self.hud.on_scan(model.scan_id, len(model.vertices_m), len(model.faces), nbytes)
        log.info("body model %d received: %d vertices, %d triangles, %d bytes", model.scan_id,
                 len(model.vertices_m), len(model.faces), nbytes)
        self._first_pose_logged = False
        if self.state.old_model is None:  # first model: the room goes around the person
            self.room = Room.around(model.vertices_m)
            self.nav.room = self.room
            self.nav.target = np.asarray(model.joints_m[0], np.float64)
            self.nav.reset()
            if self.renderer is not None and self.show_room:
                self.renderer.set_room(self.room)
        self._posed_frame = None
        return True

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
        self._offer(d["body_id"], d, int(d["stamp_ns"]), now, msg.recv_wall_ns)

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

    def _sensor_bodies(self, msg, now):
        self.hud.on_skeleton(msg.nbytes, _latency_ms(msg), now, self._read_promptly())
        bodies = msg.fields["bodies"]
        for b in bodies:
            frame = {"body_id": int(b["body_number"]), "tracking_id": int(b["tracking_id"]),
                     "position_m": np.asarray(b["position_m"], np.float32),
                     "orientation_xyzw": np.asarray(b["orientation_xyzw"], np.float32),
                     "has_orientation": bool(b["has_orientation"]), "tracking_state": b["tracking_state"],
                     "stamp_ns": int(msg.header["stamp_ns"]), "seq": int(msg.header["seq"])}
            self._offer(frame["body_id"], frame, frame["stamp_ns"], now, msg.recv_wall_ns)

    def _count_lost(self, body_id, seq: int) -> bool:
        """Frames lost = gaps in the followed body's frame numbers (16-bit wrap) + late drops.
        True when ``seq`` is behind the newest frame seen: it came after a later one (the two TCP
        paths can reorder) and was counted lost in that gap already. The newest seq never moves
        back, so a reordered frame is never counted twice."""
        last = self._last_seq.get(body_id)
        if last is not None:
            gap = (seq - last - 1) & 0xFFFF
            if gap >= 0x8000:  # behind the newest: already counted in a gap
                return True
            if 0 < gap < 10_000:
                self.hud.lost += gap
        self._last_seq[body_id] = seq
        return False

    def _offer(self, body_id, frame, stamp_ns, now, recv_wall_ns=None):
        self._body_seen[body_id] = now
        if self.body_id is not None and self.body_id != body_id:
            last = self._body_seen.get(self.body_id, -1e9)
            if now - last <= self.state.pause_after_s:
                return  # following another body
            self.jitter.reset()
        self.body_id = body_id
        pos = np.asarray(frame["position_m"])
        if pos.shape != (25, 3) or not np.all(np.isfinite(pos)):
            raise BadInput("bad_skeleton", "not 25 finite joints")
        if np.ptp(pos, axis=0).max() < 0.05:
            raise BadInput("degenerate_skeleton", "all joints within 5 cm")
        counted = self._count_lost(body_id, int(frame.get("seq", 0)))
        frame["arrival_s"] = now  # when it reached the viewer (the web page's latency starts here)
        frame["recv_wall_ns"] = recv_wall_ns  # the same on the wall clock (the bus's receive stamp)
        self.state.on_arrival(now)  # the stream's clock, apart from when the renderer applies it
        if self.jitter.push(stamp_ns, frame, int(now * 1e9), int(self._waited_s * 1e9)):
            if counted:  # it arrived after all, in time to be shown
                self.hud.lost -= 1
        elif not counted:
            self.hud.lost += 1

    def _scan_view(self, msg, now):
        self.raw_view = msg.fields["view"]
        if self.renderer is not None and self.renderer.compare:
            m = self.raw_view["mesh"]
            self.renderer.set_raw_mesh(m["vertices_m"], m["faces"], m.get("uv"), m.get("texture_jpeg", b""))

    # ------------------------------------------------------------------ one display step
    def apply_due(self, now: float) -> bool:
        """Move the due skeleton frame (if any) from the jitter buffer to the state."""
        f = self.jitter.pop(int(now * 1e9))
        if f is not None:
            f["applied_s"] = now
            f["buffer_delay_ms"] = self.jitter.delay_ms  # the playout delay it was due by
            if f.get("arrival_s") is not None:
                self.hud.on_applied((now - f["arrival_s"]) * 1e3)
            self.state.on_frame(f, now)
            if self.state.model is not None and not getattr(self, "_first_pose_logged", True):
                self._first_pose_logged = True  # the moment users see the person move
                log.info("first animated pose of body model %d", self.state.scan_id)
                if self._live_t0 is None:
                    self._live_t0 = now
            return True
        return False

    def posed(self, scan_id: int, frame: dict | None):
        """((N, 3) vertices, (N, 3) normals) of a model in a frame (bind pose when frame is None)."""
        sk = self.skinners[scan_id]
        if frame is None:
            M = np.tile(np.eye(4), (25, 1, 1))
        else:
            M = sk.matrices(frame["position_m"], frame.get("orientation_xyzw"), bool(frame.get("has_orientation")))
        return sk.skin(M)

    def step(self, now: float | None = None, render: bool = True, only_changed: bool = False) -> str:
        """Apply the due frame, update the scene (skinning, swap fade, texts, camera) and render.
        ``only_changed``: skip all of it unless a new frame was applied, models are cross-fading
        or 0.25 s passed since the last render (headless loops that render each pose once).
        Returns the state name."""
        now = time.monotonic() if now is None else now
        applied = self.apply_due(now)
        st = self.state
        if self.web is not None:  # --web: the page gets the frame before the desktop view renders it
            self.web.sync(self, now)
        if self.renderer is not None:
            if only_changed and not (applied or st.old_model is not None or now - self._render_t >= 0.25):
                return st.state(now)
            self._update_scene(now)
            if render:
                self.renderer.render()
                self._rendered(time.monotonic())
        return st.state(now)

    def _rendered(self, t: float) -> None:
        """A render returned at ``t`` (monotonic s): the fps, and for a new frame its render part."""
        self._render_t = t
        self.hud.on_render(t)
        f = self.state.frame
        if f is None or f is self._shown_frame or self.state.model is None:
            return
        self._shown_frame = f
        if f.get("applied_s") is not None:
            self.hud.on_shown((t - f["applied_s"]) * 1e3)
        if self.on_shown is not None:
            self.on_shown(f, t, time.time_ns())

    def _update_scene(self, now: float) -> None:
        r = self.renderer
        st = self.state
        swap = st.swap(now)
        want = {m.scan_id: m for m in (swap.old, swap.new) if m is not None}
        for sid in list(self._shown):
            if sid not in want:
                r.remove_person(sid)
                del self._shown[sid]
        frame = st.frame
        changed = frame is not self._posed_frame
        for sid, m in want.items():
            if sid not in self.skinners:
                self.skinners[sid] = Skinner(m, self.method)
            if sid not in self._shown:
                v, n = self.posed(sid, frame)
                self._shown[sid] = r.set_person(m, v, n)
            elif changed:
                a = self._shown[sid]
                t = time.perf_counter()
                sk = self.skinners[sid]
                pts, nrm = a.buffers()
                M = (np.tile(np.eye(4), (25, 1, 1)) if frame is None else
                     sk.matrices(frame["position_m"], frame.get("orientation_xyzw"), bool(frame.get("has_orientation"))))
                sk.skin(M, out=pts, out_normals=nrm)
                a.modified()
                self.last_skin_ms = (time.perf_counter() - t) * 1e3
        self._posed_frame = frame
        for sid, a in self._shown.items():
            a.set_opacity(swap.alpha if sid == getattr(swap.new, "scan_id", None) else 1.0 - swap.alpha)
        if frame is not None:
            self.nav.target = np.asarray(frame["position_m"][0], np.float64)
        t = time.monotonic()
        if t - self._hud_t >= 0.25 or self._hud_lines is None:  # text re-rasterizes: 4 Hz is plenty
            self._hud_t = t
            lines = self.hud.lines(t)
            bad = st.bad_total + int(self.bus_drops())
            if bad:
                lines.append(f"bad messages {bad}")
            self._hud_lines = lines
        r.hud_visible = self.hud_visible
        r.help_visible = self.help_visible
        r.set_texts(st.message(now), self._hud_lines, help_lines=help_lines() if self.help_visible else ())
        t_path = self.camera_t if self.camera_t is not None else (
            None if self._live_t0 is None else now - self._live_t0)
        self.camera_path.update(self.nav, t_path)
        self._camera()

    def _camera(self) -> None:
        if self.renderer is not None and not getattr(self.renderer, "camera_override", False):
            self.renderer.set_camera(*self.nav.camera())

    def toggle_method(self) -> str:
        """LBS <-> DQS for every model (cages models stay rigid LBS)."""
        self.method = "lbs" if self.method == "dqs" else "dqs"
        for sk in self.skinners.values():
            sk.method = "lbs" if sk.model.method == "cages" else self.method
        self.hud.method = self.method
        self._posed_frame = None  # re-skin now
        return self.method

    def view_status(self) -> dict:
        """The view for ``bodycast health viewer``: the navigator (eye, yaw / pitch degrees, the
        person's root it orbits; metres, camera space), the camera path's mode, HUD / help shown,
        and what the renderer draws (:meth:`Renderer.scene_state`: representation, stereo, the
        camera as rendered)."""
        nav = self.nav
        d = {"camera_mode": self.camera_path.mode, "hud_visible": bool(self.hud_visible),
             "help_visible": bool(self.help_visible),
             "navigator": {"eye": [round(float(x), 4) for x in nav.eye], "yaw_deg": round(math.degrees(nav.yaw), 3),
                           "pitch_deg": round(math.degrees(nav.pitch), 3),
                           "target": [round(float(x), 4) for x in nav.target]}}
        if self.renderer is not None and hasattr(self.renderer, "scene_state"):
            d.update(self.renderer.scene_state())
        return d

    def is_live(self, now: float) -> bool:
        return self.state.state(now) == LIVE


def _latency_ms(msg) -> float | None:
    try:
        return (int(msg.recv_wall_ns) - int(msg.header["stamp_ns"])) / 1e6 if msg.recv_wall_ns else None
    except (KeyError, TypeError, ValueError):
        return None


def _check_model(m: BodyModel) -> None:
    """Reject a model the viewer cannot draw (raises ValueError; the caller counts it)."""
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
