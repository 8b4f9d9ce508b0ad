"""Automatic skin weights for the 25-joint Kinect skeleton: bone heat diffusion on the mesh.

Skin influence ``j`` is the rigid frame of the bone that starts at joint ``j`` (bodycast.bone_frames):
the upper arm is influence ShoulderLeft/Right, the forearm Elbow, the hand Wrist (palm) and Hand
(fingers), thigh Hip, shin Knee, foot Ankle, pelvis SpineBase, chest SpineMid and SpineShoulder
(with the clavicles), neck and head Neck. Each influence is a set of segments (:func:`segments`).

Bone heat (Baran & Popović 2007): every vertex is attached to its nearest *visible* influence
(the straight line from the vertex to the bone stays inside the body; tested by ray casting on
the mesh itself), with a heat ``H = 1 / d^2``; the weights of influence ``j`` solve

    (L + M H) w_j = M H p_j

with ``L`` the cotangent Laplacian, ``M`` the lumped vertex areas and ``p_j`` the indicator of
the vertices attached to ``j``: smooth across joints, 1 deep inside a part, and independent of the
mesh resolution. One sparse factorisation (of a decimated copy) serves all influences. Then the 4
strongest are kept and renormalised.

Shapes: vertices ``(N, 3)`` metres (front camera space), faces ``(F, 3)``, joints ``(25, 3)``.
"""
from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import splu

from bodycast.bone_frames import CHILD
from bodycast.skeleton import INDEX

_I = INDEX
#: Heat constant c of H = c / d^2. Measured on the synthetic session (weight a vertex gives to
#: bones of other body parts, mean / p90; largest weight change along one edge, p99):
#: c = 1 (Pinocchio) 11.6 % / 23 %, 0.20; c = 4: 4.7 % / 11.5 %, 0.31; c = 8: 3.0 % / 7.1 %, 0.39.
HEAT = 4.0


def segments(joints_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bone segments of the influences: (S, 3) starts, (S, 3) ends (metres), (S,) influence."""
    J = np.asarray(joints_m, np.float64)
    a, b, inf = [], [], []

    def add(j0, j1, k):
        a.append(J[j0])
        b.append(J[j1])
        inf.append(k)

    for j in range(25):
        if CHILD[j] >= 0:
            add(j, CHILD[j], j)
    # pelvis and clavicles move with the spine bone they hang from
    add(_I["SpineBase"], _I["HipLeft"], _I["SpineBase"])
    add(_I["SpineBase"], _I["HipRight"], _I["SpineBase"])
    add(_I["SpineShoulder"], _I["ShoulderLeft"], _I["SpineShoulder"])
    add(_I["SpineShoulder"], _I["ShoulderRight"], _I["SpineShoulder"])
    # thumbs with the palm (their bone starts at the wrist)
    add(_I["WristLeft"], _I["ThumbLeft"], _I["WristLeft"])
    add(_I["WristRight"], _I["ThumbRight"], _I["WristRight"])
    # the top of the head: Head (a leaf: it takes the Neck's rotation)
    up = J[_I["Head"]] - J[_I["Neck"]]
    add(_I["Head"], _I["Head"], _I["Head"])
    b[-1] = J[_I["Head"]] + 0.8 * up
    return np.array(a), np.array(b), np.array(inf, np.int64)


def point_segment(P: np.ndarray, A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distances (N, S) and closest points (N, S, 3) from points (N, 3) to segments (S, 3)-(S, 3)."""
    AB = B - A
    L2 = np.maximum(np.einsum("ij,ij->i", AB, AB), 1e-12)
    t = np.clip(np.einsum("nsj,sj->ns", P[:, None, :] - A[None], AB) / L2, 0, 1)
    C = A[None] + t[..., None] * AB[None]
    return np.linalg.norm(P[:, None, :] - C, axis=-1), C


def cotan_laplacian(V: np.ndarray, F: np.ndarray) -> tuple[sparse.csr_matrix, np.ndarray]:
    """Positive semi-definite cotangent Laplacian (N, N) (negative cotangents clamped to 0) and
    lumped vertex areas (N,) (a third of the adjacent triangle areas)."""
    V = np.asarray(V, np.float64)
    F = np.asarray(F, np.int64)
    n = len(V)
    rows, cols, vals = [], [], []
    area2 = np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    for k in range(3):
        i, j, o = F[:, (k + 1) % 3], F[:, (k + 2) % 3], F[:, k]
        u, v = V[i] - V[o], V[j] - V[o]
        cot = np.einsum("ij,ij->i", u, v) / np.maximum(area2, 1e-20)
        w = 0.5 * np.maximum(cot, 0.0)
        rows += [i, j]
        cols += [j, i]
        vals += [w, w]
    W = sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
    L = sparse.diags(np.asarray(W.sum(1)).ravel()) - W
    mass = np.zeros(n)
    for k in range(3):
        np.add.at(mass, F[:, k], area2 / 6.0)
    return L.tocsr(), mass


def attach(V: np.ndarray, N: np.ndarray, F: np.ndarray, joints_m: np.ndarray, candidates: int = 3
           ) -> tuple[np.ndarray, np.ndarray]:
    """Nearest visible influence of every vertex: (N,) influence index, (N,) distance (metres).

    Visibility: a ray from just inside the surface towards the closest bone point must not leave
    the body before reaching it (checked for the ``candidates`` nearest influences; a vertex that
    sees none keeps its nearest)."""
    import open3d as o3d

    A, B, inf = segments(joints_m)
    D, C = point_segment(V, A, B)
    n_inf = 25
    Dj = np.full((len(V), n_inf), np.inf)
    Cj = np.zeros((len(V), n_inf, 3))
    for s in range(len(A)):  # per influence: its nearest segment
        k = inf[s]
        better = D[:, s] < Dj[:, k]
        Dj[better, k] = D[better, s]
        Cj[better, k] = C[better, s]
    order = np.argsort(Dj, 1)[:, :candidates]
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(V, np.float32)), o3d.core.Tensor(np.asarray(F, np.uint32)))
    rows = np.arange(len(V))
    vis = np.zeros((len(V), candidates), bool)
    org = V - 0.002 * N
    for c in range(candidates):
        tgt = Cj[rows, order[:, c]]
        d = tgt - org
        dist = np.linalg.norm(d, axis=1)
        rays = np.concatenate([org, d / np.maximum(dist, 1e-9)[:, None]], 1).astype(np.float32)
        t = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
        vis[:, c] = ~(t < 0.98 * dist - 0.002)
    first = np.where(vis.any(1), vis.argmax(1), 0)
    best = order[rows, first]
    return best, Dj[rows, best]


