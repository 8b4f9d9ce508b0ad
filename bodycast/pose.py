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
  - hand and forearm: the thumb's side of the hand axis (full twist on the hand, half on the forearm);
* Kinect joint orientations, when ``has_orientation``: the Kinect SDK stores at joint ``c`` the
  rotation of the bone ending at ``c`` (its +Y axis is exactly parent -> c; measured on the real
  recording), i.e. the rotation of our bone ``j = parent(c)``. Its roll is used only where it is
  trustworthy: the quaternion is a unit quaternion, its +Y agrees with the measured bone direction
  (weight 1 under 20 degrees, 0 over 35 degrees) and its twist relative to the neighbour-derived
  frame, after the SDK's fixed per-bone offset (:data:`KINECT_TWIST_OFFSET_DEG`), is within
  +-60 degrees (falling to weight 0 at +-100: the SDK's ~180 degree flips are rejected). The blend
  is continuous in every input, so a smooth joint sequence gives a smooth twist sequence.

Everything is vectorised over optional leading batch dimensions and deterministic.
Quaternions are (x, y, z, w) like the Kinect SDK and scipy.
"""
from __future__ import annotations

import numpy as np

from .skeleton import INDEX, LEAVES, N_JOINTS, PARENTS

#: (25,) primary child of each joint: the bone starting at j ends there (leaves: -1).
CHILD = np.full(N_JOINTS, -1, np.int64)
for _j, _c in {"SpineBase": "SpineMid", "SpineMid": "SpineShoulder", "SpineShoulder": "Neck", "Neck": "Head",
               "ShoulderLeft": "ElbowLeft", "ElbowLeft": "WristLeft", "WristLeft": "HandLeft", "HandLeft": "HandTipLeft",
               "ShoulderRight": "ElbowRight", "ElbowRight": "WristRight", "WristRight": "HandRight",
               "HandRight": "HandTipRight", "HipLeft": "KneeLeft", "KneeLeft": "AnkleLeft", "AnkleLeft": "FootLeft",
               "HipRight": "KneeRight", "KneeRight": "AnkleRight", "AnkleRight": "FootRight"}.items():
    CHILD[INDEX[_j]] = INDEX[_c]
_I = INDEX
# Limb chains (root first); processed level by level, all four limbs at once.
_ARMS = ((_I["ShoulderLeft"], _I["ElbowLeft"], _I["WristLeft"], _I["HandLeft"]),
         (_I["ShoulderRight"], _I["ElbowRight"], _I["WristRight"], _I["HandRight"]))
_LEGS = ((_I["HipLeft"], _I["KneeLeft"], _I["AnkleLeft"]), (_I["HipRight"], _I["KneeRight"], _I["AnkleRight"]))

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
KINECT_ROLL_WEIGHT[[4, 8, 12, 16, 6, 10]] = 0.5

EPS = 1e-9
#: bone j -> j and the limb bones below it (a roll of j carries down the transported chain).
_REST_OF_CHAIN = {ch[k]: ch[k:] for ch in (*_ARMS, *_LEGS) for k in range(len(ch))}


# ---------------------------------------------------------------- small rotation helpers (batched)
def _norm(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, EPS), n[..., 0]


def _frame(y: np.ndarray, lat: np.ndarray) -> np.ndarray:
    """Unit +Y (..., 3) and a lateral reference (..., 3) -> (..., 3, 3) rotation, columns X, Y, Z."""
    x = lat - np.sum(lat * y, -1, keepdims=True) * y
    x, _ = _norm(x)
    z = np.cross(x, y)
    return np.stack([x, y, z], -1)


def _axis_angle(axis: np.ndarray, ang: np.ndarray) -> np.ndarray:
    """Unit axis (..., 3), angle (...) radians -> (..., 3, 3) rotation (Rodrigues)."""
    x, y, z = np.moveaxis(axis, -1, 0)
    c, s = np.cos(ang), np.sin(ang)
    C = 1 - c
    return np.stack([np.stack([c + x * x * C, x * y * C - z * s, x * z * C + y * s], -1),
                     np.stack([y * x * C + z * s, c + y * y * C, y * z * C - x * s], -1),
                     np.stack([z * x * C - y * s, z * y * C + x * s, c + z * z * C], -1)], -2)


def _swing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Minimal rotation (..., 3, 3) taking unit vector a to unit vector b (antiparallel: about a
    deterministic perpendicular axis)."""
    v = np.cross(a, b)
    c = np.sum(a * b, -1)
    s = np.linalg.norm(v, axis=-1)
    # perpendicular fallback axis for a ~ -b
    alt = np.cross(a, np.where(np.abs(a[..., :1]) < 0.9, [1.0, 0, 0], [0, 1.0, 0]))
    axis = np.where((s > 1e-9)[..., None], v, alt)
    axis, _ = _norm(axis)
    return _axis_angle(axis, np.arctan2(s, c))


def _twist_angle(y: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Signed angle (...) about unit axis y from a to b (both projected perpendicular to y)."""
    a = a - np.sum(a * y, -1, keepdims=True) * y
    b = b - np.sum(b * y, -1, keepdims=True) * y
    return np.arctan2(np.sum(np.cross(a, b) * y, -1), np.sum(a * b, -1))


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def _smooth(x, lo, hi):
    """0 at x <= lo, 1 at x >= hi (lo > hi allowed: reversed), C1 smoothstep between."""
    t = np.clip((x - lo) / (hi - lo), 0.0, 1.0)
    return t * t * (3 - 2 * t)


def quat_to_mat(q_xyzw: np.ndarray) -> np.ndarray:
    """(..., 4) xyzw (normalised here) -> (..., 3, 3)."""
    q, _ = _norm(np.asarray(q_xyzw, np.float64))
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
                     np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
                     np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], -2)


def mat_to_quat(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations -> (..., 4) unit quaternions xyzw with w >= 0 (deterministic sign)."""
    from scipy.spatial.transform import Rotation
    shp = R.shape[:-2]
    q = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat()
    q[q[:, 3] < 0] *= -1
    return q.reshape(*shp, 4)


# ---------------------------------------------------------------- bone frames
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

    def d(a, b):  # unit direction a -> b, and length
        return _norm(P[..., b, :] - P[..., a, :])

    hip, _ = d(_I["HipRight"], _I["HipLeft"])  # person's left
    sho, _ = d(_I["ShoulderRight"], _I["ShoulderLeft"])
    mid, _ = _norm(hip + sho)
    y = {}
    length = {}
    for j in range(N_JOINTS):
        if CHILD[j] >= 0:
            y[j], length[j] = d(j, CHILD[j])
    # ---- torso
    R[..., 0, :, :] = _frame(y[0], hip)
    R[..., 1, :, :] = _frame(y[1], mid)
    R[..., 20, :, :] = _frame(y[20], sho)
    R[..., 2, :, :] = _frame(y[2], sho)
    # ---- limbs: reference frames pointing sideways (arms) / down (legs), then parallel transport
    S, B = R[..., 20, :, :], R[..., 0, :, :]
    Xs, Ys, Zs = S[..., 0], S[..., 1], S[..., 2]
    Xb, Yb, Zb = B[..., 0], B[..., 1], B[..., 2]
    ref = {_ARMS[0][0]: np.stack([-Ys, Xs, Zs], -1), _ARMS[1][0]: np.stack([Ys, -Xs, Zs], -1),
           _LEGS[0][0]: np.stack([-Xb, -Yb, Zb], -1), _LEGS[1][0]: np.stack([-Xb, -Yb, Zb], -1)}
    for chain in (*_ARMS, *_LEGS):
        parent = ref[chain[0]]
        for j in chain:
            R[..., j, :, :] = _swing(parent[..., 1], y[j]) @ parent
            parent = R[..., j, :, :]
    # ---- hinge cue for upper arms and thighs (rotate the whole chain: transport is twist-equivariant)
    for chain, sign in ((_ARMS[0], 1.0), (_ARMS[1], 1.0), (_LEGS[0], -1.0), (_LEGS[1], -1.0)):
        up, lo = chain[0], chain[1]
        h = np.cross(y[up], y[lo])
        bend = np.arctan2(np.linalg.norm(h, axis=-1), np.sum(y[up] * y[lo], -1))
        w = _smooth(np.degrees(bend), 20.0, 50.0)
        theta = _twist_angle(y[up], sign * R[..., up, :, 0], h)
        w = w * _smooth(np.degrees(np.abs(theta)), 150.0, 100.0)  # hyperextension / implausible roll
        _twist_chain(R, y, chain, w * theta)
    # ---- thumb cue for the hands (full on wrist->hand and hand->tip, half on the forearm)
    for chain, thumb in ((_ARMS[0], _I["ThumbLeft"]), (_ARMS[1], _I["ThumbRight"])):
        wr = chain[2]
        t = P[..., thumb, :] - P[..., wr, :]
        perp = t - np.sum(t * y[wr], -1, keepdims=True) * y[wr]
        w = _smooth(np.linalg.norm(perp, axis=-1), 0.01, 0.03)
        theta = _twist_angle(y[wr], R[..., wr, :, 2], perp)
        theta = w * _smooth(np.degrees(np.abs(theta)), 150.0, 100.0) * theta  # beyond pro/supination
        _twist_chain(R, y, chain[1:2], 0.5 * theta, whole=False)
        _twist_chain(R, y, chain[2:], theta)
    # ---- Kinect roll where trustworthy
    if has_orientation and orientation_xyzw is not None:
        Q = np.asarray(orientation_xyzw, np.float64)
        qn = np.linalg.norm(Q, axis=-1)
        K = quat_to_mat(np.where((qn > EPS)[..., None], Q, [0, 0, 0, 1.0]))
        for j in (0, 1, 20, *_ARMS[0][:3], *_ARMS[1][:3], *_LEGS[0][:2], *_LEGS[1][:2]):
            c = CHILD[j]
            if KINECT_ROLL_WEIGHT[j] == 0 or c in LEAVES:
                continue
            ky = K[..., c, :, 1]
            dev = np.degrees(np.arccos(np.clip(np.sum(ky * y[j], -1), -1, 1)))
            unit = _smooth(np.abs(qn[..., c] - 1.0), 0.1, 0.02)
            theta = _wrap(_twist_angle(y[j], R[..., j, :, 0], K[..., c, :, 0]) - np.radians(KINECT_TWIST_OFFSET_DEG[j]))
            w = KINECT_ROLL_WEIGHT[j] * unit * _smooth(dev, 35.0, 20.0) * _smooth(np.degrees(np.abs(theta)), 100.0, 60.0)
            _twist_chain(R, y, _REST_OF_CHAIN.get(j, (j,)), w * theta)
    # ---- degenerate bones keep their bind rotation relative to the parent
    if rest is not None:
        Rr = quat_to_mat(np.asarray(rest, np.float64))
        for j in range(N_JOINTS):
            if CHILD[j] >= 0 and PARENTS[j] >= 0:
                bad = length[j] < 1e-3
                if np.any(bad):
                    p = int(PARENTS[j])
                    alt = R[..., p, :, :] @ Rr[p].T @ Rr[j]
                    R[..., j, :, :] = np.where(bad[..., None, None], alt, R[..., j, :, :])
    # ---- leaves: parent's rotation
    for j in LEAVES:
        R[..., j, :, :] = R[..., int(PARENTS[j]), :, :]
    return R


def _twist_chain(R, y, chain, theta, whole=True):
    """Rotate the frames of ``chain`` about their own +Y by theta (...) radians, in place.
    A twist of a bone's frame carries to the transported frames below it (twist-equivariance),
    so ``whole`` rotates every bone in the chain by the same angle."""
    for j in (chain if whole else chain[:1]):
        R[..., j, :, :] = _axis_angle(y[j], theta) @ R[..., j, :, :]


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
