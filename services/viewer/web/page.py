"""What the web page is configured with, as JSON: the controls (the desktop viewer's one table,
:data:`services.viewer.controls.CONTROLS`), the camera and light of the desktop renderer, and the
room's surfaces with their baked colours (:func:`services.viewer.room.baked_surface`), so the
page draws the desktop viewer's room and binds its keys without a copy of either."""
from __future__ import annotations

import math

import numpy as np

from .. import controls
from ..render import BACKGROUND, SKIN_GREY
from ..room import Navigator, Room, baked_surface
from . import pose_message

#: VTK / X key symbol (the controls table's names) -> the browser's KeyboardEvent.key
DOM_KEYS = {"Up": "ArrowUp", "Down": "ArrowDown", "Left": "ArrowLeft", "Right": "ArrowRight", "Prior": "PageUp",
            "Next": "PageDown", "question": "?", "Escape": "Escape"}
#: the desktop renderer's camera view angle (vertical, degrees) and its one key light riding with
#: the camera (camera-frame position, looking at the eye's focal direction), ambient and diffuse terms
VIEW_ANGLE_DEG = 50.0
KEY_LIGHT = {"position": [0.5, 0.9, 1.0], "ambient": 0.28, "diffuse": 0.75}
#: headset: snap turn step and the thumbstick deflection that triggers it / re-arms it
SNAP_TURN_DEG, SNAP_ON, SNAP_OFF = 30.0, 0.7, 0.3


def config(swap_s: float) -> dict:
    """/config.json: everything the page needs before the first model."""
    keys = {DOM_KEYS.get(k, k): op for k, op in controls.key_ops().items()}
    return {
        "keys": keys,
        "table": [[c.input.replace("`", ""), c.action] for c in controls.CONTROLS],
        "mouse": {"orbit_rad_per_px": controls.MOUSE_ORBIT_RAD, "turn_rad_per_px": controls.MOUSE_TURN_RAD,
                  "walk_m_per_notch": controls.WALK_M},
        "gamepad": {"deadzone": controls.PAD_DEADZONE, "walk_m_s": controls.PAD_WALK_M_S,
                    "turn_rad_s": controls.PAD_TURN_RAD_S, "look_rad_s": controls.PAD_LOOK_RAD_S,
                    "orbit_rad": controls.ORBIT_RAD},
        "xr": {"snap_turn_rad": math.radians(SNAP_TURN_DEG), "snap_on": SNAP_ON, "snap_off": SNAP_OFF},
        "view_angle_deg": VIEW_ANGLE_DEG, "light": KEY_LIGHT, "background": list(BACKGROUND),
        "skin_grey": list(SKIN_GREY), "swap_s": float(swap_s),
        "pose": {"bytes": pose_message.POSE_BYTES, "moving": list(pose_message.MOVING)},
    }


def _r(a: np.ndarray, nd: int = 4) -> list:
    return np.round(np.asarray(a, np.float64), nd).ravel().tolist()


def room_json(room: Room) -> dict:
    """/room.json: the room's bounds, the navigator's limits and start view, and each surface as
    {points (flat x, y, z), quads (flat, 4 indices each), rgb (flat 0..255, per quad or point),
    per_cell}; metres, camera space."""
    nav = Navigator(room)
    surfaces = {}
    for name, quad in room.surfaces().items():
        g = baked_surface(quad, room, name)
        surfaces[name] = {"points": _r(g["points"]), "quads": g["quads"].ravel().tolist(),
                          "rgb": g["rgb"].ravel().tolist(), "per_cell": bool(g["per_cell"])}
    return {"bounds": list(room.bounds), "floor_y": room.floor_y, "margin_m": nav.margin_m,
            "start_distance_m": nav.start_distance_m, "eye_height_m": nav.eye_height_m, "surfaces": surfaces}


def start_view(room: Room, target) -> dict:
    """The desktop viewer's start view (:meth:`Navigator.reset`) around ``target`` (the person's
    root joint): {eye, yaw, pitch, target}, metres and radians."""
    nav = Navigator(room, target=np.asarray(target, np.float64))
    return {"eye": _r(nav.eye, 6), "yaw": float(nav.yaw), "pitch": float(nav.pitch), "target": _r(nav.target, 6)}
