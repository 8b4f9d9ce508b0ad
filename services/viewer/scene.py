"""The viewer's scene: the models' skinners, the room and its navigator, the people on screen
(skinning, the swap fade), the texts and the camera. Renderer-free parts work without one
(``renderer=None``: the web page alone still needs the skinners' bone matrices).

:meth:`Scene.pose` works out a frame's matrices once (a :class:`~services.viewer.frame.Pose`);
:meth:`Scene.update` skins the people on screen with them; the web bridge sends the same pose.
"""
from __future__ import annotations

import math
import time

import numpy as np

from .animate import Skinner
from .camera_path import CameraPath
from .controls import help_lines
from .frame import Pose, SkeletonFrame
from .room import Navigator, Room

IDENTITY = np.tile(np.eye(4), (25, 1, 1))  # the bind pose's skinning transforms
HUD_EVERY_S = 0.25  # text re-rasterizes: 4 Hz is plenty


def default_room() -> Room:
    """Before any model: a room around where a person usually stands (2.1 m in front of a sensor
    0.9 m above the floor)."""
    return Room(0.0, 2.1, -0.9)


class Scene:
    """``renderer``: a :class:`~services.viewer.render.Renderer` or None; ``method``: skinning
    ("dqs" / "lbs"); ``show_room``: draw floor and walls; ``camera_path``: moves the navigator."""

    def __init__(self, renderer=None, method: str = "dqs", show_room: bool = True,
                 camera_path: CameraPath | None = None):
        self.renderer = renderer
        self.method = method
        self.show_room = show_room
        self.camera_path = camera_path if camera_path is not None else CameraPath("front")
        self.skinners: dict[int, Skinner] = {}  # scan_id -> Skinner
        self.room = default_room()
        self.nav = Navigator(self.room, target=(0.0, 0.0, 2.1))
        self.people: dict[int, object] = {}  # scan_id -> PersonActor on screen
        self._posed: Pose | None = None  # the pose the shown vertices were skinned with
        self.raw_view = None
        self.last_skin_ms = 0.0
        self._hud_t = -1e9
        self._hud_lines = None
        if renderer is not None:
            if show_room:
                renderer.set_room(self.room)
            self.camera()

    # -- models
    def add_model(self, model, first: bool) -> None:
        """A new model to animate (raises on one it cannot: the caller counts it, the old one
        stays); ``first``: the first model, the room goes around the person."""
        self.skinners[model.scan_id] = Skinner(model, self.method)
        if first:
            self.room = Room.around(model.vertices_m)
            self.nav.room = self.room
            self.nav.target = np.asarray(model.joints_m[0], np.float64)
            self.nav.reset()
            if self.renderer is not None and self.show_room:
                self.renderer.set_room(self.room)
        self._posed = None

    def keep_models(self, scan_ids) -> None:
        """Forget the skinners of every model but these."""
        for sid in [s for s in self.skinners if s not in scan_ids]:
            del self.skinners[sid]

    def set_raw_view(self, view) -> None:
        """Compare mode: the live raw mesh of a scan.view message."""
        self.raw_view = view
        if self.renderer is not None and self.renderer.compare:
            m = view["mesh"]
            self.renderer.set_raw_mesh(m["vertices_m"], m["faces"], m.get("uv"), m.get("texture_jpeg", b""))

    # -- the pose
    def pose(self, frame: SkeletonFrame | None, models) -> Pose:
        """The matrices of ``frame`` (None: the bind pose) for each of ``models``, worked out once."""
        p = Pose(frame)
        for m in models:
            sk = self.skinners.get(m.scan_id)
            if sk is None:
                sk = self.skinners[m.scan_id] = Skinner(m, self.method)
            if frame is None:
                p.skin[m.scan_id] = IDENTITY
            else:
                R = sk.bones(frame.position_m, frame.orientation_xyzw, frame.has_orientation)
                p.bones[m.scan_id] = R
                p.skin[m.scan_id] = sk.matrices_from(R, frame.position_m)
        return p

    def posed(self, scan_id: int, frame: SkeletonFrame | None):
        """((N, 3) vertices, (N, 3) normals) of a model in a frame (bind pose when frame is None)."""
        sk = self.skinners[scan_id]
        return sk.skin(self.pose(frame, [sk.model]).skin[scan_id])

    # -- drawing
    def update(self, now: float, pose: Pose, swap, message: str, hud_lines, hud_visible: bool, help_visible: bool,
               camera_t: float | None) -> None:
        """Put the people of ``swap`` (a :class:`~services.viewer.states.Swap`) in ``pose`` on
        screen, fade them, set the texts (``hud_lines()`` is asked at most every HUD_EVERY_S) and
        move the camera along its path to ``camera_t`` (s; None: it holds)."""
        r = self.renderer
        want = {m.scan_id: m for m in (swap.old, swap.new) if m is not None}
        for sid in list(self.people):
            if sid not in want:
                r.remove_person(sid)
                del self.people[sid]
        changed = pose is not self._posed
        for sid, m in want.items():
            M = pose.skin.get(sid, IDENTITY)
            if sid not in self.people:
                v, n = self.skinners[sid].skin(M)
                self.people[sid] = r.set_person(m, v, n)
            elif changed:
                a = self.people[sid]
                t = time.perf_counter()
                pts, nrm = a.buffers()
                self.skinners[sid].skin(M, out=pts, out_normals=nrm)
                a.modified()
                self.last_skin_ms = (time.perf_counter() - t) * 1e3
        self._posed = pose
        for sid, a in self.people.items():
            a.set_opacity(swap.alpha if sid == getattr(swap.new, "scan_id", None) else 1.0 - swap.alpha)
        if pose.frame is not None:
            self.nav.target = np.asarray(pose.frame.position_m[0], np.float64)
        t = time.monotonic()
        if t - self._hud_t >= HUD_EVERY_S or self._hud_lines is None:
            self._hud_t = t
            self._hud_lines = hud_lines()
        r.hud_visible = hud_visible
        r.help_visible = help_visible
        r.set_texts(message, self._hud_lines, help_lines=help_lines() if help_visible else ())
        self.camera_path.update(self.nav, camera_t)
        self.camera()

    def camera(self) -> None:
        if self.renderer is not None and not getattr(self.renderer, "camera_override", False):
            self.renderer.set_camera(*self.nav.camera())

    def toggle_method(self) -> str:
        """LBS <-> DQS for every model (cages models stay rigid LBS)."""
        self.method = "lbs" if self.method == "dqs" else "dqs"
        for sk in self.skinners.values():
            sk.method = "lbs" if sk.model.method == "cages" else self.method
        self._posed = None  # re-skin now
        return self.method

    def view_status(self) -> dict:
        """The navigator (eye, yaw / pitch degrees, the person's root it orbits; metres, camera
        space), the camera path's mode, and what the renderer draws (:meth:`Renderer.scene_state`)."""
        nav = self.nav
        d = {"camera_mode": self.camera_path.mode,
             "navigator": {"eye": [round(float(x), 4) for x in nav.eye], "yaw_deg": round(math.degrees(nav.yaw), 3),
                           "pitch_deg": round(math.degrees(nav.pitch), 3),
                           "target": [round(float(x), 4) for x in nav.target]}}
        if self.renderer is not None and hasattr(self.renderer, "scene_state"):
            d.update(self.renderer.scene_state())
        return d
