"""Kinect 25-joint skeleton <-> VRM humanoid bones as the VMC protocol carries them.

VMC (the Virtual Motion Capture protocol, OSC over UDP; the message layout is
:mod:`bodycast.vmc_osc`) moves a VRM avatar by its humanoid bones, named as Unity's
``HumanBodyBones`` (``Hips``, ``LeftUpperArm``...), each with a **local** position and rotation in
**Unity's axes** (left-handed: +X right, +Y up, +Z forward, metres), relative to the bone's rest
pose: the avatar's normalized T-pose, where every bone's rotation is the identity (arms along
-X / +X, legs down, facing +Z). That is how performers (VirtualMotionCapture, VSeeFace...) send
them and marionettes (EVMC4U, VSeeFace...) apply them.

Axes. The person faces the Kinect, so their forward is the camera's -Z; their left is the
camera's -X (Kinect +X is the sensor's left). Unity position = ``M @ (camera - origin_m)`` with
``M = diag(1, 1, -1)``: the person's left stays left (a change of handedness, not a mirror image).
``origin_m`` (camera space, metres) is the point that becomes Unity's origin, on the floor in
front of the sensor. Rotations: ``R_unity = M R_camera M`` (quaternion ``(-x, -y, z, w)``).

Bones (:data:`BONES`, VRM 1.0 names in :data:`VRM_NAME`). A VRM bone's rotation turns the
segment that starts at its joint; the Kinect bone frames (:mod:`bodycast.bone_frames`, the bone
starting at joint j) give them:

=============  =====================  ===============================================
VMC bone       at Kinect joint        rotation
=============  =====================  ===============================================
Hips           SpineBase              bone SpineBase -> SpineMid (pelvis: hip line roll)
Spine          SpineMid               bone SpineMid -> SpineShoulder
Chest          1/3 up the upper back  identity (Kinect has no joint there)
UpperChest     2/3 up the upper back  identity
Neck           SpineShoulder          bone SpineShoulder -> Neck
Head           Neck                   bone Neck -> Head
Left/RightShoulder  SpineShoulder     the clavicle SpineShoulder -> Shoulder* (the least rotation
                                      from its rest direction, carried by the upper chest)
*UpperArm      Shoulder*              bone Shoulder -> Elbow
*LowerArm      Elbow*                 bone Elbow -> Wrist
*Hand          Wrist*                 bone Wrist -> Hand
*UpperLeg      Hip*                   bone Hip -> Knee
*LowerLeg      Knee*                  bone Knee -> Ankle
*Foot          Ankle*                 bone Ankle -> Foot
*Toes          Foot*                  identity (a leaf: Kinect gives no toe rotation)
=============  =====================  ===============================================

Kinect's Head, Hand*, HandTip* and Thumb* are no VRM bone's joint: they ride rigidly on the
Head and *Hand bones at their rest offsets (fingers are not sent). Pelvis and clavicle
segments are rigid in their bone too.

Rest skeleton (:class:`Rest`): a T-pose with Kinect's 25 joints, facing the camera, made from
bone lengths (:data:`DEFAULT_LENGTHS_M`, or a model's bind-pose joints with left and right
averaged). A bone's rotation sent is ``W = R_pose R_rest^T`` (its world rotation since the
T-pose) expressed relative to its VRM parent: ``local = W_parent^-1 W``. Local positions are the
rest skeleton's (``positions="rest"``: what a marionette expects from an avatar) or the measured
segments (``"measured"``: every VRM joint exactly where the camera saw it). The root
(``/VMC/Ext/Root/Pos``) is the floor point under the hips (Unity y = 0), identity rotation; the
Hips' local position carries the hip height.

:func:`kinect_orientations` gives a pose made from VMC the Kinect SDK's joint orientations, so
the performer's rolls reach bodycast.bone_frames where it trusts Kinect's.

:func:`kinect_to_vmc` and :func:`vmc_to_kinect` are inverse on every pose in the image of the
conversion (tests/test_vmc.py: joints within float32 precision, rotations within 0.01 deg); on a
real recording a rest skeleton cannot follow Kinect's frame-to-frame bone length noise (1-4 cm),
the measured positions can (the 18 joints that are VRM joints: float32 precision).
Quaternions are (x, y, z, w) as everywhere in bodycast; VMC sends them in that order too.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .bone_frames import CHILD, KINECT_TWIST_OFFSET_DEG, bone_matrices
from .rotations import axis_angle_to_mat, mat_to_quat, quat_to_mat, shortest_arc
from .skeleton import INDEX, LEAVES, MIRROR, N_JOINTS, PARENTS, TOPO_ORDER

_I = INDEX
#: Mirror of Kinect camera space into Unity's axes (and back: M is its own inverse).
M = np.diag([1.0, 1.0, -1.0])

#: The VMC bones sent and understood, parents before children (Unity HumanBodyBones names).
BONES = ("Hips", "Spine", "Chest", "UpperChest", "Neck", "Head",
         "LeftShoulder", "LeftUpperArm", "LeftLowerArm", "LeftHand",
         "RightShoulder", "RightUpperArm", "RightLowerArm", "RightHand",
         "LeftUpperLeg", "LeftLowerLeg", "LeftFoot", "LeftToes",
         "RightUpperLeg", "RightLowerLeg", "RightFoot", "RightToes")
#: VRM humanoid parent of each bone (None: the root's child).
PARENT = {"Hips": None, "Spine": "Hips", "Chest": "Spine", "UpperChest": "Chest", "Neck": "UpperChest",
          "Head": "Neck"}
for _s in ("Left", "Right"):
    PARENT.update({f"{_s}Shoulder": "UpperChest", f"{_s}UpperArm": f"{_s}Shoulder", f"{_s}LowerArm": f"{_s}UpperArm",
                   f"{_s}Hand": f"{_s}LowerArm", f"{_s}UpperLeg": "Hips", f"{_s}LowerLeg": f"{_s}UpperLeg",
                   f"{_s}Foot": f"{_s}LowerLeg", f"{_s}Toes": f"{_s}Foot"})
#: VRM 1.0 humanoid bone name of each VMC (Unity) bone name.
VRM_NAME = {b: b[0].lower() + b[1:] for b in BONES}

#: Kinect joint at each VRM bone's joint (Chest, UpperChest: on the upper back, see the docstring).
AT_JOINT = {"Hips": _I["SpineBase"], "Spine": _I["SpineMid"], "Neck": _I["SpineShoulder"], "Head": _I["Neck"]}
#: Kinect bone frame (the bone starting at that joint) giving each VRM bone's rotation.
FRAME = {"Hips": 0, "Spine": 1, "Chest": 1, "UpperChest": 1, "Neck": 20, "Head": 2}
for _s in ("Left", "Right"):
    for _b, _j in (("UpperArm", "Shoulder"), ("LowerArm", "Elbow"), ("Hand", "Wrist"), ("UpperLeg", "Hip"),
                   ("LowerLeg", "Knee"), ("Foot", "Ankle"), ("Toes", "Foot")):
        AT_JOINT[_s + _b] = _I[_j + _s]
        FRAME[_s + _b] = _I[_j + _s]
    FRAME[_s + "Toes"] = _I["Ankle" + _s]
    AT_JOINT[_s + "Shoulder"] = _I["SpineShoulder"]
#: Where Chest and UpperChest sit between SpineMid and SpineShoulder (fractions of the segment).
CHEST_AT = {"Chest": 1 / 3, "UpperChest": 2 / 3}
#: Kinect joints that are no VRM joint: joint -> (VRM bone it rides on, Kinect joint it hangs from).
ENDS = {_I["Head"]: ("Head", _I["Neck"])}
for _s in ("Left", "Right"):
    ENDS[_I["Hand" + _s]] = (_s + "Hand", _I["Wrist" + _s])
    ENDS[_I["HandTip" + _s]] = (_s + "Hand", _I["Hand" + _s])
    ENDS[_I["Thumb" + _s]] = (_s + "Hand", _I["Wrist" + _s])

#: Kinect bone (starting at joint j) -> the VMC bone whose rotation turns it (Kinect orientations
#: out of a VMC pose, :func:`kinect_orientations`); the upper back turns with the upper chest.
KINECT_BONE = {0: "Hips", 1: "UpperChest", 20: "Neck", 2: "Head"}
for _s in ("Left", "Right"):
    KINECT_BONE.update({_I["Shoulder" + _s]: _s + "UpperArm", _I["Elbow" + _s]: _s + "LowerArm",
                        _I["Wrist" + _s]: _s + "Hand", _I["Hand" + _s]: _s + "Hand", _I["Hip" + _s]: _s + "UpperLeg",
                        _I["Knee" + _s]: _s + "LowerLeg", _I["Ankle" + _s]: _s + "Foot"})

#: (25,) default bone lengths, metres: length of the segment parent(j) -> j, the symmetric medians
#: of the real Kinect v2 recording (shared/data/kinect2-skeleton/recorded_skeleton.json).
DEFAULT_LENGTHS_M = np.zeros(N_JOINTS)
for _n, _l in {"SpineMid": 0.317, "Neck": 0.074, "Head": 0.149, "ShoulderLeft": 0.162, "ElbowLeft": 0.219,
               "WristLeft": 0.216, "HandLeft": 0.05, "HipLeft": 0.078, "KneeLeft": 0.30, "AnkleLeft": 0.304,
               "FootLeft": 0.12, "SpineShoulder": 0.23, "HandTipLeft": 0.065, "ThumbLeft": 0.078}.items():
    DEFAULT_LENGTHS_M[_I[_n]] = DEFAULT_LENGTHS_M[MIRROR[_I[_n]]] = _l

# T-pose direction of each segment parent(j) -> j in camera space, the person facing the camera
# (forward = -Z), their left = -X: spine up, arms out, legs down, feet forward, thumbs forward.
_DIR = np.zeros((N_JOINTS, 3))
for _n, _d in {"SpineMid": (0, 1, 0), "SpineShoulder": (0, 1, 0), "Neck": (0, 1, 0), "Head": (0, 1, 0),
               "ShoulderLeft": (-1, 0, 0), "ElbowLeft": (-1, 0, 0), "WristLeft": (-1, 0, 0), "HandLeft": (-1, 0, 0),
               "HandTipLeft": (-1, 0, 0), "ThumbLeft": (-1, 0, -1), "HipLeft": (-1, 0, 0), "KneeLeft": (0, -1, 0),
               "AnkleLeft": (0, -1, 0), "FootLeft": (0, -0.4, -1)}.items():
    _v = np.array(_d, float) / np.linalg.norm(_d)
    _DIR[_I[_n]] = _v
    _DIR[MIRROR[_I[_n]]] = _v * [-1, 1, 1]


def _origin(origin_m) -> np.ndarray:
    return np.asarray(origin_m, np.float64).reshape(3)


def to_unity(v: np.ndarray) -> np.ndarray:
    """(..., 3) camera-space vectors -> Unity axes (a direction; positions subtract origin first)."""
    return np.asarray(v, np.float64) * [1.0, 1.0, -1.0]


def rot_to_unity(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) camera-space rotations <-> Unity-axes rotations (the map is its own inverse)."""
    return M @ R @ M


