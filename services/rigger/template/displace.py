"""The displacement layer: per-vertex offsets along the normals that make the fitted body hug the views.

Each posed template vertex ``v`` (unit normal ``n``) looks for its nearest observed point ``p``
(normal ``m``); where the pair is credible (``|p - v| < max_pair_m``, normals within ~60 degrees,
``p`` within ``max_tangent_m`` of the normal line) the observed offset is the distance along
``n`` to the plane of ``p``: ``s = m.(p - v) / m.n``. The layer ``d (N,)`` metres solves::

    (C + alpha (I - C) + lam L) d = C s

``C`` the diagonal of credible pairs (1, else 0), ``L`` the mesh's uniform graph Laplacian
(``D - A``, so neighbours agree: the layer is smooth, not a copy of the sensor's noise), ``alpha``
a pull to zero on the vertices without an observation only (so it biases no seen offset): where
no view saw the body (its sides, soles, under the arms) the offsets fade out over about
``sqrt(lam / alpha)`` rings and the surface is the fitted template's own. The result is clipped
to ``[-max_m, max_m]`` (hands and feet: ``max_limb_m``, the sensor barely resolves fingers).
"""
from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import spsolve
from scipy.spatial import cKDTree


def graph_laplacian(n: int, faces: np.ndarray) -> sparse.csr_matrix:
    """(n, n) uniform graph Laplacian ``D - A`` of a triangle mesh's edges (symmetric, PSD)."""
    F = np.asarray(faces, np.int64)
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    e = np.unique(np.sort(e, 1), axis=0)
    A = sparse.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    A = (A + A.T).tocsr()
    return (sparse.diags(np.asarray(A.sum(1)).ravel()) - A).tocsr()


def observed_offsets(V: np.ndarray, N: np.ndarray, P: np.ndarray, Pn: np.ndarray, max_pair_m: float = 0.04,
                     max_tangent_m: float = 0.008) -> tuple[np.ndarray, np.ndarray]:
    """Posed vertices and unit normals (N, 3), observed points and unit normals (P, 3), all metres
    in one frame -> ((N,) float64 offset along the normal, (N,) bool credible)."""
    dist, j = cKDTree(P).query(V, distance_upper_bound=max_pair_m)
    ok = np.isfinite(dist)
    s = np.zeros(len(V))
    jj = j[ok]
    d = P[jj] - V[ok]
    m = Pn[jj]
    c = np.einsum("ij,ij->i", m, N[ok])
    good = c > 0.5
    s_ok = np.einsum("ij,ij->i", m, d) / np.where(good, c, 1.0)
    tang = np.linalg.norm(d - s_ok[:, None] * N[ok], axis=1)
    good &= (tang < max_tangent_m) & (np.abs(s_ok) < max_pair_m)
    idx = np.nonzero(ok)[0]
    s[idx[good]] = s_ok[good]
    cred = np.zeros(len(V), bool)
    cred[idx[good]] = True
    return s, cred


def displacement(V: np.ndarray, N: np.ndarray, faces: np.ndarray, P: np.ndarray, Pn: np.ndarray,
                 limb: np.ndarray | None = None, lam: float = 2.0, alpha: float = 0.1, max_m: float = 0.04,
                 max_limb_m: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """Posed body (V, N (n, 3), faces (F, 3)) + observed points/normals (P, Pn) -> ((n,) float64
    offsets along N, metres; (n,) bool vertices with a credible observation). ``limb`` (n,) bool
    marks the hands and feet (smaller bound)."""
    s, cred = observed_offsets(V, N, P, Pn)
    L = graph_laplacian(len(V), faces)
    c = cred.astype(np.float64)
    A = sparse.diags(c + alpha * (1.0 - c)) + lam * L
    d = spsolve(A.tocsc(), cred * s)
    bound = np.full(len(V), max_m)
    if limb is not None:
        bound[limb] = max_limb_m
    return np.clip(d, -bound, bound), cred
