"""Skinning: linear blend (LBS) and dual quaternion (DQS), vectorised over vertices.

Inputs everywhere: rest vertices ``(N, 3) float32`` metres, ``joints (N, K) int`` and
``weights (N, K) float32`` (rows sum to 1), and per-bone skinning transforms ``(B, 4, 4)``
float64 that map rest-pose points to posed points (posed_bone @ inverse(bind_bone)).
"""
from __future__ import annotations

import numpy as np


def lbs(rest: np.ndarray, joints: np.ndarray, weights: np.ndarray, mats: np.ndarray) -> np.ndarray:
    """(N, 3) rest -> (N, 3) float32 posed vertices by linear blend skinning."""
    m = mats[:, :3, :].astype(np.float32)  # (B, 3, 4)
    blended = np.einsum("nk,nkij->nij", weights.astype(np.float32), m[joints])  # (N, 3, 4)
    return np.einsum("nij,nj->ni", blended[:, :, :3], rest.astype(np.float32)) + blended[:, :, 3]


def mats_to_dual_quats(mats: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(B, 4, 4) rigid transforms -> real (B, 4) and dual (B, 4) quaternions, (w, x, y, z)."""
    R = mats[:, :3, :3]
    t = mats[:, :3, 3]
    q = rot_to_quat_wxyz(R)
    tq = np.concatenate([np.zeros((len(t), 1)), t], 1)
    d = 0.5 * quat_mul_wxyz(tq, q)
    return q, d


def dqs(rest: np.ndarray, joints: np.ndarray, weights: np.ndarray, mats: np.ndarray) -> np.ndarray:
    """(N, 3) rest -> (N, 3) float32 posed vertices by dual quaternion skinning (rigid bones)."""
    q, d = mats_to_dual_quats(mats)
    qj, dj = q[joints], d[joints]  # (N, K, 4)
    # Keep every influence in the hemisphere of the strongest one (antipodality).
    sign = np.sign(np.einsum("nki,ni->nk", qj, qj[:, 0]))
    sign[sign == 0] = 1
    w = weights * sign
    b0 = np.einsum("nk,nki->ni", w, qj)
    be = np.einsum("nk,nki->ni", w, dj)
    n = np.linalg.norm(b0, axis=1, keepdims=True)
    b0, be = b0 / n, be / n
    w0, v0 = b0[:, :1], b0[:, 1:]
    we, ve = be[:, :1], be[:, 1:]
    p = rest.astype(np.float64)
    rot = p + 2 * np.cross(v0, np.cross(v0, p) + w0 * p)
    trans = 2 * (w0 * ve - we * v0 + np.cross(v0, ve))
    return (rot + trans).astype(np.float32)


def quat_mul_wxyz(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], -1)


def rot_to_quat_wxyz(R: np.ndarray) -> np.ndarray:
    """(B, 3, 3) rotation matrices -> (B, 4) unit quaternions (w, x, y, z), w >= 0."""
    from scipy.spatial.transform import Rotation
    xyzw = Rotation.from_matrix(R).as_quat()
    q = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], 1)
    q[q[:, 0] < 0] *= -1
    return q