@dataclass(frozen=True)
class Rest:
    """The T-pose rest skeleton (see the module docstring).

    joints_m: (25, 3) float64 camera space, metres, SpineBase at the origin, facing the camera.
    frames: (25, 3, 3) float64 its Kinect bone frames (:func:`bodycast.bone_frames.bone_matrices`);
    frames_xyzw: (25, 4) the same as quaternions.
    head_m: VMC bone -> (3,) float64 camera-space position of its joint in the T-pose.
    hip_height_m: SpineBase above the lower foot joint (the floor under the rest pose), metres.
    """
    joints_m: np.ndarray
    frames: np.ndarray
    frames_xyzw: np.ndarray
    head_m: dict
    hip_height_m: float

    def local_position_u(self, bone: str) -> np.ndarray:
        """(3,) the bone's rest local position, Unity axes, metres (Hips: above the root)."""
        p = PARENT[bone]
        if p is None:
            return np.array([0.0, self.hip_height_m, 0.0])
        return to_unity(self.head_m[bone] - self.head_m[p])


def rest_from_lengths(lengths_m: np.ndarray) -> Rest:
    """(25,) segment lengths parent(j) -> j, metres (index 0 unused) -> the T-pose :class:`Rest`."""
    L = np.asarray(lengths_m, np.float64)
    J = np.zeros((N_JOINTS, 3))
    for j in TOPO_ORDER[1:]:
        J[j] = J[PARENTS[j]] + L[j] * _DIR[j]
    head = {b: J[AT_JOINT[b]].copy() for b in BONES if b in AT_JOINT}
    for b, f in CHEST_AT.items():
        head[b] = J[_I["SpineMid"]] + f * (J[_I["SpineShoulder"]] - J[_I["SpineMid"]])
    floor = min(J[_I["FootLeft"], 1], J[_I["FootRight"], 1])
    R = bone_matrices(J)
    return Rest(J, R, mat_to_quat(R), head, float(-floor))


