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
``sqrt(lam / alpha)`` rings and the surface is the fitted template's own. Where a vertex has no such pair but the views' surface is farther off (a body unlike any
template shape: CesiumMan's 26 cm cylinder of a head), a ray along ``n`` (out, then in; first
hit, within ``max_m``, on a face turned the same way) gives ``s`` instead, when it is over
``min_ray_m`` (below that the nearest-point pairs are the better measure: rays from the rims
meet the views' grazing rim faces) and the hit lies on this part of the body (its nearest
template vertex within ``local_m`` of ``v``: a ray from the torso under an arm meets the arm
first). The result is clipped to ``[-max_m, max_m]`` (the hands: ``max_limb_m``, the sensor
barely resolves fingers).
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


def ray_offsets(V: np.ndarray, N: np.ndarray, meshes: list, max_m: float = 0.15, local_m: float = 0.03,
                min_cos: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Posed vertices and unit normals (n, 3) + the views' surfaces (a list of (vertices (k, 3),
    faces (f, 3)), metres, the same frame) -> ((n,) float64 signed distance along the normal to
    the nearest credible hit, (n,) bool credible; see the module docstring)."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    for Vm, Fm in meshes:
        scene.add_triangles(o3d.core.Tensor(np.asarray(Vm, np.float32)), o3d.core.Tensor(np.asarray(Fm, np.uint32)))
    tree = cKDTree(V)
    best = np.full(len(V), np.inf)
    for sign in (1.0, -1.0):
        ans = scene.cast_rays(o3d.core.Tensor(np.concatenate([V, sign * N], 1).astype(np.float32)))
        t = ans["t_hit"].numpy().astype(np.float64)
        ok = np.isfinite(t) & (t < max_m)
        ok &= np.einsum("ij,ij->i", ans["primitive_normals"].numpy().astype(np.float64), N) >= min_cos
        _, j = tree.query(V + (sign * np.where(ok, t, 0.0))[:, None] * N)
        ok &= np.linalg.norm(V[j] - V, axis=1) < local_m
        better = ok & (t < np.abs(best))
        best[better] = sign * t[better]
    ok = np.isfinite(best)
    return np.where(ok, best, 0.0), ok


def displacement(V: np.ndarray, N: np.ndarray, faces: np.ndarray, P: np.ndarray, Pn: np.ndarray,
                 meshes: list | None = None, limb: np.ndarray | None = None, lam: float = 2.0, alpha: float = 0.1,
                 max_m: float = 0.15, max_limb_m: float = 0.01, min_ray_m: float = 0.025
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Posed body (V, N (n, 3), faces (F, 3)) + observed points/normals (P, Pn) and, optionally,
    the views' surfaces for the rays (see :func:`ray_offsets`) -> ((n,) float64 offsets along N,
    metres; (n,) bool vertices with a credible observation). ``limb`` (n,) bool marks the hands
    (smaller bound)."""
    s, cred = observed_offsets(V, N, P, Pn)
    if meshes:
        sr, cr = ray_offsets(V, N, meshes, max_m)
        far = cr & ~cred & (np.abs(sr) > min_ray_m)
        s, cred = np.where(far, sr, s), cred | far
    L = graph_laplacian(len(V), faces)
    c = cred.astype(np.float64)
    A = sparse.diags(c + alpha * (1.0 - c)) + lam * L
    d = spsolve(A.tocsc(), cred * s)
    bound = np.full(len(V), max_m)
    if limb is not None:
        bound[limb] = max_limb_m
    return np.clip(d, -bound, bound), cred
