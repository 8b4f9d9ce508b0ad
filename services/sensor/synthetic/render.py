"""Software rasterizer (numpy) for the synthetic Kinect: exact depth, body index, shaded colour.

Camera convention (bodycast.camera): pixel (u, v) of camera point (X, Y, Z) is
``u = cx + fx*X/Z``, ``v = cy - fy*Y/Z``; pixel centres at integers. For every covered pixel the
depth is the exact intersection of that pixel's ray with the triangle's plane
(``z = (n . a) / (n . d)``, ``d = ((u-cx)/fx, -(v-cy)/fy, 1)``), so back-projecting a depth pixel
lands on the true surface (only the mm rounding of the uint16 image remains, <= 0.5 mm).

The scene: a level camera ``camera_height_m`` above a floor (plane Y = -camera_height_m) and a
back wall (plane Z = wall_m); both are static, so their depth and colour are computed once.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from bodycast import mesh
from bodycast.camera import Calibration, Intrinsics

try:  # compiled loops (numba); the numpy rasterizer below is the fallback and the cross-check
    from . import raster_jit as _jit
except ImportError:  # pragma: no cover - numba is in requirements.txt
    _jit = None


@dataclass
class Raster:
    """z (H, W) float64 metres along +Z (inf where no triangle), face (H, W) int32 (-1 none),
    and for covered pixels: pix (M,) flat indices, f (M,) face ids, bary (M, 3) float32
    barycentric weights of the triangle's corners (when asked for), zpix (M,) float64 their depth.
    With ``full=False`` z and face are None (only the per-pixel lists)."""
    z: np.ndarray | None
    face: np.ndarray | None
    pix: np.ndarray
    f: np.ndarray
    bary: np.ndarray
    zpix: np.ndarray


def rays(intr: Intrinsics) -> np.ndarray:
    """(H, W, 3) float64 ray directions with z = 1 for every pixel centre."""
    v, u = np.mgrid[0:intr.height_px, 0:intr.width_px].astype(np.float64)
    return np.stack([(u - intr.cx_px) / intr.fx_px, -(v - intr.cy_px) / intr.fy_px, np.ones_like(u)], -1)


class Rasterizer:
    """Compiled z-buffer for one camera, reusing its buffers between frames (not thread-safe)."""

    def __init__(self, intr: Intrinsics, near_m: float = 0.1):
        self.intr = intr
        self.near_m = near_m
        self.z = np.full((intr.height_px, intr.width_px), np.inf)
        self.face = np.full((intr.height_px, intr.width_px), -1, np.int32)
        self.win = None

    def __call__(self, verts: np.ndarray, faces: np.ndarray):
        """Draw ``verts (N, 3)`` camera-space metres, ``faces (F, 3) int32``: returns the buffers
        z (H, W) float64 metres (inf = none) and face (H, W) int32 (-1 = none), valid until the
        next call, and the covered window (u0, v0, u1, v1) inclusive."""
        i = self.intr
        if self.win is not None and self.win[2] >= self.win[0]:
            _jit.reset(self.z, self.face, np.array(self.win, np.int64))
        V = np.ascontiguousarray(verts, np.float64)
        self.win = _jit.raster_mesh(V, np.ascontiguousarray(faces, np.int32), i.width_px, i.height_px,
                                    float(i.cx_px), float(i.cy_px), float(i.fx_px), float(i.fy_px),
                                    float(self.near_m), self.z, self.face)
        return self.z, self.face, self.win


_LOCAL = threading.local()  # one set of buffers per thread (freed with the thread)


def _rasterizer(intr: Intrinsics) -> "Rasterizer":
    cache = getattr(_LOCAL, "rasters", None)
    if cache is None:
        cache = _LOCAL.rasters = {}
    key = (intr.width_px, intr.height_px, intr.fx_px, intr.fy_px, intr.cx_px, intr.cy_px)
    if key not in cache:
        cache[key] = Rasterizer(intr)
    return cache[key]


def person_depth(verts: np.ndarray, faces: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """(H, W) float64 metres of the mesh (inf where none), compiled when numba is there."""
    if _jit is not None:
        return _rasterizer(intr)(verts, faces)[0].copy()
    return rasterize(verts, faces, intr).z


def rasterize(verts: np.ndarray, faces: np.ndarray, intr: Intrinsics, near_m: float = 0.1,
              want_bary: bool = False, full: bool = True) -> Raster:
    """Z-buffer the triangles of ``verts (N, 3)`` camera-space metres, ``faces (F, 3) int``.

    Only triangles facing the camera are drawn (closed mesh, counter-clockwise from outside)."""
    W, H = intr.width_px, intr.height_px
    V = np.asarray(verts, np.float64)
    tri = V[faces]  # (F, 3, 3)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    n = np.cross(b - a, c - a)
    nd = np.einsum("fi,fi->f", n, a)  # n . a ; the camera at the origin sees the front when < 0
    keep = (nd < 0) & (tri[:, :, 2].min(1) > near_m)
    fid = np.nonzero(keep)[0]
    tri, n, nd = tri[keep], n[keep], nd[keep]
    z = tri[:, :, 2]
    pu = intr.cx_px + intr.fx_px * tri[:, :, 0] / z
    pv = intr.cy_px - intr.fy_px * tri[:, :, 1] / z
    u0 = np.maximum(np.ceil(pu.min(1)), 0).astype(np.int64)
    u1 = np.minimum(np.floor(pu.max(1)), W - 1).astype(np.int64)
    v0 = np.maximum(np.ceil(pv.min(1)), 0).astype(np.int64)
    v1 = np.minimum(np.floor(pv.max(1)), H - 1).astype(np.int64)
    bw = u1 - u0 + 1
    bh = v1 - v0 + 1
    ok = (bw > 0) & (bh > 0)
    fid, tri, n, nd, pu, pv, u0, v0, bw, bh = (x[ok] for x in (fid, tri, n, nd, pu, pv, u0, v0, bw, bh))
    cnt = bw * bh
    total = int(cnt.sum())
    if total == 0:
        e = np.zeros(0, np.int64)
        return Raster(np.full((H, W), np.inf) if full else None, np.full((H, W), -1, np.int32) if full else None,
                      e, e.astype(np.int32), np.zeros((0, 3), np.float32), np.zeros(0))
    # z-buffer only the window the triangles cover
    U0, V0 = int(u0.min()), int(v0.min())
    WW = int((u0 + bw).max()) - U0
    HH = int((v0 + bh).max()) - V0
    zbuf = np.full(HH * WW, np.inf)
    t = np.repeat(np.arange(len(cnt)), cnt)
    start = np.cumsum(cnt) - cnt
    k = np.arange(total) - start[t]
    bwt = bw[t]
    uu = u0[t] + k % bwt
    vv = v0[t] + k // bwt
    # edge functions in pixel space (sign-agnostic: inside = all same sign as the area)
    x0, y0 = pu[:, 0], pv[:, 0]
    x1, y1 = pu[:, 1], pv[:, 1]
    x2, y2 = pu[:, 2], pv[:, 2]
    area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
    s = np.sign(area)
    fu, fv = uu.astype(np.float64), vv.astype(np.float64)
    w0 = ((x2 - x1)[t] * (fv - y1[t]) - (y2 - y1)[t] * (fu - x1[t])) * s[t]
    w1 = ((x0 - x2)[t] * (fv - y2[t]) - (y0 - y2)[t] * (fu - x2[t])) * s[t]
    w2 = ((x1 - x0)[t] * (fv - y0[t]) - (y1 - y0)[t] * (fu - x0[t])) * s[t]
    inside = (w0 >= 0) & (w1 >= 0) & (w2 >= 0) & (area[t] != 0)
    t, uu, vv, w0, w1, w2 = t[inside], uu[inside], vv[inside], w0[inside], w1[inside], w2[inside]
    dx = (uu - intr.cx_px) / intr.fx_px
    dy = -(vv - intr.cy_px) / intr.fy_px
    nn = n[t]
    zz = nd[t] / (nn[:, 0] * dx + nn[:, 1] * dy + nn[:, 2])
    wpix = (vv - V0) * WW + (uu - U0)
    np.minimum.at(zbuf, wpix, zz)
    win = zz == zbuf[wpix]
    wpix, t, w0, w1, w2 = wpix[win], t[win], w0[win], w1[win], w2[win]
    _, first = np.unique(wpix, return_index=True)  # one winner per pixel (ties: the first)
    wpix, t = wpix[first], t[first]
    pix = (wpix // WW + V0) * W + (wpix % WW + U0)
    zpix = zbuf[wpix]
    z = face = None
    if full:
        z = np.full((H, W), np.inf)
        z[V0:V0 + HH, U0:U0 + WW] = zbuf.reshape(HH, WW)
        face = np.full(H * W, -1, np.int32)
        face[pix] = fid[t]
        face = face.reshape(H, W)
    if want_bary:
        bary = (np.stack([w0[first], w1[first], w2[first]], 1) / np.abs(area[t])[:, None]).astype(np.float32)
    else:
        bary = np.zeros((0, 3), np.float32)
    return Raster(z, face, pix, fid[t].astype(np.int32), bary, zpix)


@dataclass
class Scene:
    """Static surroundings: floor (Y = -camera_height_m) and back wall (Z = wall_m), camera space."""
    camera_height_m: float = 0.9
    wall_m: float = 3.6

    def depth(self, intr: Intrinsics, cam_offset_m=(0.0, 0.0, 0.0)) -> np.ndarray:
        """(H, W) float64 metres along the camera's +Z: nearest of floor and wall per pixel, for
        a camera at ``cam_offset_m`` (depth-camera space, same orientation)."""
        d = rays(intr)
        o = np.asarray(cam_offset_m, np.float64)
        z = np.full(d.shape[:2], self.wall_m - o[2])
        with np.errstate(divide="ignore"):
            zf = np.where(d[..., 1] < 0, -(self.camera_height_m + o[1]) / d[..., 1], np.inf)
        return np.minimum(z, zf)

    def color(self, intr: Intrinsics, cam_offset_m=(0.0, 0.0, 0.0)) -> np.ndarray:
        """(H, W, 3) uint8 BGR of the scene from a camera at ``cam_offset_m`` (depth-camera
        space, same orientation): a beige wall with a skirting band, a tiled wooden floor."""
        d = rays(intr)
        o = np.asarray(cam_offset_m, np.float64)
        z = self.depth(intr, o)
        p = d * z[..., None] + o  # depth-camera space points
        floor = p[..., 1] < -self.camera_height_m + 1e-6
        img = np.empty(d.shape[:2] + (3,), np.float32)
        wx, wy = p[..., 0], p[..., 1]
        shade = 0.8 + 0.2 * np.exp(-(wx ** 2 + (wy - 0.3) ** 2) / 3.0)
        img[...] = np.array([200, 215, 225], np.float32) * shade[..., None]  # BGR beige wall
        img[(wy + self.camera_height_m) < 0.12] = [150, 160, 165]  # skirting board
        fx, fz = p[..., 0] / 0.5, p[..., 2] / 0.5  # 0.5 m tiles
        chk = ((np.floor(fx) + np.floor(fz)) % 2).astype(np.float32)
        wood = np.array([70, 110, 150], np.float32) * (0.9 + 0.15 * chk)[..., None]
        grout = (np.abs(fx - np.round(fx)) < 0.01) | (np.abs(fz - np.round(fz)) < 0.01)
        wood[grout] = [60, 70, 80]
        img[floor] = wood[floor]
        return np.clip(img, 0, 255).astype(np.uint8)


def vertex_normals(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(N, 3) float32 unit area-weighted vertex normals: the numba kernel when numba is there,
    else :func:`bodycast.mesh.vertex_normals` in float32."""
    if _jit is not None:
        out = np.empty((len(verts), 3), np.float32)
        _jit.vertex_normals(np.ascontiguousarray(verts, np.float32), np.ascontiguousarray(faces, np.int32), out)
        return out
    return mesh.vertex_normals(verts, faces, dtype=np.float32)