def rest_from_joints(joints_m: np.ndarray) -> Rest:
    """A model's (25, 3) bind-pose joints (metres) -> the T-pose :class:`Rest` with its bone
    lengths, left and right averaged (a segment shorter than 5 mm takes its other side's length,
    or the default)."""
    J = np.asarray(joints_m, np.float64).reshape(N_JOINTS, 3)
    L = np.zeros(N_JOINTS)
    L[1:] = np.linalg.norm(J[1:] - J[PARENTS[1:]], axis=1)
    L = np.where(L < 0.005, L[MIRROR], L)  # a collapsed bone takes its other side's, or the default
    L = np.where(L < 0.005, DEFAULT_LENGTHS_M, L)
    L = 0.5 * (L + L[MIRROR])
    L[0] = 0.0
    return rest_from_lengths(L)


DEFAULT_REST = rest_from_lengths(DEFAULT_LENGTHS_M)


@dataclass
class VmcPose:
    """One frame as VMC carries it, Unity axes, metres.

    root_position: (3,) float64 root position (``/VMC/Ext/Root/Pos``), root_rotation: (4,) xyzw.
    bones: VMC bone name -> ((3,) local position, (4,) local rotation xyzw), parents' frames.
    """
    root_position: np.ndarray
    root_rotation: np.ndarray
    bones: dict = dataclasses.field(default_factory=dict)


