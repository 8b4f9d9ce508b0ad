"""One closed surface from the two aligned views: overlap removal, screened Poisson, trimming, clean-up.

All geometry in the front frame's camera space (Kinect convention, metres). Meshes are
``(N, 3) float64/float32`` vertices and ``(F, 3) int32`` faces, counter-clockwise seen from outside.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from bodycast.mesh import outward_faces


def view_cosine(P: np.ndarray, N: np.ndarray, eye: np.ndarray) -> np.ndarray:
    """(N,) cosine between each outward normal and the direction to the camera at ``eye``."""
    d = np.asarray(eye, np.float64) - P
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    return np.einsum("ij,ij->i", N, d)


def remove_overlap(Pf, Nf, eye_f, Pb, Nb, eye_b, radius_m: float = 0.012) -> tuple[np.ndarray, np.ndarray]:
    """Along the silhouette both views see the same surface at grazing angles. Drop each point that
    has a point of the other view within ``radius_m`` seen more squarely (larger view cosine), so
    one layer of points remains. Returns boolean keep masks (front, back)."""
    cf, cb = view_cosine(Pf, Nf, eye_f), view_cosine(Pb, Nb, eye_b)
    keep_f = np.ones(len(Pf), bool)
    keep_b = np.ones(len(Pb), bool)
    tf, tb = cKDTree(Pf), cKDTree(Pb)
    gf = np.flatnonzero(cf < 0.5)  # only grazing points can overlap the other view
    gb = np.flatnonzero(cb < 0.5)
    d, j = tb.query(Pf[gf], distance_upper_bound=radius_m)
    hit = np.isfinite(d)
    hit[hit] &= (cb[j[hit]] > cf[gf[hit]]) & (np.einsum("ij,ij->i", Nf[gf[hit]], Nb[j[hit]]) > 0.3)
    keep_f[gf[hit]] = False
    d, j = tf.query(Pb[gb], distance_upper_bound=radius_m)
    hit = np.isfinite(d)
    hit[hit] &= (cf[j[hit]] >= cb[gb[hit]]) & (np.einsum("ij,ij->i", Nb[gb[hit]], Nf[j[hit]]) > 0.3)
    keep_b[gb[hit]] = False
    return keep_f, keep_b


@dataclass
class Surface:
    vertices_m: np.ndarray  # (N, 3) float64
    faces: np.ndarray  # (F, 3) int32, CCW outside
    boundary_length_m: float  # total length of open edges (0 = closed)
    holes_filled: int = 0  # boundary loops capped (the soles)


def poisson(P: np.ndarray, N: np.ndarray, depth: int = 8, threads: int = -1):
    """Screened Poisson (open3d) on (N, 3) oriented points -> (V (M, 3) float64, F (K, 3) int32, density (M,))."""
    import open3d as o3d

    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(P, np.float64)))
    pc.normals = o3d.utility.Vector3dVector(np.asarray(N, np.float64))
    mesh, dens = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(pc, depth=depth, scale=1.3,
                                                                           linear_fit=False, n_threads=threads)
    return np.asarray(mesh.vertices), np.asarray(mesh.triangles, np.int32), np.asarray(dens)


def edges_of(F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique undirected edges (E, 2) and how many faces use each (E,)."""
    e = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]).astype(np.int64), 1)
    n = int(e.max()) + 1 if len(e) else 1
    key, c = np.unique(e[:, 0] * n + e[:, 1], return_counts=True)
    return np.stack([key // n, key % n], 1), c


def boundary_length(V: np.ndarray, F: np.ndarray) -> float:
    """Total length (metres) of edges used by exactly one face."""
    if len(F) == 0:
        return 0.0
    u, c = edges_of(F)
    b = u[c == 1]
    return float(np.linalg.norm(V[b[:, 0]] - V[b[:, 1]], axis=1).sum())


def clean(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Drop degenerate, duplicate and non-manifold faces, keep the largest connected piece,
    remove unused vertices; faces keep their winding."""
    import open3d as o3d

    F = np.asarray(F, np.int64)
    F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])]
    Fs = np.sort(F, 1)
    n = int(F.max()) + 1 if len(F) else 1
    _, first = np.unique((Fs[:, 0] * n + Fs[:, 1]) * n + Fs[:, 2], return_index=True)
    F = F[np.sort(first)]
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(V), o3d.utility.Vector3iVector(F.astype(np.int32)))
    if len(F) and edges_of(F)[1].max() > 2:  # Poisson output rarely has any: skip the slow pass
        m.remove_non_manifold_edges()
    cl, n, _ = m.cluster_connected_triangles()
    cl = np.asarray(cl)
    if len(cl):
        m.remove_triangles_by_mask(cl != int(np.argmax(np.asarray(n))))
    m.remove_unreferenced_vertices()
    return np.asarray(m.vertices), np.asarray(m.triangles, np.int32)


def boundary_loops(F: np.ndarray) -> list[np.ndarray]:
    """Closed loops of open edges, each an ordered vertex array following the faces' winding
    (a loop whose walk does not close, at a non-manifold boundary vertex, is left out)."""
    F = np.asarray(F, np.int64)
    d = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    u, c = edges_of(F)
    n = int(F.max()) + 1
    key = np.minimum(d[:, 0], d[:, 1]) * n + np.maximum(d[:, 0], d[:, 1])
    half = d[np.isin(key, u[c == 1, 0] * n + u[c == 1, 1])]
    nxt: dict = {}
    bad = set()
    for a, b in half.tolist():
        if a in nxt:
            bad.add(a)
        nxt[a] = b
    loops, seen = [], set()
    for start in list(nxt):
        if start in seen or start in bad:
            continue
        loop, v = [], start
        while v not in seen and v in nxt and v not in bad:
            seen.add(v)
            loop.append(v)
            v = nxt[v]
        if v == start and len(loop) >= 3:
            loops.append(np.array(loop, np.int64))
    return loops


def fill_holes(V: np.ndarray, F: np.ndarray, max_perimeter_m: float = 1.0) -> tuple[np.ndarray, np.ndarray, int]:
    """Close every boundary loop up to ``max_perimeter_m`` long (the soles of the feet, which no
    view sees) with a fan around its centroid, wound to match the surrounding faces.
    Returns (V, F, holes filled)."""
    V = np.asarray(V, np.float64)
    F = np.asarray(F, np.int64)
    newV, newF, filled = [V], [F], 0
    nv = len(V)
    for loop in boundary_loops(F):
        per = float(np.linalg.norm(V[loop] - V[np.roll(loop, -1)], axis=1).sum())
        if per > max_perimeter_m:
            continue
        c = V[loop].mean(0)
        newV.append(c[None])
        # the faces run a -> b along the loop; the cap must run b -> a
        newF.append(np.stack([np.roll(loop, -1), loop, np.full(len(loop), nv)], 1))
        nv += 1
        filled += 1
    return np.concatenate(newV), np.concatenate(newF).astype(np.int32), filled


def rms_distance(P: np.ndarray, V: np.ndarray, F: np.ndarray) -> float:
    """RMS distance (metres) of points (N, 3) to the surface (V, F): how well one surface explains
    both views (a misaligned back view shows up here)."""
    import open3d as o3d

    s = o3d.t.geometry.RaycastingScene()
    s.add_triangles(o3d.core.Tensor(np.asarray(V, np.float32)), o3d.core.Tensor(np.asarray(F, np.uint32)))
    d = s.compute_distance(o3d.core.Tensor(np.asarray(P, np.float32))).numpy()
    return float(np.sqrt(np.mean(d.astype(np.float64) ** 2))) if len(d) else float("nan")


def reconstruct(P: np.ndarray, N: np.ndarray, depth: int = 8, trim_m: float = 0.06,
                density_quantile: float = 0.01, fill_perimeter_m: float = 1.0) -> Surface:
    """Closed surface from (N, 3) oriented observed points: screened Poisson, then trimmed where it
    is both far from the observed support (> trim_m) and of low sample density (below the given
    quantile), so the gap along the sides is bridged but spurious sheets away from the body go;
    holes the trimming opens (up to ``fill_perimeter_m`` around: the soles) are capped."""
    V, F, dens = poisson(P, N, depth)
    dist, _ = cKDTree(P).query(V)
    thr = np.quantile(dens, density_quantile)
    drop_v = (dist > trim_m) & (dens < max(thr, np.quantile(dens, 0.2))) | (dist > 3 * trim_m)
    F = F[~drop_v[F].any(1)]
    V, F = clean(V, F)
    F = outward_faces(V, F)
    filled = 0
    if fill_perimeter_m > 0:
        V, F, filled = fill_holes(V, F, fill_perimeter_m)
    return Surface(V, F.astype(np.int32), boundary_length(V, F), filled)
