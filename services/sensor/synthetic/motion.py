"""The scripted capture session: phases and the pose of the body at any time.

Poses are dicts {segment (Kinect joint name): rotation vector, radians} in rest-aligned frames
(see rig.py): +X person's left, +Y up, +Z front. Positive angles: about +Z raises the left arm
/ left leg sideways (negative for the right side), about +X bends the spine or the neck forward,
about +Y turns to the person's left.

Sessions (phase name, start s, end s, facing):
- ``default`` (30 s): front scanning pose 2.5 s, turn 2 s, back 2.5 s, turn back 2 s, then 21 s of
  motion: elbows, shoulders (one hand behind the back), spine and neck bends, head turns, torso
  twist, knee bends, walking in place (the legs driven by the CMU walk when available).
- ``quick`` (4 s): front 1.5 s, turn 1 s, back 1.5 s.
- ``back_first`` (4 s): back 1.5 s, turn 1 s, front 1.5 s.
"""
from __future__ import annotations

import math

import numpy as np

SESSIONS = {
    "default": [("front", 2.5, "towards"), ("turn", 2.0, "side"), ("back", 2.5, "away"), ("turn", 2.0, "side"),
                ("motion", 21.0, "towards")],
    "quick": [("front", 1.5, "towards"), ("turn", 1.0, "side"), ("back", 1.5, "away")],
    "back_first": [("back", 1.5, "away"), ("turn", 1.0, "side"), ("front", 1.5, "towards")],
}

#: the scanning pose: arms raised sideways (about 20 degrees under horizontal), feet apart a little
SCAN_POSE = {
    "ShoulderLeft": [0, 0, math.radians(32)], "ShoulderRight": [0, 0, -math.radians(32)],
    "ElbowLeft": [0, 0, math.radians(8)], "ElbowRight": [0, 0, -math.radians(8)],
    "HipLeft": [0, 0, math.radians(4)], "HipRight": [0, 0, -math.radians(4)],
}
#: forearm rotation (rest-aligned frame) that puts the right hand behind the lower back: the shortest
#: arc from the MakeHuman rest forearm direction to (0.75, -0.25, -0.6) (across, down, backwards)
BEHIND_BACK_ELBOW_R = [1.5476, 0.7639, 1.6162]
RELAXED = {"ShoulderLeft": [0, 0, math.radians(-25)], "ShoulderRight": [0, 0, math.radians(25)]}


def phases(session: str) -> list[tuple[str, float, float, str]]:
    """[(name, t_start_s, t_end_s, facing), ...] of a named session."""
    if session not in SESSIONS:
        raise ValueError(f"unknown session {session!r} (choose from {', '.join(SESSIONS)})")
    out, t = [], 0.0
    for name, d, facing in SESSIONS[session]:
        out.append((name, t, t + d, facing))
        t += d
    return out


