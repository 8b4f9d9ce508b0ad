"""Bone frames of the 25-joint skeleton and the skinning matrices they give (rigger <-> viewer contract).

Skin influence ``j`` (0..24, Kinect JointType order, :mod:`bodycast.skeleton`) is the rigid frame
of the bone that STARTS at joint ``j``: origin at joint ``j``, rotation = that bone's world
rotation with its +Y axis along the bone from joint ``j`` to its primary child (:data:`CHILD`).
Leaf joints (Head 3, Foot 15/19, HandTip 21/23, Thumb 22/24) carry their parent's rotation.

Frames are derived from joint positions, as the thesis did where orientations are missing or noisy:

* direction: always from the two joints (joint -> child), so the mesh follows the measured joints;
* roll (twist about the bone) from neighbouring joints:
  - torso: SpineBase from the hip line, SpineShoulder and Neck from the shoulder line, SpineMid from
    their mean; the torso frame has +X to the person's left, +Y up the spine, +Z forward;
  - limbs: the parent frame is carried to the bone by the minimal rotation (parallel transport),
    starting from a reference frame that points the limb sideways (arms) or down (legs), so the
    transport is only singular for a limb pointing into the body;
  - upper arm and thigh: the elbow / knee hinge axis (plane of the three joints), blended in by
    how bent the joint is (no cue when straight, full at >= 50 degrees);
  (the thumbs are not used: on the real recording they added up to 80 degrees of frame-to-frame
  forearm roll noise);
* Kinect joint orientations, when ``has_orientation``: the Kinect SDK stores at joint ``c`` the
  rotation of the bone ending at ``c`` (its +Y axis is exactly parent -> c; measured on the real
  recording), i.e. the rotation of our bone ``j = parent(c)``. Its roll is used only where it is
  trustworthy: the quaternion is a unit quaternion, its +Y agrees with the measured bone direction
  (weight 1 under 20 degrees, 0 over 35 degrees) and its twist relative to the neighbour-derived
  frame, after the SDK's fixed per-bone offset (:data:`KINECT_TWIST_OFFSET_DEG`), is within
  +-60 degrees (falling to weight 0 at +-100: the SDK's ~180 degree flips are rejected). The blend
  is continuous in every input, so a smooth joint sequence gives a smooth twist sequence.

Everything is vectorised over optional leading batch dimensions (a whole recording in one call)
and deterministic; one frame costs ~0.7 ms (``bodycast bench viewer``: bone_frames_ms). Rolls are
accumulated per bone and applied once at the end (a roll of a limb's root carries to every bone
transported below it). Quaternions are (x, y, z, w) like the Kinect SDK and scipy.

Note: the Kinect orientation convention used here (orientation at joint c = bone ending at c) is
what the real recording shows; :mod:`bodycast.skeleton`'s docstring says "starts at".
"""
from __future__ import annotations

import numpy as np

from .rotations import axis_angle_to_mat, mat_to_quat, quat_to_mat
from .skeleton import INDEX, LEAVES, N_JOINTS, PARENTS, TOPO_ORDER

#: (25,) primary child of each joint: the bone starting at j ends there (leaves: -1).
CHILD = np.full(N_JOINTS, -1, np.int64)
for _j, _c in {"SpineBase": "SpineMid", "SpineMid": "SpineShoulder", "SpineShoulder": "Neck", "Neck": "Head",
               "ShoulderLeft": "ElbowLeft", "ElbowLeft": "WristLeft", "WristLeft": "HandLeft", "HandLeft": "HandTipLeft",
               "ShoulderRight": "ElbowRight", "ElbowRight": "WristRight", "WristRight": "HandRight",
               "HandRight": "HandTipRight", "HipLeft": "KneeLeft", "KneeLeft": "AnkleLeft", "AnkleLeft": "FootLeft",
               "HipRight": "KneeRight", "KneeRight": "AnkleRight", "AnkleRight": "FootRight"}.items():
    CHILD[INDEX[_j]] = INDEX[_c]
_I = INDEX