def world_rotations(position_m: np.ndarray, rest: Rest, orientation_xyzw: np.ndarray | None = None,
                    has_orientation: bool = False) -> dict:
    """(25, 3) joints (metres, camera space) [+ Kinect orientations] -> VMC bone -> (3, 3) world
    rotation since the T-pose, camera space (``R_pose R_rest^T``; clavicles: the least rotation of
    the rest clavicle, carried by the upper chest, onto the measured one). ValueError for a
    skeleton whose joints coincide so that a bone has no frame."""
    P = np.asarray(position_m, np.float64)
    # a bone shorter than 1 mm keeps its rest rotation relative to its parent (bone_frames' rule)
    R = bone_matrices(P, orientation_xyzw, has_orientation, rest=rest.frames_xyzw)
    used = sorted(set(FRAME.values()))
    if not np.all(np.abs(np.linalg.det(R[used]) - 1.0) < 1e-3):  # coincident joints: no frame to take
        raise ValueError("degenerate skeleton: coincident joints leave a bone without a frame")
    W = {b: R[FRAME[b]] @ rest.frames[FRAME[b]].T for b in BONES if b in FRAME}
    ss = _I["SpineShoulder"]
    for s in ("Left", "Right"):
        sh = _I["Shoulder" + s]
        up = W["UpperChest"]
        W[s + "Shoulder"] = quat_to_mat(shortest_arc(up @ (rest.joints_m[sh] - rest.joints_m[ss]), P[sh] - P[ss])) @ up
    return W


def _heads(P: np.ndarray, W: dict, rest: Rest) -> dict:
    """VMC bone -> (3,) camera-space joint position of a pose (Chest, UpperChest: rest offsets
    carried by the spine)."""
    head = {b: P[AT_JOINT[b]] for b in BONES if b in AT_JOINT}
    for b in CHEST_AT:
        head[b] = P[_I["SpineMid"]] + W["Spine"] @ (rest.head_m[b] - rest.head_m["Spine"])
    return head


def kinect_to_vmc(position_m: np.ndarray, rest: Rest = DEFAULT_REST, origin_m=(0.0, -1.0, 2.5),
                  orientation_xyzw: np.ndarray | None = None, has_orientation: bool = False,
                  positions: str = "rest") -> VmcPose:
    """One Kinect body -> :class:`VmcPose`.

    position_m: (25, 3) joints, metres, camera space; orientation_xyzw (25, 4) Kinect
    orientations when ``has_orientation`` (their roll where bodycast.bone_frames trusts it).
    origin_m: camera-space point that is Unity's origin. positions: ``"rest"`` (local positions
    of the rest skeleton) or ``"measured"`` (the segments as seen). Every bone of :data:`BONES`.
    """
    if positions not in ("rest", "measured"):
        raise ValueError(f"positions={positions!r}: choose rest or measured")
    P = np.asarray(position_m, np.float64).reshape(N_JOINTS, 3)
    W = world_rotations(P, rest, orientation_xyzw, has_orientation)
    Wu = {b: rot_to_unity(w) for b, w in W.items()}
    head = _heads(P, W, rest)
    hips_u = to_unity(head["Hips"] - _origin(origin_m))
    root = np.array([hips_u[0], 0.0, hips_u[2]])
    quats = {b: q for b, q in zip(BONES, mat_to_quat(np.stack(
        [Wu[b] if PARENT[b] is None else Wu[PARENT[b]].T @ Wu[b] for b in BONES])))}
    bones = {}
    for b in BONES:
        p = PARENT[b]
        if p is None:
            lp = np.array([0.0, hips_u[1], 0.0])
        elif positions == "rest":
            lp = rest.local_position_u(b)
        else:
            lp = Wu[p].T @ to_unity(head[b] - head[p])
        bones[b] = (lp, quats[b])
    return VmcPose(root, np.array([0.0, 0.0, 0.0, 1.0]), bones)