def smoothstep(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * (3 - 2 * x)


def window(t: float, t0: float, t1: float, ramp: float = 0.6) -> float:
    """Smooth 0 -> 1 -> 0 envelope over [t0, t1]."""
    return smoothstep((t - t0) / ramp) * smoothstep((t1 - t) / ramp)


def _add(pose: dict, seg: str, rv, k: float = 1.0) -> None:
    pose[seg] = np.asarray(pose.get(seg, np.zeros(3)), np.float64) + k * np.asarray(rv, np.float64)


def blend(a: dict, b: dict, w: float) -> dict:
    keys = set(a) | set(b)
    return {k: (1 - w) * np.asarray(a.get(k, np.zeros(3)), np.float64) + w * np.asarray(b.get(k, np.zeros(3)), np.float64)
            for k in keys}


def motion_pose(t: float, gait=None) -> dict:
    """Pose at time t (s) into the motion phase. ``gait(t) -> pose dict`` drives the walking legs
    (a retargeted recording); None uses a procedural walk."""
    p: dict = {}
    # 0-1.2 s: scanning pose -> relaxed arms
    base = blend(SCAN_POSE, RELAXED, smoothstep(t / 1.2))
    for k, v in base.items():
        _add(p, k, v)
    # 1-5 s: elbows bend (alternating), arms a little forward
    w = window(t, 1.0, 5.0)
    if w:
        fl = 0.5 * (1 - math.cos(2 * math.pi * (t - 1.0) / 1.6))
        fr = 0.5 * (1 - math.cos(2 * math.pi * (t - 1.8) / 1.6))
        _add(p, "ElbowLeft", [-math.radians(110) * fl, 0, 0], w)
        _add(p, "ElbowRight", [-math.radians(110) * fr, 0, 0], w)
        _add(p, "ShoulderLeft", [-math.radians(20), 0, 0], w)
        _add(p, "ShoulderRight", [-math.radians(20), 0, 0], w)
    # 5-9 s: shoulders: left arm up sideways and down; right hand behind the back
    w = window(t, 5.0, 9.0)
    if w:
        a = 0.5 * (1 - math.cos(2 * math.pi * (t - 5.0) / 2.0))
        _add(p, "ShoulderLeft", [0, 0, math.radians(110) * a], w)
        _add(p, "ShoulderRight", [math.radians(30), 0, math.radians(10)], w)
        _add(p, "ElbowRight", BEHIND_BACK_ELBOW_R, w)
    # 9-13 s: spine bends forward and sideways, neck nods, head turns
    w = window(t, 9.0, 13.0)
    if w:
        ph = 2 * math.pi * (t - 9.0) / 4.0
        _add(p, "SpineMid", [math.radians(30) * 0.5 * (1 - math.cos(ph)), 0, math.radians(15) * math.sin(ph)], w)
        _add(p, "Neck", [math.radians(25) * math.sin(2 * ph), 0, 0], w)
        _add(p, "Head", [0, math.radians(40) * math.sin(ph), 0], w)
    # 12.5-15.5 s: torso twist, arms out a bit
    w = window(t, 12.5, 15.5)
    if w:
        ph = 2 * math.pi * (t - 12.5) / 1.5
        _add(p, "SpineMid", [0, math.radians(35) * math.sin(ph), 0], w)
        _add(p, "ShoulderLeft", [0, 0, math.radians(25)], w)
        _add(p, "ShoulderRight", [0, 0, -math.radians(25)], w)
    # 15-17.5 s: knee bends (a half squat, twice)
    w = window(t, 15.0, 17.5)
    if w:
        q = 0.5 * (1 - math.cos(2 * math.pi * (t - 15.0) / 1.25))
        for s in ("Left", "Right"):
            _add(p, f"Hip{s}", [-math.radians(55) * q, 0, 0], w)
            _add(p, f"Knee{s}", [math.radians(95) * q, 0, 0], w)
            _add(p, f"Ankle{s}", [-math.radians(40) * q, 0, 0], w)
        _add(p, "SpineMid", [math.radians(20) * q, 0, 0], w)
        _add(p, "ShoulderLeft", [-math.radians(60) * q, 0, 0], w)
        _add(p, "ShoulderRight", [-math.radians(60) * q, 0, 0], w)
    # 17-21 s: walking in place with arm swing
    w = window(t, 17.0, 21.5)
    if w:
        g = gait(t - 17.0) if gait is not None else procedural_gait(t - 17.0)
        for k, v in g.items():
            _add(p, k, v, w)
    return p


def procedural_gait(t: float, period_s: float = 1.1) -> dict:
    """Walking in place: hips flex, knees lift, arms swing in opposition."""
    ph = 2 * math.pi * t / period_s
    p: dict = {}
    for s, off in (("Left", 0.0), ("Right", math.pi)):
        lift = max(0.0, math.sin(ph + off))
        _add(p, f"Hip{s}", [-math.radians(40) * lift, 0, 0])
        _add(p, f"Knee{s}", [math.radians(70) * lift, 0, 0])
        _add(p, f"Ankle{s}", [-math.radians(15) * lift, 0, 0])
        _add(p, f"Shoulder{s}", [math.radians(25) * math.sin(ph + off), 0, 0])
        _add(p, f"Elbow{s}", [-math.radians(25), 0, 0])
    return p


def session_state(session: str, t: float, gait=None) -> tuple[dict, float, str, str]:
    """(pose, yaw_rad, phase name, facing) at time t seconds into the session.

    yaw 0 = facing the camera; pi = facing away."""
    ph = phases(session)
    t = min(max(t, 0.0), ph[-1][2])
    for i, (name, t0, t1, facing) in enumerate(ph):
        if t <= t1 or i == len(ph) - 1:
            break
    # yaw: front phases 0, back phases pi, turns interpolate between neighbours
    def yaw_of(k):
        return 0.0 if ph[k][0] in ("front", "motion") else math.pi

    if name == "turn":
        a = yaw_of(i - 1) if i > 0 else 0.0
        b = yaw_of(i + 1) if i + 1 < len(ph) else math.pi - a
        x = smoothstep((t - t0) / (t1 - t0))
        # always turn to the person's left (a full circle over the session)
        if b < a:
            b += 2 * math.pi
        yaw = a + (b - a) * x
        c = math.cos(yaw)
        facing = "towards" if c > math.cos(math.radians(45)) else "away" if c < -math.cos(math.radians(45)) else "side"
        return dict(SCAN_POSE), yaw, name, facing
    if name == "motion":
        return motion_pose(t - t0, gait), 0.0, name, facing
    return dict(SCAN_POSE), yaw_of(i), name, facing