#: Fixed roll offset (degrees) of the Kinect SDK's bone frame relative to this module's
#: neighbour-derived frame, per bone j (the SDK orientation stored at CHILD[j]). Measured as the
#: circular median over the real recording shared/data/kinect2-skeleton/recorded_skeleton.json.
KINECT_TWIST_OFFSET_DEG = np.zeros(N_JOINTS)
KINECT_TWIST_OFFSET_DEG[[0, 1, 20, 4, 5, 6, 8, 9, 10, 12, 13, 16, 17]] = (-2, -2, 0, -98, 1, -17, 105, -3, 5, -91, -77, 89, 81)
#: How much of the (trusted) Kinect roll each bone takes: full on the torso, half on upper arms,
#: thighs and hands, none on forearms and shanks (their roll follows the elbow / knee hinge; the
#: SDK's forearm roll scatters 37-43 degrees median around it on the real recording).
KINECT_ROLL_WEIGHT = np.zeros(N_JOINTS)
KINECT_ROLL_WEIGHT[[0, 1, 20]] = 1.0
KINECT_ROLL_WEIGHT[[4, 8, 12, 16, 6, 10]] = 0.5  # order matters: see _KINECT_A / _KINECT_B

EPS = 1e-9


# ---------------------------------------------------------------- frame helpers (batched)
def _norm(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, EPS), n[..., 0]


def _frame(y: np.ndarray, lat: np.ndarray) -> np.ndarray:
    """Unit +Y (..., 3) and a lateral reference (..., 3) -> (..., 3, 3) rotation, columns X, Y, Z."""
    x = lat - np.sum(lat * y, -1, keepdims=True) * y
    x, _ = _norm(x)
    z = _cross(x, y)
    return np.stack([x, y, z], -1)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(..., 3) x (..., 3) (np.cross without its per-call overhead)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _swing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Minimal rotation (..., 3, 3) taking unit vector a to unit vector b (antiparallel: about a
    deterministic perpendicular axis)."""
    v = _cross(a, b)
    c = np.sum(a * b, -1)
    s = np.linalg.norm(v, axis=-1)
    # perpendicular fallback axis for a ~ -b
    alt = _cross(a, np.where(np.abs(a[..., :1]) < 0.9, [1.0, 0, 0], [0, 1.0, 0]))
    axis = np.where((s > 1e-9)[..., None], v, alt)
    axis, _ = _norm(axis)
    return axis_angle_to_mat(axis, np.arctan2(s, c))


def _twist_angle(y: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Signed angle (...) about unit axis y from a to b (both projected perpendicular to y)."""
    a = a - np.sum(a * y, -1, keepdims=True) * y
    b = b - np.sum(b * y, -1, keepdims=True) * y
    return np.arctan2(np.sum(_cross(a, b) * y, -1), np.sum(a * b, -1))


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def _smooth(x, lo, hi):
    """0 at x <= lo, 1 at x >= hi (lo > hi allowed: reversed), C1 smoothstep between."""
    t = np.clip((x - lo) / (hi - lo), 0.0, 1.0)
    return t * t * (3 - 2 * t)


# ---------------------------------------------------------------- bone frames
# Limbs level by level, all four at once: (left arm, right arm, left leg, right leg) roots, then
# the next bone down each (arms have four bones: upper arm, forearm, wrist->hand, hand->tip).
_L0, _L1, _L2, _L3 = (np.array(lv) for lv in ((4, 8, 12, 16), (5, 9, 13, 17), (6, 10, 14, 18), (7, 11)))
_TORSO = np.array([0, 1, 20, 2])
_HAS_CHILD = np.flatnonzero(CHILD >= 0)
_HINGE_SIGN = np.array([1.0, 1.0, -1.0, -1.0])  # elbows flex forward, knees backward
_KINECT_A = np.array([0, 1, 20, 4, 8, 12, 16])  # first pass (torso, limb roots), then the hands
_KINECT_B = np.array([6, 10])
_LEAVES = np.array(LEAVES)
_LINE_A = np.array([INDEX["HipLeft"], INDEX["ShoulderLeft"]])
_LINE_B = np.array([INDEX["HipRight"], INDEX["ShoulderRight"]])
_LEAF_PARENTS = PARENTS[_LEAVES].astype(np.int64)


