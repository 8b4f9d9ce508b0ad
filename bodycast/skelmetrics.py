"""Errors of a decoded skeleton frame against its float input (:mod:`bodycast.skelcodec`): what
the skeleton benchmark reports and the codec's tests bound. Not on any per-frame path.

A body is a ``body.json`` field map (``position_m`` (25, 3) metres, ``orientation_xyzw`` (25, 4),
``has_orientation``); a decoded frame is :meth:`bodycast.skelcodec.Decoder.decode`'s dict (its
``swing_from_bone`` (25,) bool marks the twist-mode joints).
"""
from __future__ import annotations

import numpy as np

from .rotations import qmul, rotation_error_deg, shortest_arc, y_axis1
from .skeleton import N_JOINTS


def errors(body: dict, decoded: dict) -> dict:
    """Largest errors of one decoded frame against its float input: ``joint_mm``; ``rotation_deg``
    on what is sent (twist joints: the twist error, i.e. the rotation error once the input's +Y is
    carried onto the decoded +Y by the shortest arc; full joints: the whole rotation error);
    ``rotation_full_deg``: the whole rotation error of every live joint against the input (twist
    joints add the decoded bone direction's own error). Rotation figures are 0 without
    orientations."""
    pe = float(np.linalg.norm(np.asarray(body["position_m"], np.float64) - decoded["position_m"], axis=1).max() * 1000)
    sent = full = 0.0
    if body.get("has_orientation"):
        q = np.asarray(body["orientation_xyzw"], np.float64)
        live = np.linalg.norm(q, axis=1) >= 0.5
        if live.any():
            d = decoded["orientation_xyzw"].astype(np.float64)
            full = float(rotation_error_deg(q[live], d[live]).max())
            aligned = q.copy()
            for j in np.flatnonzero(decoded.get("swing_from_bone", np.zeros(N_JOINTS, bool)) & live):
                aligned[j] = _align_y(q[j] / np.linalg.norm(q[j]), d[j])
            sent = float(rotation_error_deg(aligned[live], d[live]).max())
    return {"joint_mm": pe, "rotation_deg": sent, "rotation_full_deg": full}


def _align_y(q: np.ndarray, target: np.ndarray) -> np.ndarray:
    """q (4,) premultiplied by the shortest arc that takes its +Y onto target's +Y."""
    return qmul(shortest_arc(np.array(y_axis1(q)), np.array(y_axis1(target / np.linalg.norm(target)))), q)


def max_errors(body: dict, decoded: dict) -> tuple[float, float]:
    """(max joint position error in mm, max rotation error in degrees on what is sent; 0 without
    orientations) of one decoded frame against its float input (:func:`errors`)."""
    e = errors(body, decoded)
    return e["joint_mm"], e["rotation_deg"]