def shading(normals: np.ndarray, to_light=(0.3, 0.5, -0.8)) -> np.ndarray:
    """(N,) float32 brightness factor from camera-space unit normals: Lambert for a light above
    the camera (``to_light``: surface -> light, camera space) + ambient."""
    L = np.asarray(to_light, np.float32)
    L = L / np.linalg.norm(L)
    return (0.5 + 0.55 * np.clip(normals @ L, 0, 1)).astype(np.float32)


def shade_vertices(normals: np.ndarray, rgb: np.ndarray, to_light=(0.3, 0.5, -0.8)) -> np.ndarray:
    """(N, 3) float32 BGR 0..255 from (N, 3) RGB uint8 and camera-space unit normals (see shading)."""
    k = shading(normals, to_light)
    return (rgb[:, ::-1].astype(np.float32) * k[:, None]).clip(0, 255)


def render_color(verts_depth_cam: np.ndarray, faces: np.ndarray, vcol_bgr: np.ndarray, calib: Calibration,
                 background: np.ndarray, bg_z: np.ndarray, stripes=None) -> tuple[np.ndarray, np.ndarray]:
    """(colour image (H, W, 3) uint8 BGR, person mask (H, W) bool) of the person over
    ``background`` seen from the colour camera (vertices moved through the published extrinsics
    first). ``bg_z`` (H, W) metres is the background's depth in the colour camera (the person only
    wins where nearer). ``vcol_bgr`` (N, 3) float32 shaded vertex colours. ``stripes``: optional
    (k (N,) shading, stripe_y (N,), bgr_a (3,), bgr_b (3,), period_m) for crisp banded cloth
    (compiled path only)."""
    vc = calib.depth_to_color(verts_depth_cam)
    img = background.copy()
    if _jit is not None:
        z, f, win = _rasterizer(calib.color)(vc, faces)
        c = calib.color
        pu_all = np.empty(len(vc))
        pv_all = np.empty(len(vc))
        _jit.project(np.ascontiguousarray(vc, np.float64), float(c.cx_px), float(c.cy_px), float(c.fx_px),
                     float(c.fy_px), pu_all, pv_all)
        mask = np.zeros(z.shape, bool)
        if win[2] >= win[0] and stripes is not None:
            k, sy, sa, sb, period = stripes
            _jit.shade_striped(f, z, bg_z, faces, pu_all, pv_all, np.ascontiguousarray(vcol_bgr, np.float32),
                               np.ascontiguousarray(k, np.float32), np.ascontiguousarray(sy, np.float32),
                               np.asarray(sa, np.float64), np.asarray(sb, np.float64), float(period),
                               np.array(win, np.int64), img, mask)
        elif win[2] >= win[0]:
            _jit.shade(f, z, bg_z, faces, pu_all, pv_all, np.ascontiguousarray(vcol_bgr, np.float32),
                       np.array(win, np.int64), img, mask)
        return img, mask
    r = rasterize(vc, faces, calib.color, want_bary=True, full=False)
    if len(r.pix):
        front = r.zpix < bg_z.reshape(-1)[r.pix]
        pix, f, bary = r.pix[front], r.f[front], r.bary[front]
        tri = faces[f]
        col = (vcol_bgr[tri[:, 0]] * bary[:, :1] + vcol_bgr[tri[:, 1]] * bary[:, 1:2] + vcol_bgr[tri[:, 2]] * bary[:, 2:3])
        img.reshape(-1, 3)[pix] = np.clip(col, 0, 255).astype(np.uint8)
        mask = np.zeros(img.shape[:2], bool)
        mask.reshape(-1)[pix] = True
        return img, mask
    return img, np.zeros(img.shape[:2], bool)