def _chain_add(tw, theta):
    """tw (..., 25) += a per-limb roll theta (..., 4) on every bone of each limb (transport is
    twist-equivariant, so a roll of a limb root carries unchanged to every bone below it)."""
    for lv in (_L0, _L1, _L2):
        tw[..., lv] += theta
    tw[..., _L3] += theta[..., :2]


def _rolled_x(R, idx, t):
    """X axes (..., len(idx), 3) of frames R[..., idx] after a roll t about their own +Y."""
    F = R[..., idx, :, :]
    c, s = np.cos(t)[..., None], np.sin(t)[..., None]
    return c * F[..., 0] - s * F[..., 2]


def bone_matrices(position_m: np.ndarray, orientation_xyzw: np.ndarray | None = None,
                  has_orientation: bool = False, rest: np.ndarray | None = None) -> np.ndarray:
    """Bone frames as rotation matrices.

    position_m: (..., 25, 3) joints, metres, camera space. orientation_xyzw: (..., 25, 4) Kinect
    joint orientations or None. rest: optional (25, 4) xyzw bind rotations (BodyModel.bind_rotation_xyzw):
    a bone shorter than 1 mm keeps its bind rotation relative to its parent instead of a made-up one.
    Returns (..., 25, 3, 3) float64 world rotations, columns = the bone's X, Y, Z axes.
    """
    P = np.asarray(position_m, np.float64)
    batch = P.shape[:-2]
    R = np.zeros((*batch, N_JOINTS, 3, 3))
    Y = np.zeros((*batch, N_JOINTS, 3))
    Y[..., _HAS_CHILD, :], length = _norm(P[..., CHILD[_HAS_CHILD], :] - P[..., _HAS_CHILD, :])
    lines, _ = _norm(P[..., _LINE_A, :] - P[..., _LINE_B, :])  # hip line, shoulder line: to the left
    hip, sho = lines[..., 0, :], lines[..., 1, :]
    mid, _ = _norm(hip + sho)
    # ---- torso: +Y up the bone, +X towards the hip / shoulder line's left end, +Z forward
    R[..., _TORSO, :, :] = _frame(Y[..., _TORSO, :], np.stack([hip, mid, sho, sho], -2))
    # ---- limbs: reference frames pointing the limb sideways (arms) / down (legs), then transport
    S, B = R[..., 20, :, :], R[..., 0, :, :]
    ref = np.stack([np.stack([-S[..., 1], S[..., 0], S[..., 2]], -1), np.stack([S[..., 1], -S[..., 0], S[..., 2]], -1),
                    np.stack([-B[..., 0], -B[..., 1], B[..., 2]], -1), np.stack([-B[..., 0], -B[..., 1], B[..., 2]], -1)], -3)
    parent = ref
    for lv in (_L0, _L1, _L2, _L3):
        parent = parent[..., :len(lv), :, :]
        R[..., lv, :, :] = _swing(parent[..., :, 1], Y[..., lv, :]) @ parent
        parent = R[..., lv, :, :]
    # rolls about each bone's own +Y are accumulated here and applied once at the end
    tw = np.zeros((*batch, N_JOINTS))
    # ---- hinge cue: the elbow / knee plane gives the upper arm's / thigh's roll when bent
    yu, yl = Y[..., _L0, :], Y[..., _L1, :]
    h = _cross(yu, yl)
    bend = np.degrees(np.arctan2(np.linalg.norm(h, axis=-1), np.sum(yu * yl, -1)))
    theta = _twist_angle(yu, _HINGE_SIGN[:, None] * R[..., _L0, :, :][..., 0], h)
    w = _smooth(bend, 20.0, 50.0) * _smooth(np.degrees(np.abs(theta)), 150.0, 100.0)  # not hyperextension
    _chain_add(tw, w * theta)
    # ---- Kinect roll where trustworthy
    if has_orientation and orientation_xyzw is not None:
        Q = np.asarray(orientation_xyzw, np.float64)
        qn = np.linalg.norm(Q, axis=-1)
        for js in (_KINECT_A, _KINECT_B):
            c = CHILD[js]
            K = quat_to_mat(np.where((qn[..., c] > EPS)[..., None], Q[..., c, :], [0, 0, 0, 1.0]))
            yj = Y[..., js, :]
            dev = np.degrees(np.arccos(np.clip(np.sum(K[..., 1] * yj, -1), -1, 1)))
            theta = _wrap(_twist_angle(yj, _rolled_x(R, js, tw[..., js]), K[..., 0])
                          - np.radians(KINECT_TWIST_OFFSET_DEG[js]))
            w = (KINECT_ROLL_WEIGHT[js] * _smooth(np.abs(qn[..., c] - 1.0), 0.1, 0.02) * _smooth(dev, 35.0, 20.0)
                 * _smooth(np.degrees(np.abs(theta)), 100.0, 60.0)) * theta
            if js is _KINECT_A:
                tw[..., js[:3]] += w[..., :3]
                _chain_add(tw, w[..., 3:])
            else:
                tw[..., _L2[:2]] += w
                tw[..., _L3] += w
    R[..., _HAS_CHILD, :, :] = axis_angle_to_mat(Y[..., _HAS_CHILD, :], tw[..., _HAS_CHILD]) @ R[..., _HAS_CHILD, :, :]
    # ---- degenerate bones keep their bind rotation relative to the parent (parents first)
    bad = length < 1e-3
    if rest is not None and np.any(bad):
        Rr = quat_to_mat(np.asarray(rest, np.float64))
        anybad = np.any(bad.reshape(-1, len(_HAS_CHILD)), 0)
        for j in TOPO_ORDER:
            k = np.searchsorted(_HAS_CHILD, j)
            if PARENTS[j] >= 0 and CHILD[j] >= 0 and anybad[k]:
                p = int(PARENTS[j])
                alt = R[..., p, :, :] @ Rr[p].T @ Rr[j]
                R[..., j, :, :] = np.where(bad[..., k, None, None], alt, R[..., j, :, :])
    # ---- leaves: parent's rotation
    R[..., _LEAVES, :, :] = R[..., _LEAF_PARENTS, :, :]
    return R


