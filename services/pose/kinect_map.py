"""33 lifted BlazePose landmarks -> the 25 Kinect v2 joints, with tracking states.

1. *Inside the body*: a lifted landmark is a point on the skin facing the camera; the joint
   centre lies behind it along the viewing ray by about the limb's half-thickness
   (:data:`DEPTH_M`, per landmark).
2. *Occlusion and missing depth*: along the limbs, bone lengths decide
   (:mod:`services.pose.limbs`); a torso or face landmark without depth takes the position of
   the model's own metric 3D landmarks (``world_m``) fitted to the others (rotation,
   translation, scale: Umeyama, :func:`fill_missing`) and is *inferred*.
3. *Kinect joints* (:data:`RULES`): each is ``A + alpha * (B - A) + F @ offset`` where A and B
   are means of landmarks, F the torso frame (columns: the person's left, up, forward) and
   ``offset`` metres in it (mirrored for the right side): SpineBase from the hips, SpineShoulder
   from the shoulders, SpineMid between them, Neck and Head from the shoulders towards the ears,
   hands, hand tips and thumbs from the wrist and hand landmarks, feet from heel and toe.
   The constants (and :data:`DEPTH_M`) were fitted once, by least squares, on the synthetic
   MakeHuman person's true joints (every second frame of the front and motion phases of the
   default session; ``bodycast bench pose`` measures the result on every frame, turns and back
   view included): they are proportions of one body model, not measured per person.
4. States: a joint is TRACKED (2) when every landmark it uses was measured, INFERRED (1) when
   one was inferred, NOT_TRACKED (0) when one is missing altogether (no measurement, no model).

Everything in the depth camera's space (Kinect camera space, metres).
"""
from __future__ import annotations

import numpy as np

from bodycast.skeleton import INDEX, INFERRED, N_JOINTS, NOT_TRACKED, TRACKED

from . import landmarks as L

#: (33,) metres from the skin facing the camera to the joint centre, along the viewing ray
DEPTH_M = np.full(L.N_LANDMARKS, 0.04)
DEPTH_M[[L.LEFT_SHOULDER, L.RIGHT_SHOULDER]] = 0.063
DEPTH_M[[L.LEFT_ELBOW, L.RIGHT_ELBOW]] = 0.044
DEPTH_M[[L.LEFT_WRIST, L.RIGHT_WRIST]] = 0.058
DEPTH_M[[L.LEFT_HIP, L.RIGHT_HIP]] = 0.105
DEPTH_M[[L.LEFT_KNEE, L.RIGHT_KNEE]] = 0.057
DEPTH_M[[L.LEFT_ANKLE, L.RIGHT_ANKLE]] = 0.048
DEPTH_M[[L.LEFT_THUMB, L.RIGHT_THUMB]] = 0.02
DEPTH_M[:11] = 0.09  # face landmarks: the head's centre is ~9 cm behind the face
DEPTH_M[[L.LEFT_EAR, L.RIGHT_EAR]] = 0.06

MIN_VISIBILITY = 0.5  # below: the model thinks the landmark is occluded or outside the image
PRESENT_VISIBILITY = 0.05  # below (and no model): not tracked at all

_SH = (L.LEFT_SHOULDER, L.RIGHT_SHOULDER)
_HIP = (L.LEFT_HIP, L.RIGHT_HIP)
_EARS = (L.LEFT_EAR, L.RIGHT_EAR)

# joint -> (A landmarks, B landmarks, alpha, offset (left, up, forward) metres). Left-side rules;
# the right side mirrors them (landmarks swapped, lateral offset negated).
RULES: dict[str, tuple] = {
    "SpineBase": (_HIP, _HIP, 0.0, (-0.004, 0.018, 0.002)),
    "SpineMid": (_HIP, _SH, 0.752, (-0.004, -0.135, 0.010)),
    "SpineShoulder": (_SH, _SH, 0.0, (-0.005, 0.055, -0.011)),
    "Neck": (_SH, _EARS, 0.356, (-0.002, 0.017, -0.012)),
    "Head": (_EARS, _EARS, 0.0, (0.002, 0.036, -0.059)),
    "ShoulderLeft": ((L.LEFT_SHOULDER,), (L.LEFT_SHOULDER,), 0.0, (0.008, -0.010, -0.002)),
    "ElbowLeft": ((L.LEFT_ELBOW,), (L.LEFT_ELBOW,), 0.0, (0.010, -0.015, 0.001)),
    "WristLeft": ((L.LEFT_WRIST,), (L.LEFT_WRIST,), 0.0, (0.006, 0.000, 0.002)),
    "HandLeft": ((L.LEFT_WRIST,), (L.LEFT_INDEX, L.LEFT_PINKY), 0.634, (0.007, -0.004, 0.014)),
    "HandTipLeft": ((L.LEFT_WRIST,), (L.LEFT_INDEX, L.LEFT_PINKY), 2.088, (-0.010, -0.010, 0.013)),
    "ThumbLeft": ((L.LEFT_THUMB,), (L.LEFT_THUMB,), 0.0, (-0.028, 0.012, 0.032)),
    "HipLeft": ((L.LEFT_HIP,), (L.LEFT_HIP,), 0.0, (0.013, -0.006, 0.001)),
    "KneeLeft": ((L.LEFT_KNEE,), (L.LEFT_KNEE,), 0.0, (0.005, -0.013, 0.003)),
    "AnkleLeft": ((L.LEFT_ANKLE,), (L.LEFT_ANKLE,), 0.0, (-0.004, -0.011, 0.004)),
    "FootLeft": ((L.LEFT_HEEL,), (L.LEFT_FOOT,), 0.907, (0.018, 0.006, 0.009)),
}


