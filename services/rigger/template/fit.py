"""Shape and bind pose of the template from a capture: target weights and bone stretches by
bounded least squares.

The template is posed on the capture's front skeleton (:mod:`.pose`: every joint on the measured
joint), so what is left to fit is the shape ``w (K,)`` in ``[0, 1]`` (:mod:`bodycast.template_body`)
and a stretch ``s_j`` along each trunk and limb bone (``[0.5, 2]``: rigs place joints differently,
e.g. CesiumMan's hips sit 15 cm lower on the body than MakeHuman's, and its Head joint at the skull's
base). With the bone frames held, a posed vertex::

    v_i = sum_j W_ij [c_j + Rp_j diag(1, s_j, 1) Rb_j^T (x_i(w) - J_j(w))]

(``x`` the rest vertex, ``J`` the rest joints, both linear in ``w``; ``c`` the capture's joints)
is linear in ``w`` for fixed ``s`` and in ``s`` for fixed ``w``; each round (ICP-like alternation)
pairs every observed point with its nearest posed template vertex (within ``max_pair_m``, normals
agreeing), then solves one bounded linear least-squares problem in both (Gauss-Newton): point-to-plane
residuals (planes of the template's vertex normals, Huber-weighted) + the bone lengths of the
capture's skeleton (rest bone vector along its direction = measured length / stretch) + a small
ridge towards the base body and a weak prior of each stretch towards the one the joints ask for (where it starts). The bone frames are
recomputed from the new rest joints before the next round.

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
_BONES = tuple((j, int(CHILD[j])) for j in (0, 1, 20, 4, 5, 6, 8, 9, 10, 12, 13, 16, 17))
#: bones that may stretch: trunk, neck + head, arms, legs (not hands and feet: their few points
#: say little, and a squashed hand is worse than a slightly long one)
STRETCH = np.array([0, 1, 20, 2, 4, 5, 8, 9, 12, 13, 16, 17])
STRETCH_BOUNDS = (0.5, 2.0)


@dataclass
class Fit:
    weights: np.ndarray  # (K,) float64 shape weights in [0, 1]
    stretch: np.ndarray  # (25,) float64 stretch along each bone (1 = the template's length)
    rest_m: np.ndarray  # (13380, 3) float64 rest body of that shape, template frame
    rest_joints_m: np.ndarray  # (25, 3) float64 its joints, template frame
    M: np.ndarray  # (25, 4, 4) float64 rest -> camera space skinning transforms
    vertices_m: np.ndarray  # (13380, 3) float64 posed body, camera space of the front view
    normals: np.ndarray  # (13380, 3) float64 its unit vertex normals
    rmse_m: float  # RMS point-to-plane residual of the last round's pairs
    pairs: int  # pairs in the last round


def _pose(t: Template, w: np.ndarray, s: np.ndarray, joints_m: np.ndarray, rot_xyzw: np.ndarray):
    full = t.blend(w)
    rest, J = full[:N_BODY], t.joint_matrix @ full
    M = pose.pose_matrices(J, joints_m, rot_xyzw, s)
    V = pose.posed(rest, t.skin_joints, t.skin_weights, M)
    return rest, J, M, V, vertex_normals(V, t.faces)


def _bone_rows(J: np.ndarray, JD: np.ndarray, joints_m: np.ndarray, s: np.ndarray, w: np.ndarray, nS: int):
    """Rows (len(_BONES), K + nS) and right-hand side of the bone-length equations
    ``u . b(w) = L / s`` (``b`` the rest bone vector, ``u`` its current direction)."""
    rows, rhs = [], []
    for j, c in _BONES:
        b = J[c] - J[j]
        u = b / max(np.linalg.norm(b), 1e-9)
        g = (JD[:, c] - JD[:, j]) @ u
        rows.append(np.concatenate([g, np.zeros(nS)]))
        rhs.append(np.linalg.norm(joints_m[c] - joints_m[j]) / s[j] - u @ b + g @ w)
    return np.array(rows), np.array(rhs)


def fit_shape(t: Template, joints_m: np.ndarray, rot_xyzw: np.ndarray, points_m: np.ndarray, normals: np.ndarray,
              rounds: int = 4, max_pair_m: float = 0.05, ridge: float = 1e-6, bone_weight: float = 0.3,
              huber_m: float = 0.01, max_points: int = 6000, seed: int = 0, stretch_prior: float = 1e-4) -> Fit:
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
    nS = len(STRETCH)
    # start from the shape the bone lengths alone ask for, then the stretches that shape still
    # misses (clipped); the neck and head start at 1 (the Head joint is where rigs disagree most:
    # mid-skull or the skull's base)
    s = np.ones(25)
    for _ in range(3):
        J0 = t.joint_matrix @ t.blend(w)
        A_b, b_b = _bone_rows(J0, JD, joints_m, s, w, nS)
        A = np.vstack([A_b[:, :K], np.sqrt(ridge * 100) * np.eye(K)])
        w = lsq_linear(A, np.concatenate([b_b, np.zeros(K)]), bounds=(0.0, 1.0), method="bvls").x
    J0 = t.joint_matrix @ t.blend(w)
    for j, c in _BONES:
        if j in STRETCH:
            s[j] = np.clip(np.linalg.norm(joints_m[c] - joints_m[j]) / max(np.linalg.norm(J0[c] - J0[j]), 1e-6),
                           *STRETCH_BOUNDS)
    s0 = s[STRETCH].copy()
    rmse, npairs = float("nan"), 0
    for r in range(rounds + 1):
        rest, J, M, V, Vn = _pose(t, w, s, joints_m, rot_xyzw)
        if r == rounds:
            break
        A_b, b_b = _bone_rows(J, JD, joints_m, s, w, nS)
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
        G = np.zeros((npairs, K + nS))  # d residual / d (w, s)
        Rb, Rp = pose.frames(J, rot_xyzw)
        col = -np.ones(25, np.int64)
        col[STRETCH] = K + np.arange(nS)
        rows_p = np.arange(npairs)
        for a in range(sj.shape[1]):
            ja = sj[i, a]
            R = M[ja, :3, :3]  # (p, 3, 3)
            diff = D[:, i] - JD[:, ja]  # (K, p, 3)
            nR = np.einsum("pc,pcd->pd", n, R)
            G[:, :K] += sw[i, a][:, None] * np.einsum("pd,kpd->pk", nR, diff)
            # d v / d s_j = W Rp_j e_y (e_y . Rb_j^T (x - J_j))
            along = np.einsum("pc,pc->p", Rb[ja][:, :, 1], rest[i] - J[ja])
            g = sw[i, a] * np.einsum("pc,pc->p", n, Rp[ja][:, :, 1]) * along
            has = col[ja] >= 0
            np.add.at(G, (rows_p[has], col[ja][has]), g[has])
        hub = np.minimum(1.0, huber_m / np.maximum(np.abs(res0), 1e-12))  # IRLS Huber weights
        sq = np.sqrt(hub)
        x0 = np.concatenate([w, s[STRETCH]])
        A_p = G * sq[:, None]
        b_p = (G @ x0 - res0) * sq
        scale = np.sqrt(bone_weight * npairs / len(_BONES))
        reg = np.sqrt(npairs) * np.concatenate([np.full(K, np.sqrt(ridge)), np.full(nS, np.sqrt(stretch_prior))])
        A = np.vstack([A_p, scale * A_b, np.diag(reg)])
        b = np.concatenate([b_p, scale * b_b, reg * np.concatenate([np.zeros(K), s0])])
        # the same minimiser with K + S rows (normal equations, Cholesky): the bounded solver's
        # cost no longer grows with the number of pairs (the priors keep A^T A positive definite)
        L = np.linalg.cholesky(A.T @ A)
        lo = np.concatenate([np.zeros(K), np.full(nS, STRETCH_BOUNDS[0])])
        hi = np.concatenate([np.ones(K), np.full(nS, STRETCH_BOUNDS[1])])
        x = lsq_linear(L.T, solve_triangular(L, A.T @ b, lower=True), bounds=(lo, hi), method="bvls").x
        w, s = x[:K], s.copy()
        s[STRETCH] = x[K:]
        rmse = float(np.sqrt(np.mean(res0 ** 2)))
    return Fit(weights=w, stretch=s, rest_m=rest, rest_joints_m=J, M=M, vertices_m=V, normals=Vn, rmse_m=rmse, pairs=npairs)
