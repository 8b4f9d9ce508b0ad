"""Kinect v2 joint orientations from joint positions.

The convention (:mod:`bodycast.skeleton`, ``services/sensor/synthetic/rig.py``, checked on the
real Kinect recording): the orientation at joint c is the rotation of the bone that *ends* at c,
+Y along parent -> c (SpineBase: +Y towards SpineMid); +Z the body's forward direction for spine,
neck and arms, the person's outer side for knees and ankles (+X body-left for the left leg, -X
for the right); zero quaternions for the leaves (Head, hand tips, thumbs, feet).

The reference directions come from :func:`bodycast.bone_frames.bone_matrices` (the torso frame from hip
and shoulder lines, limb frames carried along by minimal rotations, the elbow / knee hinge for
the roll): the frame of the bone that starts at c's parent (for the shoulders: the chest,
SpineMid's, as SpineShoulder's leans with the neck) gives the forward (+Z) and sideways (+X)
references, orthogonalised against +Y. Against the synthetic rig's own orientations this is
~3 degrees median (~0 on the spine, ~15 on the forearms, whose roll positions alone cannot fix).
"""
from __future__ import annotations

import numpy as np

from bodycast.bone_frames import bone_matrices
from bodycast.rotations import mat_to_quat
from bodycast.skeleton import INDEX, LEAVES, N_JOINTS, PARENTS

_NON_LEAF = np.array([j for j in range(N_JOINTS) if j not in LEAVES])
_CARRIER = np.array([j if PARENTS[j] < 0 else int(PARENTS[j]) for j in range(N_JOINTS)])
# the shoulders hang off SpineShoulder, whose own frame leans with the neck: take the chest's (SpineMid)
_CARRIER[[INDEX["ShoulderLeft"], INDEX["ShoulderRight"]]] = INDEX["SpineMid"]
#: +Z reference per joint: (axis of the carrier's frame, sign)
_ZREF = {j: (2, 1.0) for j in range(N_JOINTS)}
# bone_matrices' leg frames have +X to the person's right (the torso's -X carried down)
_ZREF.update({INDEX["KneeLeft"]: (0, -1.0), INDEX["AnkleLeft"]: (0, -1.0),
              INDEX["KneeRight"]: (0, 1.0), INDEX["AnkleRight"]: (0, 1.0)})
_AX = np.array([_ZREF[j][0] for j in range(N_JOINTS)])
_SG = np.array([_ZREF[j][1] for j in range(N_JOINTS)])


def kinect_orientations(position_m: np.ndarray) -> np.ndarray:
    """(25, 3) joints (metres, camera space) -> (25, 4) float32 xyzw Kinect orientations
    (zero rows for the leaves)."""
    P = np.asarray(position_m, np.float64)
    F = bone_matrices(P)  # (25, 3, 3), columns X, Y, Z of the bone starting at each joint
    y = P - P[np.maximum(PARENTS, 0)]
    y[0] = P[INDEX["SpineMid"]] - P[0]
    y /= np.maximum(np.linalg.norm(y, axis=1, keepdims=True), 1e-9)
    zref = F[_CARRIER, :, _AX] * _SG[:, None]  # (25, 3)
    z = zref - np.sum(zref * y, 1, keepdims=True) * y
    z /= np.maximum(np.linalg.norm(z, axis=1, keepdims=True), 1e-9)
    x = np.cross(y, z)
    R = np.stack([x, y, z], -1)
    q = np.zeros((N_JOINTS, 4), np.float32)
    q[_NON_LEAF] = mat_to_quat(R[_NON_LEAF]).astype(np.float32)
    return q