def decimate(V: np.ndarray, F: np.ndarray, voxel_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering (open3d) on a ``voxel_m`` grid -> (V (M, 3), F (K, 3)), degenerate and
    duplicate faces removed. Fast (~15 ms for 60k faces); the result may be non-manifold in
    places, which the Laplacian tolerates."""
    import open3d as o3d

    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.asarray(V, np.float64)),
                                  o3d.utility.Vector3iVector(np.asarray(F, np.int32)))
    m = m.simplify_vertex_clustering(voxel_m)
    m.remove_degenerate_triangles()
    m.remove_duplicated_triangles()
    m.remove_unreferenced_vertices()
    return np.asarray(m.vertices), np.asarray(m.triangles, np.int64)


def heat_solve(V: np.ndarray, F: np.ndarray, N: np.ndarray, joints_m: np.ndarray, heat: float = 1.0
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bone heat on one mesh: (N, K) non-negative weights of the K influences ``used`` (K,),
    and the attached influence (N,) of each vertex."""
    best, d = attach(V, N, F, joints_m)
    L, mass = cotan_laplacian(V, F)
    mh = heat * mass / np.maximum(d, 0.01) ** 2
    used = np.unique(best)
    Pm = np.zeros((len(V), len(used)))
    Pm[np.arange(len(V)), np.searchsorted(used, best)] = 1.0
    lu = splu((L + sparse.diags(mh)).tocsc(), permc_spec="MMD_AT_PLUS_A")
    return np.clip(lu.solve(mh[:, None] * Pm), 0.0, None), used, best


def bone_heat(V: np.ndarray, F: np.ndarray, N: np.ndarray, joints_m: np.ndarray, max_influences: int = 4,
              min_weight: float = 0.01, solve_voxel_m: float = 0.02, heat: float = HEAT
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, 4) uint8 influence indices, (N, 4) float32 weights (rows sum to 1, non-negative,
    descending), (N,) int64 attached influence of each vertex (its body part's bone).

    The heat equation is solved on a copy decimated by vertex clustering on a ``solve_voxel_m``
    grid (the weights are smooth; a direct solve on the full 60k-face mesh costs a minute of
    fill-in) and carried to every vertex by barycentric interpolation at its closest point on the
    decimated surface. ``solve_voxel_m`` 0 solves on the mesh itself."""
    import open3d as o3d

    V = np.asarray(V, np.float64)
    F = np.asarray(F, np.int64)
    if solve_voxel_m <= 0:
        Wm, used, best = heat_solve(V, F, N, joints_m, heat)
        return _top_k(Wm, used, max_influences, min_weight, best)
    Vc, Fc = decimate(V, F, solve_voxel_m)
    from bodycast.mesh import vertex_normals
    Wc, used, _ = heat_solve(Vc, Fc, vertex_normals(Vc, Fc), joints_m, heat)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(Vc.astype(np.float32)), o3d.core.Tensor(Fc.astype(np.uint32)))
    ans = scene.compute_closest_points(o3d.core.Tensor(V.astype(np.float32)))
    tri = Fc[ans["primitive_ids"].numpy().astype(np.int64)]
    b = ans["primitive_uvs"].numpy().astype(np.float64)
    bw = np.stack([1 - b.sum(1), b[:, 0], b[:, 1]], 1)
    Wm = np.einsum("nk,nkj->nj", bw, Wc[tri])
    best = used[np.argmax(Wm, 1)]
    return _top_k(Wm, used, max_influences, min_weight, best)


def _top_k(Wm: np.ndarray, used: np.ndarray, k: int, min_weight: float, best: np.ndarray):
    n = len(Wm)
    kk = min(k, Wm.shape[1])
    idx = np.argsort(-Wm, 1)[:, :kk]
    w = np.take_along_axis(Wm, idx, 1)
    w[w < min_weight] = 0.0
    s = w.sum(1, keepdims=True)
    lost = s[:, 0] <= 0  # nothing reached the vertex: its own bone
    w[lost] = 0.0
    w[lost, 0] = 1.0
    idx[lost, 0] = np.searchsorted(used, best[lost])
    w = w / w.sum(1, keepdims=True)
    joints = used[idx]
    out_j = np.zeros((n, k), np.uint8)
    out_w = np.zeros((n, k), np.float32)
    out_j[:, :kk] = joints
    out_w[:, :kk] = w
    out_j[out_w == 0] = out_j[:, :1].repeat(k, 1)[out_w == 0]  # unused slots: a valid index, weight 0
    return out_j, out_w, best
