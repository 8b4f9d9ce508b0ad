"""Posing the template on a skeleton: linear blend skinning with the template's 25 Kinect influences.

The template's rest joints (template frame, metres) and a capture's joints (camera space, metres)
each get their bone frames from :func:`bodycast.bone_frames.bone_rotations` (the viewer's own
function), and :func:`bodycast.bone_frames.skin_matrices` maps rest to capture: every joint lands
exactly on the capture's joint, every bone turns onto the capture's bone direction.
"""
from __future__ import annotations

import numpy as np

from bodycast.bone_frames import bone_rotations, skin_matrices
from bodycast.skinning import lbs


def pose_matrices(rest_joints_m: np.ndarray, joints_m: np.ndarray, rot_xyzw: np.ndarray) -> np.ndarray:
    """(25, 3) rest joints (template frame), (25, 3) target joints and (25, 4) their bone frames
    (camera space) -> (25, 4, 4) float64 skinning transforms rest -> target."""
    return skin_matrices(rest_joints_m, bone_rotations(rest_joints_m), joints_m, rot_xyzw)


def posed(rest_m: np.ndarray, skin_joints: np.ndarray, skin_weights: np.ndarray, M: np.ndarray) -> np.ndarray:
    """(N, 3) rest vertices -> (N, 3) float64 posed vertices (LBS with (25, 4, 4) ``M``)."""
    return lbs(rest_m, skin_joints.astype(np.int64), skin_weights, M).astype(np.float64)


def blended_rotations(skin_joints: np.ndarray, skin_weights: np.ndarray, M: np.ndarray) -> np.ndarray:
    """(N, 3, 3) float64: each vertex's weighted sum of its influences' rotations (the linear part
    of its LBS transform; how a rest-frame offset at the vertex moves when posed)."""
    R = M[:, :3, :3]
    return np.einsum("nk,nkij->nij", skin_weights.astype(np.float64), R[skin_joints.astype(np.int64)])
