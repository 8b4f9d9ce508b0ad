"""Per-frame skinning for the viewer: LBS and DQS with per-model precomputed blocks.

The general functions in :mod:`bodycast.skinning` gather a (N, K, 4, 4) block per frame; here the
model's weights are folded once into a dense ``Wt (25, N) float32`` (bone x vertex) and the rest
vertices / normals are kept as ``(3, N)`` rows, so a frame is one small matrix product plus a few
contiguous row operations (structure of arrays, no gathers):

* LBS: ``blend (12, N) = M12^T @ Wt`` (each vertex's weighted 3x4 transform), then
  ``v = blend[:, :3] . p + blend[:, 3]``; normals with the 3x3 part, renormalised.
* DQS: ``blend (8, N) = DQ^T @ Wt`` with ``DQ (25, 8)`` the bones' unit dual quaternions, signs
  made consistent down the skeleton tree (adjacent bones in one hemisphere, which is what a vertex
  blends), normalised, turned into a rotation + translation per vertex and applied.

The cages method is the same LBS on rigid weights (one influence per vertex).
"""
from __future__ import annotations

import numpy as np

from bodycast import bone_frames
from bodycast.mesh import outward_faces, vertex_normals
from bodycast.model import BodyModel
from bodycast.rotations import dual_quats_wxyz, quat_to_mat
from bodycast.skeleton import N_JOINTS, PARENTS, TOPO_ORDER

METHODS = ("dqs", "lbs")


def _dual_quats(M: np.ndarray) -> np.ndarray:
    """(B, 4, 4) rigid -> (B, 8) [w, x, y, z | dual w, x, y, z], real parts sign-aligned with the
    parent bone's (hemisphere consistency along the tree)."""
    q, d = dual_quats_wxyz(M)  # real parts w >= 0
    for j in TOPO_ORDER:
        p = PARENTS[j]
        if p >= 0 and np.dot(q[j], q[p]) < 0:
            q[j], d[j] = -q[j], -d[j]  # the dual part is linear in the real one: same transform
    return np.concatenate([q, d], 1)


