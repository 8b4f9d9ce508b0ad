"""Triangle mesh primitives: face normals, areas, vertex normals, signed volume.

A mesh is ``vertices (N, 3)`` (metres, any one space) and ``faces (F, 3) int`` vertex indices;
a face's normal follows the right-hand rule on its vertex order, so a mesh wound
counter-clockwise seen from outside has outward normals and a positive signed volume.

The synthetic sensor's numba kernel (``services.sensor.synthetic.raster_jit.vertex_normals``)
computes the float32 vertex normals on its own: a JIT kernel cannot call this numpy code.
"""
from __future__ import annotations

import numpy as np


def face_normals(vertices: np.ndarray, faces: np.ndarray, unit: bool = True, eps: float = 1e-12) -> np.ndarray:
    """(F, 3) face normals in the vertices' dtype: ``(b - a) x (c - a)``, whose length is twice
    the triangle's area; ``unit``: divided by max(length, eps) (zero-area faces stay zero)."""
    V = np.asarray(vertices)
    F = np.asarray(faces)
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    if unit:
        n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), eps)
    return n


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) triangle areas (square metres for metre vertices), in the vertices' dtype."""
    return 0.5 * np.linalg.norm(face_normals(vertices, faces, unit=False), axis=1)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray, dtype=np.float64, eps: float = 1e-12,
                   isolated=None, toward=None) -> np.ndarray:
    """(N, 3) unit area-weighted vertex normals (each vertex: the sum of its faces' unnormalised
    normals, normalised), in ``dtype``.

    dtype: precision of the vertices and face normals (float64, or float32 as the segmenter
        has it); float32 face normals are summed in float64 (exact for float32 terms, so in any
        order: ``np.bincount``, much faster than ``np.add.at``), float64 ones with ``np.add.at``.
    eps: each sum is divided by max(length, eps); 0: every non-zero sum becomes exactly unit.
    Vertices whose sum is zero (on no face, or only on zero-area faces) stay zero unless
    isolated: a (3,) unit direction they get instead, or
    toward: a (3,) point; they get the unit direction from themselves to it.
    """
    V = np.asarray(vertices, dtype)
    F = np.asarray(faces)
    fn = face_normals(V, F, unit=False)
    if V.dtype == np.float32:
        n = np.empty((len(V), 3), np.float64)
        for c in range(3):
            n[:, c] = (np.bincount(F[:, 0], fn[:, c], len(V)) + np.bincount(F[:, 1], fn[:, c], len(V))
                       + np.bincount(F[:, 2], fn[:, c], len(V)))
    else:
        n = np.zeros_like(V)
        for k in range(3):
            np.add.at(n, F[:, k], fn)
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    out = n / (np.maximum(ln, eps) if eps > 0 else np.where(ln > 0, ln, 1.0))
    zero = ln[:, 0] == 0
    if toward is not None and zero.any():
        d = np.asarray(toward, np.float64) - V[zero]
        out[zero] = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-20)
    elif isolated is not None:
        out[zero] = isolated
    return out.astype(dtype, copy=False)


def signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Signed volume (cubic metres) of a closed mesh: > 0 when wound counter-clockwise seen from
    outside. Summed over tetrahedra from the vertices' centroid (not the origin), so a body far
    from the origin loses no precision; 0.0 for a mesh without faces."""
    V = np.asarray(vertices, np.float64)
    F = np.asarray(faces)
    if len(F) == 0:
        return 0.0
    o = V.mean(0)
    a, b, c = V[F[:, 0]] - o, V[F[:, 1]] - o, V[F[:, 2]] - o
    return float(np.einsum("ij,ij->", a, np.cross(b, c)) / 6.0)


def outward_faces(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """The one home of winding: (F, 3) faces wound counter-clockwise seen from outside (the
    schemas' rule), i.e. ``faces`` itself, or reversed when the mesh's signed volume is negative.
    Every consumer that culls back faces or derives outward normals (the desktop actor, the
    skinner's normals, the glTF writer for the web page) calls this instead of fixing it itself."""
    F = np.asarray(faces)
    if len(F) and signed_volume(vertices, F) < 0:
        return np.ascontiguousarray(F[:, ::-1])
    return F