def _mirror_landmarks(idx: tuple) -> tuple:
    """Left landmark indices -> right ones."""
    return tuple(L.MIRROR[i] for i in idx)


def expand_rules(rules: dict = RULES) -> list[tuple]:
    """(25,) list of (A, B, alpha, offset (3,)) in JointType order, right side mirrored."""
    out = [None] * N_JOINTS
    for name, (a, b, alpha, off) in rules.items():
        out[INDEX[name]] = (a, b, float(alpha), np.asarray(off, np.float64))
        if name.endswith("Left"):
            r = name[:-4] + "Right"
            out[INDEX[r]] = (_mirror_landmarks(a), _mirror_landmarks(b), float(alpha),
                             np.asarray(off, np.float64) * [-1.0, 1.0, 1.0])
    assert all(o is not None for o in out)
    return out


_EXPANDED = expand_rules()


def inside(surface_m: np.ndarray, depth_m: np.ndarray = DEPTH_M) -> np.ndarray:
    """(33, 3) skin points (depth camera space) -> (33, 3) points pushed ``depth_m`` further
    along their viewing rays (NaN rows stay NaN)."""
    s = np.asarray(surface_m, np.float64)
    n = np.linalg.norm(s, axis=1, keepdims=True)
    return s + s / np.where(n > 0, n, 1.0) * np.asarray(depth_m)[:, None]


def umeyama(src: np.ndarray, dst: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Similarity (s, R, t) minimising |s R src + t - dst|^2 over (N, 3) point pairs (N >= 3)."""
    mu_s, mu_d = src.mean(0), dst.mean(0)
    a, b = src - mu_s, dst - mu_d
    U, S, Vt = np.linalg.svd(b.T @ a / len(src))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt)) or 1.0])
    R = U @ D @ Vt
    var = (a ** 2).sum() / len(src)
    s = float(np.trace(np.diag(S) @ D) / var) if var > 0 else 1.0
    return s, R, mu_d - s * R @ mu_s


#: BlazePose world axes (un-mirrored image: x right, y down, z away) -> Kinect camera axes
_WORLD_TO_KINECT = np.diag([-1.0, -1.0, 1.0])


def fill_missing(points_m: np.ndarray, world_m: np.ndarray | None, min_points: int = 6) -> np.ndarray:
    """(33, 3) points with NaN rows -> the NaN rows filled from the model's world landmarks
    fitted (Umeyama) to the others; unchanged when fewer than ``min_points`` are known or there
    is no model."""
    P = np.array(points_m, np.float64)
    known = np.isfinite(P).all(1)
    if world_m is None or known.all() or known.sum() < min_points:
        return P
    W = np.asarray(world_m, np.float64) @ _WORLD_TO_KINECT.T
    s, R, t = umeyama(W[known], P[known])
    P[~known] = s * W[~known] @ R.T + t
    return P


def torso_frame(P: np.ndarray) -> np.ndarray:
    """(..., 33, 3) landmarks -> (..., 3, 3) torso frame, columns: person's left, up, forward."""
    sh = P[..., L.LEFT_SHOULDER, :] - P[..., L.RIGHT_SHOULDER, :]
    hp = P[..., L.LEFT_HIP, :] - P[..., L.RIGHT_HIP, :]
    up = 0.5 * (P[..., L.LEFT_SHOULDER, :] + P[..., L.RIGHT_SHOULDER, :]) - 0.5 * (P[..., L.LEFT_HIP, :] + P[..., L.RIGHT_HIP, :])
    up = up / np.maximum(np.linalg.norm(up, axis=-1, keepdims=True), 1e-9)
    left = sh + hp
    left = left - np.sum(left * up, -1, keepdims=True) * up
    left = left / np.maximum(np.linalg.norm(left, axis=-1, keepdims=True), 1e-9)
    fwd = np.cross(left, up)
    return np.stack([left, up, fwd], -1)


def rule_matrices(rules: list[tuple]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Expanded rules -> (M (25, 33) landmark weights: ``(1 - alpha) mean(A) + alpha mean(B)``,
    O (25, 3) offsets in the torso frame, U (25, 33) bool: the landmarks each joint uses)."""
    M = np.zeros((N_JOINTS, L.N_LANDMARKS))
    O = np.zeros((N_JOINTS, 3))
    U = np.zeros((N_JOINTS, L.N_LANDMARKS), bool)
    for j, (a, b, alpha, off) in enumerate(rules):
        np.add.at(M[j], list(a), (1.0 - alpha) / len(a))
        np.add.at(M[j], list(b), alpha / len(b))
        O[j] = off
        U[j, list(set(a) | set(b))] = True
    return M, O, U


_MATRICES = rule_matrices(_EXPANDED)


def kinect_joints(P: np.ndarray, rules: list[tuple] | None = None) -> np.ndarray:
    """(33, 3) complete landmarks -> (25, 3) float64 Kinect joints (metres, same space)."""
    M, O, _ = _MATRICES if rules is None else rule_matrices(rules)
    P = np.asarray(P, np.float64)
    return M @ P + O @ torso_frame(P).T


def joint_states(measured: np.ndarray, present: np.ndarray, rules: list[tuple] | None = None) -> np.ndarray:
    """(33,) measured / present flags -> (25,) uint8 Kinect tracking states."""
    U = (_MATRICES if rules is None else rule_matrices(rules))[2]
    tracked = ~(U & ~np.asarray(measured, bool)).any(1)
    inferred = ~(U & ~np.asarray(present, bool)).any(1)
    return np.where(tracked, TRACKED, np.where(inferred, INFERRED, NOT_TRACKED)).astype(np.uint8)
