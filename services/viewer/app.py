"""The viewer's work, socket-free: messages in (:meth:`Viewer.handle`, by :mod:`.intake`), one
display step out (:meth:`Viewer.step`: play-out from the jitter buffer, the pose worked out once,
the web page and the scene, :mod:`.scene`, fed from it). ``main.py`` only reads the settings,
wires the bus and loops.

Everything the viewer talks to is given to the constructor: the renderer, the jitter buffer, the
bus's drop count (``bus_drops()``), the keyframe request (``request_keyframe()``), the web bridge
(``web``: ``web.sync(viewer, now, pose)`` each step) and ``on_shown(frame, shown_s,
shown_wall_ns, scan_id)`` after a render that showed a new frame (the frame log).
"""
from __future__ import annotations

import logging
import time

from bodycast.model import BodyModel

from .camera_path import CameraPath
from .frame import Pose, SkeletonFrame
from .hud import HudStats
from .intake import LOCAL_TOPICS, NET_TOPICS, BadInput, Intake  # noqa: F401 (the viewer's topics, its error)
from .jitter import JitterBuffer
from .scene import Scene
from .states import LIVE, ViewerState

log = logging.getLogger("bodycast.viewer")


class Viewer:
    def __init__(self, renderer=None, method: str = "dqs", jitter_ms: float = 50.0, pause_after_s: float = 0.5,
                 swap_s: float = 0.8, hud: bool = True, room: bool = True, camera: "str | CameraPath" = "front",
                 jitter: JitterBuffer | None = None, bus_drops=None, request_keyframe=None, web=None, on_shown=None):
        """``jitter_ms``: the jitter buffer's ceiling (0: frames at once), unless ``jitter`` gives
        the buffer itself (main.py makes it from the settings). ``bus_drops()``: invalid messages
        the bus dropped before they reached us; the other collaborators: the module docstring."""
        self.state = ViewerState(pause_after_s, swap_s)
        self.jitter = jitter if jitter is not None else JitterBuffer(jitter_ms)
        self.hud = HudStats()
        self.hud.method = method
        self.hud_visible = hud
        self.help_visible = False  # key '?': the controls overlay
        self.quit_requested = False  # key Escape (the window loop stops)
        self.bus_drops = bus_drops if bus_drops is not None else (lambda: 0)
        self.web = web
        self.on_shown = on_shown
        self.scene = Scene(renderer, method, room, camera if isinstance(camera, CameraPath) else CameraPath(camera))
        self.intake = Intake(self.state, self.hud, self.jitter, self.set_model, request_keyframe,
                             self.scene.set_raw_view)
        self.read_s = 0.0  # when the loop last read the bus (monotonic s; loops.pump keeps it)
        self.model_s: float | None = None  # when the model shown arrived (monotonic s)
        self.first_pose_s: float | None = None  # when its first pose was applied (monotonic s)
        self._live_t0: float | None = None  # the window's camera path runs from the first live pose
        self._pose: Pose | None = None
        self._pose_key = None
        self._shown_frame = None  # the frame the last render showed
        self._render_t = -1e9

    # -- what the loops, controls and tests reach
    renderer = property(lambda self: self.scene.renderer)
    nav = property(lambda self: self.scene.nav)
    room = property(lambda self: self.scene.room)
    camera_path = property(lambda self: self.scene.camera_path)
    method = property(lambda self: self.scene.method)
    keyframe_requests = property(lambda self: self.intake.keyframe_requests)

    def handle(self, msg, now: float | None = None, waited_s: float = 0.0) -> None:
        """One bus message (see :meth:`Intake.handle`); never raises on bad content."""
        self.intake.handle(msg, now, waited_s)

    def set_model(self, model: BodyModel, now: float, nbytes: int = 0) -> bool:
        """A decoded, checked model. False for a latched re-send of the one shown; raises on a
        model it cannot animate (counted by the intake; the old model stays)."""
        if self.state.model is not None and int(model.scan_id) == self.state.scan_id:
            return False
        self.scene.add_model(model, first=self.state.model is None)
        self.state.on_model(model, now)
        self.scene.keep_models((model.scan_id, getattr(self.state.old_model, "scan_id", None)))
        self.hud.on_scan(model.scan_id, len(model.vertices_m), len(model.faces), nbytes)
        log.info("body model %d received: %d vertices, %d triangles, %d bytes", model.scan_id,
                 len(model.vertices_m), len(model.faces), nbytes)
        self.model_s, self.first_pose_s = now, None
        return True

    # -- one display step
    def apply_due(self, now: float) -> bool:
        """Move the due skeleton frame (if any) from the jitter buffer to the state."""
        f: SkeletonFrame | None = self.jitter.pop(int(now * 1e9))
        if f is None:
            return False
        f.applied_s = now
        f.buffer_delay_ms = self.jitter.delay_ms
        if f.arrival_s is not None and f.arrival_exact:  # one read late would shorten its buffer part
            self.hud.on_applied((now - f.arrival_s) * 1e3)
        self.state.on_frame(f, now)
        if self.state.model is not None and self.first_pose_s is None:
            self.first_pose_s = now  # the moment users see the person move
            log.info("first animated pose of body model %d, %.2f s after the model", self.state.scan_id,
                     now - self.model_s)
            if self._live_t0 is None:
                self._live_t0 = now
        return True

    def pose(self, now: float):
        """(the Pose of the frame shown, the swap): the frame's matrices for every model on
        screen, worked out once per new frame or model (the scene and the web page share them)."""
        st = self.state
        swap = st.swap(now)
        models = [m for m in (swap.old, swap.new) if m is not None]
        key = (id(st.frame), tuple(m.scan_id for m in models))
        if self._pose is None or key != self._pose_key or self._pose.frame is not st.frame:
            self._pose = self.scene.pose(st.frame, models)
            self._pose_key = key
        return self._pose, swap

    def step(self, now: float | None = None, render: bool = True, only_changed: bool = False,
             camera_t: float | None = None) -> str:
        """Apply the due frame, update the scene (skinning, swap fade, texts, camera) and render.
        ``only_changed``: skip all of it unless a new frame was applied, models are cross-fading
        or 0.25 s passed since the last render (headless loops that render each pose once).
        ``camera_t``: the camera path's clock, s (a video's own; None: since the first live pose).
        Returns the state name."""
        t_start = time.monotonic()
        now = t_start if now is None else now
        applied = self.apply_due(now)
        st = self.state
        if self.web is None and self.renderer is None:
            return st.state(now)  # nothing to pose for
        pose, swap = self.pose(now)
        if self.web is not None:  # --web: the page gets the frame before the desktop view renders it
            self.web.sync(self, now, pose)
        if self.renderer is not None:
            if only_changed and not (applied or st.old_model is not None or now - self._render_t >= 0.25):
                return st.state(now)
            if camera_t is None and self._live_t0 is not None:
                camera_t = now - self._live_t0
            self.scene.update(now, pose, swap, st.message(now), self._hud_lines, self.hud_visible,
                              self.help_visible, camera_t)
            if render:
                self.renderer.render()
                # on the clock of ``now``: a video steps on its own clock, behind real time on a
                # slow machine, and shows its frame as soon as this step's own work is done
                self._rendered(now + (time.monotonic() - t_start))
        return st.state(now)

    def _hud_lines(self) -> list[str]:
        lines = self.hud.lines(time.monotonic())
        bad = self.state.bad_total + int(self.bus_drops())
        if bad:
            lines.append(f"bad messages {bad}")
        return lines

    def _rendered(self, t: float) -> None:
        """A render returned at ``t`` (monotonic s): the fps, and for a new frame its render part."""
        self._render_t = t
        self.hud.on_render(t)
        f = self.state.frame
        if f is None or f is self._shown_frame or self.state.model is None:
            return
        self._shown_frame = f
        if f.applied_s is not None:
            self.hud.on_shown((t - f.applied_s) * 1e3)
        if self.on_shown is not None:
            self.on_shown(f, t, time.time_ns(), self.state.scan_id)

    def posed(self, scan_id: int, frame: SkeletonFrame | None):
        """((N, 3) vertices, (N, 3) normals) of a model in a frame (bind pose when frame is None)."""
        return self.scene.posed(scan_id, frame)

    def toggle_method(self) -> str:
        """LBS <-> DQS for every model (cages models stay rigid LBS)."""
        self.hud.method = self.scene.toggle_method()
        return self.hud.method

    def first_pose_after_model_s(self) -> float | None:
        """Seconds from the model's arrival to its first animated pose (None before one)."""
        return None if self.first_pose_s is None or self.model_s is None else self.first_pose_s - self.model_s

    def view_status(self) -> dict:
        """The view for ``bodycast health viewer``: :meth:`Scene.view_status` (navigator, camera
        mode, what the renderer draws) and HUD / help shown."""
        return {**self.scene.view_status(), "hud_visible": bool(self.hud_visible),
                "help_visible": bool(self.help_visible)}

    def is_live(self, now: float) -> bool:
        return self.state.state(now) == LIVE