class Skinner:
    """Animate one BodyModel. ``method``: "dqs" or "lbs" (cages models always use rigid LBS)."""

    def __init__(self, model: BodyModel, method: str = "dqs"):
        if method not in METHODS:
            raise ValueError(f"skinning method {method!r}: expected one of {METHODS}")
        self.model = model
        self.method = "lbs" if model.method == "cages" else method
        v = np.asarray(model.vertices_m, np.float64)
        self.n = n = len(v)
        ji = np.asarray(model.skin_joints, np.int64)
        jw = np.asarray(model.skin_weights, np.float32)
        Wt = np.zeros((N_JOINTS, n), np.float32)
        np.add.at(Wt, (ji.ravel(), np.repeat(np.arange(n), ji.shape[1])), jw.ravel())
        self.Wt = Wt
        if model.normals is not None:
            nr = model.normals
        else:  # outward even if the mesh is wound clockwise (negative signed volume)
            nr = vertex_normals(v, outward_faces(v, model.faces))
        self.p = np.ascontiguousarray(v.T, np.float32)  # (3, N)
        self.q = np.ascontiguousarray(np.asarray(nr, np.float64).T, np.float32)  # (3, N)
        self.bind_joints = np.asarray(model.joints_m, np.float64)
        self.bind_rot = np.asarray(model.bind_rotation_xyzw, np.float64)
        self._Rb_T = np.swapaxes(quat_to_mat(self.bind_rot), -1, -2)

    # -- matrices
    def bones(self, position_m, orientation_xyzw=None, has_orientation=False) -> np.ndarray:
        """Skeleton frame -> (25, 3, 3) float64 bone rotations, camera space, with this model's bind
        rotations as the rest (bodycast.bone_frames contract; the web page's pose is made from these)."""
        return bone_frames.bone_matrices(position_m, orientation_xyzw, has_orientation, rest=self.bind_rot)

    def matrices_from(self, R: np.ndarray, position_m) -> np.ndarray:
        """(25, 3, 3) bone rotations (:meth:`bones`) + (25, 3) joint positions, metres ->
        (25, 4, 4) float64 skinning transforms (bind pose -> this pose)."""
        Rrel = R @ self._Rb_T
        M = np.zeros((N_JOINTS, 4, 4))
        M[:, :3, :3] = Rrel
        M[:, :3, 3] = np.asarray(position_m, np.float64) - np.einsum("jab,jb->ja", Rrel, self.bind_joints)
        M[:, 3, 3] = 1
        return M

    def matrices(self, position_m, orientation_xyzw=None, has_orientation=False) -> np.ndarray:
        """Skeleton frame -> (25, 4, 4) float64 skinning transforms (bodycast.bone_frames contract)."""
        return self.matrices_from(self.bones(position_m, orientation_xyzw, has_orientation), position_m)

    # -- skinning
    def skin(self, M: np.ndarray, method: str | None = None, out: np.ndarray | None = None,
             out_normals: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(25, 4, 4) transforms -> posed ((N, 3) float32 vertices, (N, 3) float32 unit normals).
        ``out`` / ``out_normals``: (N, 3) float32 arrays to write into (e.g. the renderer's buffers)."""
        method = self.method if method is None else method
        if self.model.method == "cages":
            method = "lbs"
        v = np.empty((self.n, 3), np.float32) if out is None else out
        nrm = np.empty((self.n, 3), np.float32) if out_normals is None else out_normals
        x, y, z = self.p
        a, b, c = self.q
        if method == "lbs":
            B = M[:, :3, :].reshape(N_JOINTS, 12).T.astype(np.float32) @ self.Wt  # (12, N)
            for r in range(3):
                v[:, r] = B[4 * r] * x + B[4 * r + 1] * y + B[4 * r + 2] * z + B[4 * r + 3]
                nrm[:, r] = B[4 * r] * a + B[4 * r + 1] * b + B[4 * r + 2] * c
        elif method == "dqs":
            D = _dual_quats(M).T.astype(np.float32) @ self.Wt  # (8, N)
            D *= 1.0 / np.sqrt(D[0] * D[0] + D[1] * D[1] + D[2] * D[2] + D[3] * D[3])
            w, qx, qy, qz, dw, dx, dy, dz = D
            t = (2 * (w * dx - dw * qx + qy * dz - qz * dy), 2 * (w * dy - dw * qy + qz * dx - qx * dz),
                 2 * (w * dz - dw * qz + qx * dy - qy * dx))
            xx, yy, zz, xy, xz, yz, wx, wy, wz = qx * qx, qy * qy, qz * qz, qx * qy, qx * qz, qy * qz, w * qx, w * qy, w * qz
            rows = ((1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy)), (2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx)),
                    (2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)))
            for r, (r0, r1, r2) in enumerate(rows):
                v[:, r] = r0 * x + r1 * y + r2 * z + t[r]
                nrm[:, r] = r0 * a + r1 * b + r2 * c
        else:
            raise ValueError(f"skinning method {method!r}: expected one of {METHODS}")
        nrm *= 1.0 / np.maximum(np.sqrt(np.einsum("ij,ij->i", nrm, nrm)), 1e-12)[:, None]
        return v, nrm

    def pose(self, position_m, orientation_xyzw=None, has_orientation=False, method=None):
        """Skeleton frame -> ((N, 3) vertices, (N, 3) normals), float32, the model's camera space."""
        return self.skin(self.matrices(position_m, orientation_xyzw, has_orientation), method)


def single_thread_blas() -> bool:
    """Make numpy's OpenBLAS use one thread (process-wide). The per-frame products here are tiny
    ((12, 25) x (25, N)); OpenBLAS's worker threads on a busy 2-core machine made one frame 8-16 ms
    of wall time for 0.6 ms of work (measured with the benchmark). Returns True when applied."""
    import ctypes
    try:
        with open("/proc/self/maps") as f:
            libs = {line.split()[-1] for line in f if "openblas" in line.split()[-1].lower() and ".so" in line}
    except OSError:
        return False
    for path in sorted(libs):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in ("scipy_openblas_set_num_threads64_", "openblas_set_num_threads64_", "openblas_set_num_threads"):
            fn = getattr(lib, name, None)
            if fn is not None:
                fn(ctypes.c_int(1))
                return True
    return False
