"""The Kinect v2 skeleton: 25 joints in JointType order, their hierarchy and left/right mirror.

Camera space (Kinect convention): +X to the sensor's left, +Y up, +Z away from the sensor along
its optical axis, metres. A joint's orientation (x, y, z, w) is an absolute rotation whose +Y
axis runs along the bone that ENDS at the joint (parent -> joint), as the real Kinect v2
recordings show (SpineBase, the root, points its +Y up the spine); leaf joints (Head, HandTips,
Thumbs, Feet) carry zero quaternions as the SDK gives them. bodycast.bone_frames turns these into
the per-bone frames used for skinning.
"""
from __future__ import annotations

import numpy as np

JOINTS = (
    "SpineBase", "SpineMid", "Neck", "Head",
    "ShoulderLeft", "ElbowLeft", "WristLeft", "HandLeft",
    "ShoulderRight", "ElbowRight", "WristRight", "HandRight",
    "HipLeft", "KneeLeft", "AnkleLeft", "FootLeft",
    "HipRight", "KneeRight", "AnkleRight", "FootRight",
    "SpineShoulder", "HandTipLeft", "ThumbLeft", "HandTipRight", "ThumbRight",
)
N_JOINTS = 25
#: Bodies tracked at once (Kinect v2 and Azure Kinect: six). The one home of the body limit: the
#: skeleton codec's body numbers, the skeleton-file readers, the Kinect v2 source and the
#: ``bodies`` schema's ``max_items`` (tests/test_skeleton.py checks the schema agrees).
MAX_BODIES = 6
INDEX = {n: i for i, n in enumerate(JOINTS)}

_PARENT_NAMES = {
    "SpineBase": None, "SpineMid": "SpineBase", "Neck": "SpineShoulder", "Head": "Neck",
    "ShoulderLeft": "SpineShoulder", "ElbowLeft": "ShoulderLeft", "WristLeft": "ElbowLeft", "HandLeft": "WristLeft",
    "ShoulderRight": "SpineShoulder", "ElbowRight": "ShoulderRight", "WristRight": "ElbowRight", "HandRight": "WristRight",
    "HipLeft": "SpineBase", "KneeLeft": "HipLeft", "AnkleLeft": "KneeLeft", "FootLeft": "AnkleLeft",
    "HipRight": "SpineBase", "KneeRight": "HipRight", "AnkleRight": "KneeRight", "FootRight": "AnkleRight",
    "SpineShoulder": "SpineMid", "HandTipLeft": "HandLeft", "ThumbLeft": "WristLeft",
    "HandTipRight": "HandRight", "ThumbRight": "WristRight",
}
#: (25,) int8 parent index per joint, -1 for SpineBase.
PARENTS = np.array([-1 if _PARENT_NAMES[n] is None else INDEX[_PARENT_NAMES[n]] for n in JOINTS], np.int8)
#: Joints without children: the SDK gives them zero orientations.
LEAVES = tuple(i for i in range(N_JOINTS) if i not in set(PARENTS.tolist()))
#: (25,) index of each joint's left/right counterpart (itself on the midline).
MIRROR = np.array([INDEX[n.replace("Left", "#").replace("Right", "Left").replace("#", "Right")] for n in JOINTS], np.int64)
TRACKED, INFERRED, NOT_TRACKED = 2, 1, 0


def _depth_of(j: int) -> int:
    d = 0
    while PARENTS[j] >= 0:
        j = int(PARENTS[j])
        d += 1
    return d


#: Parents listed before children (a valid order for forward kinematics).
TOPO_ORDER = tuple(sorted(range(N_JOINTS), key=_depth_of))


def children(j: int) -> list[int]:
    return [i for i in range(N_JOINTS) if PARENTS[i] == j]


def bones() -> list[tuple[int, int]]:
    """(parent, child) pairs: the 24 bones of the skeleton."""
    return [(int(PARENTS[i]), i) for i in range(N_JOINTS) if PARENTS[i] >= 0]
