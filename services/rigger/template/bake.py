"""Texture of the fitted template, baked from the views into the template's own UV layout.

Every texel inside a UV triangle is a surface point (barycentric interpolation of the model's
vertices and normals, front camera space, metres). Each view contributes what it saw there
(:class:`services.rigger.atlas._ViewLookup`: the view's surface and texture rendered from its own
camera; 0 weight where the point is outside its silhouette or occluded), weighted by how squarely
it faced the point (``cos^2`` of the viewing angle) and by how close its surface is to the point,
so the seam where front and back meet (the body's sides) is a blend, not a cut.

A texel no view saw (the back of a front-only capture, the sides of a two-view one) is inferred
*through the body*: the colour the nearest-facing view saw on the same camera ray (its own
surface at the texel's image position), i.e. the back takes the front's colour at the same
height and position across the body (clothing and skin continue round). Texels outside every
view's silhouette and outside the UV islands are filled from their neighbourhood by the atlas's
push-pull pyramid (so bilinear lookups at island borders never bleed grey).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..atlas import _ViewLookup, push_pull_fill
from ..rigid import apply


@dataclass
class Baked:
    image: np.ndarray  # (S, S, 3) uint8 BGR
    texture_jpeg: bytes
    seen_fraction: float  # texels inside the UV islands that a view saw directly
    inferred_fraction: float  # texels inside the islands coloured through the body


def texel_points(V: np.ndarray, N: np.ndarray, uv: np.ndarray, faces: np.ndarray, size: int):
    """Model vertices/normals (M, 3), uv (M, 2) in [0, 1] (v down), faces (F, 3) -> (texel flat
    indices (T,) int64 into the (size, size) image, points (T, 3), unit normals (T, 3), (T,)
    int64 face of each texel)."""
    import open3d as o3d

    flat = np.concatenate([uv * size, np.zeros((len(uv), 1))], 1).astype(np.float32)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(flat), o3d.core.Tensor(np.asarray(faces, np.uint32)))
    jj, ii = np.mgrid[0:size, 0:size]
    org = np.stack([ii.ravel() + 0.5, jj.ravel() + 0.5, np.ones(size * size)], 1)
    rays = np.concatenate([org, np.tile([0.0, 0.0, -1.0], (size * size, 1))], 1).astype(np.float32)
    ans = scene.cast_rays(o3d.core.Tensor(rays))
    hit = np.isfinite(ans["t_hit"].numpy())
    prim = ans["primitive_ids"].numpy()[hit].astype(np.int64)
    b = ans["primitive_uvs"].numpy()[hit].astype(np.float64)
    bw = np.concatenate([1.0 - b.sum(1, keepdims=True), b], 1)  # (T, 3) barycentrics
    fi = np.asarray(faces, np.int64)[prim]
    P = np.einsum("tk,tkc->tc", bw, V[fi])
    Nn = np.einsum("tk,tkc->tc", bw, N[fi])
    Nn /= np.maximum(np.linalg.norm(Nn, axis=1, keepdims=True), 1e-12)
    return np.nonzero(hit)[0], P, Nn, prim


def _pixels(look: _ViewLookup, P: np.ndarray):
    """(K, 3) points in the view's camera space -> (K,) row, (K,) column of the lookup's grid
    (clamped) and (K,) bool inside it."""
    z = np.maximum(P[:, 2], 1e-3)
    i = (P[:, 0] / z - look.lo[0]) * look.f - 0.5
    j = (P[:, 1] / z - look.lo[1]) * look.f - 0.5
    inside = (P[:, 2] > 1e-3) & (i >= -0.5) & (i <= look.w - 0.5) & (j >= -0.5) & (j <= look.h - 0.5)
    return (np.clip(np.round(j).astype(np.int64), 0, look.h - 1), np.clip(np.round(i).astype(np.int64), 0, look.w - 1),
            inside)


def sample(look: _ViewLookup, P: np.ndarray, through: bool = False, tol_m: float = 0.02):
    """What a view saw at (K, 3) points of its camera space -> ((K, 3) float32 BGR, (K,) weight in
    [0, 1]). The weight is 0 outside the view's silhouette or where its surface is more than
    ``tol_m`` from the point (occluded), falling off with that distance, lower on the grown rim
    band (the lookup's rule). ``through``: ignore the depth test and take what the view saw on the
    same camera ray (its own surface), weight 1 inside the silhouette. A lean version of the
    atlas's ``_ViewLookup.sample`` for a few hundred thousand texels: nearest grid pixel for the
    view's texture coordinates, bilinear (OpenCV) in its image."""
    j, i, inside = _pixels(look, P)
    ok = inside & look.mask[j, i]
    if through:
        w = ok.astype(np.float64)
    else:
        dz = np.abs(P[:, 2] - look.depth[j, i])
        w = np.where(ok & (dz < tol_m), np.exp(-(dz / (0.5 * tol_m)) ** 2), 0.0)
        w = np.where(look.core[j, i], w, 0.3 * w)
    tuv = look.tuv[j, i]
    th, tw = look.tex.shape[:2]
    k = len(P)
    rows = max(1, -(-k // 1024))  # remap wants maps under 32767 wide: (rows, 1024), padded
    mx = np.zeros(rows * 1024, np.float32)
    my = np.zeros(rows * 1024, np.float32)
    mx[:k] = tuv[:, 0] * tw - 0.5
    my[:k] = tuv[:, 1] * th - 0.5
    c = cv2.remap(look.tex, mx.reshape(rows, 1024), my.reshape(rows, 1024), cv2.INTER_LINEAR,
                  borderMode=cv2.BORDER_REPLICATE)
    return c.reshape(-1, 3)[:k].astype(np.float32), w


def bake(V: np.ndarray, N: np.ndarray, uv: np.ndarray, faces: np.ndarray, views: list, size: int = 512,
         jpeg_quality: int = 90, through_faces: np.ndarray | None = None) -> Baked:
    """Model (V, N (M, 3) metres / unit, front camera space; uv (M, 2); faces (F, 3)) + ``views``,
    a list of (view mesh field map, (4, 4) view camera -> front camera) -> :class:`Baked`.
    ``through_faces`` (F,) bool: faces whose unseen texels may be inferred through the body (the
    rest are filled from their seen neighbourhood: the head, whose back is hair, not a face)."""
    texel, P, Nn, prim = texel_points(np.asarray(V, np.float64), np.asarray(N, np.float64), uv, faces, size)
    acc = np.zeros((len(P), 3))
    wsum = np.zeros(len(P))
    thr = np.zeros((len(P), 3))
    tw = np.zeros(len(P))
    looks = []
    for mesh, T in views:
        look = _ViewLookup(mesh)
        Pk = apply(np.linalg.inv(T), P)
        eye = T[:3, 3]
        to_eye = eye - P
        cos = np.einsum("ij,ij->i", Nn, to_eye) / np.maximum(np.linalg.norm(to_eye, axis=1), 1e-9)
        c, w = sample(look, Pk)
        w = w * np.clip(cos, 0.0, 1.0) ** 2
        acc += w[:, None] * c
        wsum += w
        looks.append((look, Pk, cos))
    seen = wsum > 1e-3
    for look, Pk, cos in looks:  # through the body, only where no view saw the texel
        u = ~seen if through_faces is None else ~seen & through_faces[prim]
        c2, w2 = sample(look, Pk[u], through=True)
        w2 = w2 * np.clip(-cos[u], 0.05, 1.0)  # the view the far side faces away from most
        thr[u] += w2[:, None] * c2
        tw[u] += w2
    inferred = ~seen & (tw > 1e-6)
    col = np.zeros((len(P), 3))
    col[seen] = acc[seen] / wsum[seen, None]
    col[inferred] = thr[inferred] / tw[inferred, None]
    img = np.zeros((size * size, 3), np.float32)
    known = np.zeros(size * size, bool)
    img[texel] = col
    known[texel] = seen | inferred
    out = np.clip(push_pull_fill(img.reshape(size, size, 3), known.reshape(size, size)), 0, 255).astype(np.uint8)
    ok, jpg = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
    if not ok:
        raise RuntimeError("JPEG encoding of the template texture failed")
    return Baked(image=out, texture_jpeg=jpg.tobytes(), seen_fraction=float(seen.mean()),
                 inferred_fraction=float(inferred.mean()))
