"""Bind pose of the skeleton: joint positions and bone frames of the front view.

The bone frames follow the rigger <-> viewer contract of :mod:`bodycast.bone_frames` (influence ``j`` =
the bone starting at joint ``j``, +Y along the bone, roll from neighbouring joints and trusted
Kinect orientations; leaves take their parent's rotation), computed by the same function the
viewer uses so bind and animation frames agree exactly.
"""
from __future__ import annotations

import numpy as np

from bodycast.bone_frames import bone_rotations


def bind_pose(body: dict) -> tuple[np.ndarray, np.ndarray]:
    """body.json field map -> ((25, 3) float32 joints, metres, camera space; (25, 4) float32 xyzw
    world rotation of each bone frame)."""
    p = np.asarray(body["position_m"], np.float64)
    q = bone_rotations(p, np.asarray(body["orientation_xyzw"], np.float64), bool(body.get("has_orientation", False)))
    return p.astype(np.float32), np.asarray(q, np.float32)
