"""Shape and bind pose of the template from a capture: target weights by bounded least squares.

The template is posed on the capture's front skeleton (:mod:`.pose`: every joint on the measured
joint), so what is left to fit is the shape ``w (K,)`` in ``[0, 1]`` (:mod:`bodycast.template_body`).
With the bone rotations held, a posed vertex is exactly linear in ``w``::

    v_i(w) = sum_j W_ij [R_j (x_i(w) - J_j(w)) + c_j]

(``x`` the rest vertex, ``J`` the rest joints, both linear in ``w``; ``c`` the capture's joints),
so each round (ICP-like alternation) pairs every observed point with its nearest posed template
vertex (within ``max_pair_m``, normals agreeing), then solves one bounded linear least-squares
problem: point-to-plane residuals (planes of the template's vertex normals, Huber-weighted) +
the bone lengths of the capture's skeleton (rest bone vector along its direction = measured
length) + a small ridge towards the base body. The rotations are recomputed from the new rest
joints before the next round.

Points: ``(P, 3)`` metres, camera space of the front view, with ``(P, 3)`` unit outward normals.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_triangular
from scipy.optimize import lsq_linear
from scipy.spatial import cKDTree

from bodycast.bone_frames import CHILD
from bodycast.mesh import vertex_normals
from bodycast.template_body import N_BODY, Template

from . import pose

#: bones whose length the fit matches (hands, fingers and feet are too short to measure well)
_BONES = tuple((j, int(CHILD[j])) for j in (0, 1, 20, 2, 4, 5, 6, 8, 9, 10, 12, 13, 16, 17))


@dataclass
class Fit:
    weights: np.ndarray  # (K,) float64 shape weights in [0, 1]
    rest_m: np.ndarray  # (13380, 3) float64 rest body of that shape, template frame
    rest_joints_m: np.ndarray  # (25, 3) float64 its joints, template frame
    M: np.ndarray  # (25, 4, 4) float64 rest -> camera space skinning transforms
    vertices_m: np.ndarray  # (13380, 3) float64 posed body, camera space of the front view
    normals: np.ndarray  # (13380, 3) float64 its unit vertex normals
    rmse_m: float  # RMS point-to-plane residual of the last round's pairs
    pairs: int  # pairs in the last round


def _pose(t: Template, w: np.ndarray, joints_m: np.ndarray, rot_xyzw: np.ndarray):
    full = t.blend(w)
    rest, J = full[:N_BODY], t.joint_matrix @ full
    M = pose.pose_matrices(J, joints_m, rot_xyzw)
    V = pose.posed(rest, t.skin_joints, t.skin_weights, M)
    return rest, J, M, V, vertex_normals(V, t.faces)


def fit_shape(t: Template, joints_m: np.ndarray, rot_xyzw: np.ndarray, points_m: np.ndarray, normals: np.ndarray,
              rounds: int = 4, max_pair_m: float = 0.05, ridge: float = 1e-6, bone_weight: float = 0.3,
              huber_m: float = 0.01, max_points: int = 6000, seed: int = 0) -> Fit:
    """Capture front skeleton ((25, 3) metres camera space, (25, 4) xyzw bone frames) + observed
    points and normals (see module docstring) -> :class:`Fit`."""
    joints_m = np.asarray(joints_m, np.float64)
    P = np.asarray(points_m, np.float64)
    Pn = np.asarray(normals, np.float64)
    if len(P) > max_points:  # the shape has K unknowns: a few thousand spread points pin it
        k = np.random.default_rng(seed).choice(len(P), max_points, replace=False)
        P, Pn = P[k], Pn[k]
    K = t.n_shapes
    JD = t.joint_deltas_m  # (K, 25, 3)
    D = t.deltas_m[:, :N_BODY].astype(np.float64)
    sj, sw = t.skin_joints.astype(np.int64), t.skin_weights.astype(np.float64)
    w = np.zeros(K)
    rmse, npairs = float("nan"), 0
    for r in range(rounds + 1):
        rest, J, M, V, Vn = _pose(t, w, joints_m, rot_xyzw)
        if r == rounds:
            break
        rows, rhs = [], []
        # bone lengths: u . b(w) = L, u the current rest direction
        for j, c in _BONES:
            b = J[c] - J[j]
            u = b / max(np.linalg.norm(b), 1e-9)
            rows.append((JD[:, c] - JD[:, j]) @ u)
            rhs.append(np.linalg.norm(joints_m[c] - joints_m[j]) - u @ b + (JD[:, c] - JD[:, j]) @ u @ w)
        A_b = np.array(rows)
        b_b = np.array(rhs)
        # points -> nearest posed vertex, normals agreeing
        dist, i = cKDTree(V).query(P, distance_upper_bound=max_pair_m)
        ok = np.isfinite(dist)
        ok[ok] &= np.einsum("ij,ij->i", Pn[ok], Vn[i[ok]]) > 0.3
        i, p = i[ok], P[ok]
        npairs = len(i)
        if npairs < 50:
            break
        n = Vn[i]
        res0 = np.einsum("ij,ij->i", n, V[i] - p)  # current residual
        G = np.zeros((npairs, K))  # d residual / d w
        for a in range(sj.shape[1]):
            R = M[sj[i, a], :3, :3]  # (p, 3, 3)
            diff = D[:, i] - JD[:, sj[i, a]]  # (K, p, 3)
            nR = np.einsum("pc,pcd->pd", n, R)
            G += sw[i, a][:, None] * np.einsum("pd,kpd->pk", nR, diff)
        hub = np.minimum(1.0, huber_m / np.maximum(np.abs(res0), 1e-12))  # IRLS Huber weights
        sq = np.sqrt(hub)
        A_p = G * sq[:, None]
        b_p = (G @ w - res0) * sq
        scale = np.sqrt(bone_weight * npairs / len(_BONES))
        A = np.vstack([A_p, scale * A_b, np.sqrt(ridge * npairs) * np.eye(K)])
        b = np.concatenate([b_p, scale * b_b, np.zeros(K)])
        # the same minimiser with K rows (normal equations, Cholesky): the bounded solver's cost
        # no longer grows with the number of pairs (the ridge keeps A^T A positive definite)
        L = np.linalg.cholesky(A.T @ A)
        w = lsq_linear(L.T, solve_triangular(L, A.T @ b, lower=True), bounds=(0.0, 1.0), method="bvls").x
        rmse = float(np.sqrt(np.mean(res0 ** 2)))
    return Fit(weights=w, rest_m=rest, rest_joints_m=J, M=M, vertices_m=V, normals=Vn, rmse_m=rmse, pairs=npairs)
