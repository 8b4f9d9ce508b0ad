"""Posing the template on a skeleton: linear blend skinning with the template's 25 Kinect influences.

The template's rest joints (template frame, metres) and a capture's joints (camera space, metres)
each get their bone frames from :func:`bodycast.bone_frames.bone_rotations` (the viewer's own
function). Bone ``j``'s transform takes a rest point ``x`` to::

    M_j x = c_j + Rp_j diag(1, s_j, 1) Rb_j^T (x - J_j)

(``J``/``Rb`` rest joint and frame, ``c``/``Rp`` the capture's, ``s_j`` a stretch along the bone:
rigs place their joints differently, so a person's bones need not have the template's lengths;
``s = 1`` is :func:`bodycast.bone_frames.skin_matrices`' rigid transform). Every joint lands
exactly on the capture's joint, every bone turns onto the capture's bone direction. The
transform itself lives in the floor (:func:`bodycast.template_body.pose_matrices`): a receiver
rebuilds the body from the compact wire form with it.
"""
from __future__ import annotations

import numpy as np

from bodycast.bone_frames import bone_rotations
from bodycast.rotations import quat_to_mat
from bodycast.skinning import lbs
from bodycast.template_body import pose_matrices

__all__ = ["frames", "pose_matrices", "posed"]


def frames(rest_joints_m: np.ndarray, rot_xyzw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """-> ((25, 3, 3) rest bone frames, (25, 3, 3) target bone frames), columns X, Y, Z."""
    return quat_to_mat(bone_rotations(rest_joints_m)), quat_to_mat(np.asarray(rot_xyzw, np.float64))


def posed(rest_m: np.ndarray, skin_joints: np.ndarray, skin_weights: np.ndarray, M: np.ndarray) -> np.ndarray:
    """(N, 3) rest vertices -> (N, 3) float64 posed vertices (LBS with (25, 4, 4) ``M``)."""
    return lbs(rest_m, skin_joints.astype(np.int64), skin_weights, M).astype(np.float64)