def vmc_to_kinect(pose: VmcPose, rest: Rest = DEFAULT_REST, origin_m=(0.0, -1.0, 2.5),
                  use_positions: bool = False) -> tuple[np.ndarray, dict]:
    """:class:`VmcPose` -> ((25, 3) float64 Kinect joints, metres, camera space; VMC bone -> (3, 3)
    world rotation since the T-pose, camera space), by forward kinematics on the rest skeleton.

    A bone missing from ``pose.bones`` keeps its rest (identity local rotation). Local positions:
    the rest skeleton's (default: the joints keep the model's proportions) or, with
    ``use_positions``, the performer's where sent; the Hips' position is always the performer's
    when sent (it carries the hip height).
    """
    rr = quat_to_mat(np.asarray(pose.root_rotation, np.float64))
    sent = [pose.bones.get(b, (None, None)) for b in BONES]
    local = quat_to_mat(np.array([[0, 0, 0, 1.0] if q is None else q for _, q in sent], np.float64))  # one batch
    Wu, Hu = {}, {}
    for b, (lp, _), L in zip(BONES, sent, local):
        p = PARENT[b]
        if lp is None or (not use_positions and p is not None):
            lp = rest.local_position_u(b)
        lp = np.asarray(lp, np.float64)
        if p is None:
            Wu[b] = rr @ L
            Hu[b] = np.asarray(pose.root_position, np.float64) + rr @ lp
        else:
            Wu[b] = Wu[p] @ L
            Hu[b] = Hu[p] + Wu[p] @ lp
    W = {b: rot_to_unity(w) for b, w in Wu.items()}
    origin = _origin(origin_m)
    P = np.zeros((N_JOINTS, 3))
    for b in BONES:
        if b in AT_JOINT and not b.endswith("Shoulder"):
            P[AT_JOINT[b]] = to_unity(Hu[b]) + origin
    for j in sorted(ENDS, key=lambda j: j not in (_I["HandLeft"], _I["HandRight"])):  # Hands before HandTips
        b, k = ENDS[j]
        P[j] = P[k] + W[b] @ (rest.joints_m[j] - rest.joints_m[k])
    return P, W


def kinect_orientations(position_m: np.ndarray, world: dict, rest: Rest = DEFAULT_REST) -> np.ndarray:
    """Kinect-convention joint orientations of a pose made by :func:`vmc_to_kinect`.

    position_m: (25, 3) its joints, camera space; world: its VMC bone -> (3, 3) world rotations
    since the T-pose, camera space. Returns (25, 4) float32 xyzw: at each bone's end joint c the
    bone's frame (the rest frame turned by its VMC bone, +Y carried onto the bone by the least
    rotation) with the Kinect SDK's fixed roll offset added
    (:data:`bodycast.bone_frames.KINECT_TWIST_OFFSET_DEG`), so that bodycast.bone_frames reads back
    the performer's roll wherever it trusts Kinect's; zero rows at the leaves (Head, HandTips,
    Thumbs, Feet: Kinect gives them none), at the shoulders and hips (bone_frames reads none there)
    and for a bone of length zero.
    """
    P = np.asarray(position_m, np.float64)
    out = np.zeros((N_JOINTS, 4), np.float32)
    ends, frames = [], []
    for j, b in KINECT_BONE.items():
        if CHILD[j] in LEAVES:  # Kinect gives its leaves no orientation
            continue
        d = P[CHILD[j]] - P[j]
        if np.linalg.norm(d) < 1e-6:
            continue
        F = world[b] @ rest.frames[j]
        F = quat_to_mat(shortest_arc(F[:, 1], d)) @ F
        frames.append(axis_angle_to_mat(F[:, 1], np.radians(KINECT_TWIST_OFFSET_DEG[j])) @ F)
        ends.append(CHILD[j])
    if frames:
        out[ends] = mat_to_quat(np.stack(frames))
    return out


def parse_origin(text: str) -> tuple[float, float, float]:
    """``"x,y,z"`` (metres) -> a tuple; ValueError naming what is wrong."""
    try:
        v = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise ValueError(f"{text!r}: expected three numbers x,y,z in metres") from None
    if len(v) != 3 or not all(np.isfinite(v)):
        raise ValueError(f"{text!r}: expected three finite numbers x,y,z in metres")
    return v