def bone_rotations(position_m: np.ndarray, orientation_xyzw: np.ndarray | None = None,
                   has_orientation: bool = False, rest: np.ndarray | None = None) -> np.ndarray:
    """(..., 25, 3) joints (metres, camera space) [+ (..., 25, 4) Kinect orientations] ->
    (..., 25, 4) float64 xyzw world rotation of each bone frame (see module docstring)."""
    return mat_to_quat(bone_matrices(position_m, orientation_xyzw, has_orientation, rest))


def skin_matrices(bind_joints_m: np.ndarray, bind_rot_xyzw: np.ndarray, pose_joints_m: np.ndarray,
                  pose_rot_xyzw: np.ndarray) -> np.ndarray:
    """Per-bone skinning transforms for :func:`bodycast.skinning.lbs` / ``dqs``.

    bind_joints_m (25, 3) and bind_rot_xyzw (25, 4): bind pose; pose_joints_m (..., 25, 3),
    pose_rot_xyzw (..., 25, 4): current pose (metres, same camera space).
    Returns (..., 25, 4, 4) float64: ``M_j = T(p_j) R_j R_bind_j^T T(-b_j)`` (maps bind-pose points
    rigidly attached to bone j to their posed position).
    """
    Rb = quat_to_mat(bind_rot_xyzw)
    Rp = quat_to_mat(pose_rot_xyzw)
    Rrel = Rp @ np.swapaxes(Rb, -1, -2)
    b = np.asarray(bind_joints_m, np.float64)
    p = np.asarray(pose_joints_m, np.float64)
    M = np.zeros((*Rrel.shape[:-2], 4, 4))
    M[..., :3, :3] = Rrel
    M[..., :3, 3] = p - np.einsum("...ij,...j->...i", Rrel, b)
    M[..., 3, 3] = 1.0
    return M
