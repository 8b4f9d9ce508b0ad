"""Colour for the mesh: depth->colour mapping, occlusion test, texture crop and UVs.

Background removal through the calibration: each mesh vertex (depth camera space) is moved into
colour camera space (``Calibration.depth_to_color``) and projected with the colour intrinsics
(OpenCV distortion applied on the (X, -Y, Z) frame, see bodycast.camera), so only the body's own
pixels of the colour frame are ever sampled.

Occlusion-aware lookup: the colour camera sits ~5 cm beside the depth camera, so it sees past
edges the depth camera cannot, and vice versa: a torso pixel just beside an arm held in front of
it is seen by the depth camera but hidden behind the arm for the colour camera, and would get the
arm's (or, at the silhouette, the background's) colour. A z-buffer in colour space decides: every
valid depth pixel near the body (body, background, any object in front) is splatted into a grid
of ``cell_px`` x ``cell_px`` colour pixels keeping the nearest colour-camera depth
(``np.minimum.at``); a vertex is visible when its depth is within ``tol_rel * z`` of its cell's
nearest depth. ``cell_px`` defaults to 1.3 x (colour fx / depth fx), so a continuous surface
leaves no empty cells (one depth pixel covers ~2.9 colour pixels on a Kinect v2). Hidden vertices
take the colour position (UV) of the nearest visible vertex on the depth grid that is not on the
occluder (``cv2.distanceTransformWithLabels``, :func:`fill_hidden`), so no wrong colour is
sampled. The test is conservative by about one cell at an occluder's edge.

The texture is a tight crop of the colour frame around the visible vertices (plus
``margin_px``), optionally scaled, JPEG-encoded; UVs are in [0, 1], u right, v down from the
crop's top-left (glTF), pixel centres at (i + 0.5) / size.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from bodycast.camera import Calibration, Intrinsics


def project_to_color(points_depth: np.ndarray, calib: Calibration) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) depth-camera-space metres -> ((N, 2) float32 colour pixels (u, v), (N,) float32
    colour-camera z, metres)."""
    p = calib.depth_to_color(points_depth)
    ci = calib.color
    dist = np.asarray(ci.distortion, np.float64)
    z = p[:, 2]
    if dist.size and np.any(dist != 0) and len(p):
        cv_pts = np.stack([p[:, 0], -p[:, 1], z], -1)
        uv, _ = cv2.projectPoints(cv_pts.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), ci.K, dist)
        uv = uv.reshape(-1, 2)
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = np.stack([ci.cx_px + ci.fx_px * p[:, 0] / z, ci.cy_px - ci.fy_px * p[:, 1] / z], -1)
    return uv.astype(np.float32), z.astype(np.float32)


def reduced_color(calib: Calibration, k: int) -> Calibration:
    """The calibration of a colour image decoded at 1/k of its size (k = 1, 2, 4, 8): reduced
    pixel j covers full pixels k*j .. k*j + k - 1, so u_full = k * u + (k - 1) / 2."""
    if k == 1:
        return calib
    c = calib.color
    col = Intrinsics(-(-c.width_px // k), -(-c.height_px // k), c.fx_px / k, c.fy_px / k,
                     (c.cx_px - (k - 1) / 2) / k, (c.cy_px - (k - 1) / 2) / k, c.distortion)
    return Calibration(calib.depth, col, calib.R, calib.t_m, calib.source, calib.axes)


def default_cell_px(calib: Calibration) -> int:
    return max(1, int(np.ceil(1.3 * calib.color.fx_px / calib.depth.fx_px)))


def zbuffer_visible(uv: np.ndarray, z: np.ndarray, occ_uv: np.ndarray, occ_z: np.ndarray, size: tuple[int, int],
                    cell_px: int, tol_rel: float = 0.012) -> np.ndarray:
    """Visibility of N points (uv (N, 2) colour px, z (N,) m) given the occluder candidates
    (M, 2) / (M,) (which should include the points themselves), in a colour image of
    ``size`` = (width, height). Returns (N,) bool; points outside the image are not visible."""
    wc, hc = size
    gw, gh = -(-wc // cell_px), -(-hc // cell_px)
    zbuf = np.full(gw * gh, np.inf, np.float32)
    ok = (occ_z > 0) & np.isfinite(occ_uv).all(1) & (occ_uv[:, 0] >= 0) & (occ_uv[:, 0] < wc) \
        & (occ_uv[:, 1] >= 0) & (occ_uv[:, 1] < hc)
    cu = (occ_uv[ok, 0] + 0.5).astype(np.int32) // cell_px
    cv_ = (occ_uv[ok, 1] + 0.5).astype(np.int32) // cell_px
    np.minimum.at(zbuf, np.minimum(cv_, gh - 1) * gw + np.minimum(cu, gw - 1), occ_z[ok])
    inside = (z > 0) & np.isfinite(uv).all(1) & (uv[:, 0] >= -0.5) & (uv[:, 0] < wc - 0.5) \
        & (uv[:, 1] >= -0.5) & (uv[:, 1] < hc - 0.5)
    vis = np.zeros(len(z), bool)
    pu = (uv[inside, 0] + 0.5).astype(np.int32) // cell_px
    pv = (uv[inside, 1] + 0.5).astype(np.int32) // cell_px
    near = zbuf[np.minimum(pv, gh - 1) * gw + np.minimum(pu, gw - 1)]
    vis[inside] = z[inside] <= near + tol_rel * z[inside]
    return vis


def fill_hidden(uv: np.ndarray, visible: np.ndarray, grid_index: np.ndarray, z: np.ndarray | None = None,
                tol_m: float = 0.03, reach_px: int = 7) -> np.ndarray:
    """Give each hidden vertex the colour position of the nearest visible vertex on the depth
    grid that is not part of the occluder. ``uv`` (N, 2) colour px, ``visible`` (N,) bool,
    ``grid_index`` (h, w) int32 vertex per pixel (-1 none), ``z`` (N,) vertex depths, metres.

    The occluder is what hides a vertex: it is *nearer* and right beside it on the depth grid, so
    visible vertices more than ``tol_m`` in front of a hidden vertex within ``reach_px`` pixels
    are not used as colour donors (else the arm's colour would be copied onto the torso behind
    it). Returns a new (N, 2) float32 array (unchanged when all are visible or none)."""
    if visible.all() or not visible.any():
        return uv
    h, w = grid_index.shape
    flat = grid_index.ravel()
    has = flat >= 0
    vis_px = np.zeros(h * w, bool)
    vis_px[has] = visible[flat[has]]
    donor = vis_px.copy()
    if z is not None:
        zg = np.zeros(h * w, np.float32)
        zg[has] = z[flat[has]]
        zh = np.where(has & ~vis_px, zg, 0).astype(np.float32).reshape(h, w)
        zh_near = cv2.dilate(zh, np.ones((reach_px, reach_px), np.uint8)).ravel()  # deepest hidden nearby
        donor &= ~(zg < zh_near - tol_m)
        if not donor.any():
            donor = vis_px
    src = np.where(donor, 0, 1).astype(np.uint8).reshape(h, w)
    _, labels = cv2.distanceTransformWithLabels(src, cv2.DIST_L2, 3, labelType=cv2.DIST_LABEL_PIXEL)
    labels = labels.ravel()
    lut = np.zeros(int(labels.max()) + 1, np.int64)
    zero = np.flatnonzero(donor)
    lut[labels[zero]] = zero  # label of each donor pixel -> its flat index
    out = uv.copy()
    hidden_px = np.flatnonzero(has & ~vis_px)
    out[flat[hidden_px]] = uv[flat[lut[labels[hidden_px]]]]
    return out


@dataclass
class Texture:
    jpeg: bytes
    uv: np.ndarray  # (N, 2) float32 in [0, 1], glTF (v down)
    box_px: tuple[int, int, int, int]  # (x0, y0, x1, y1) of the crop in the colour frame, half-open
    scale: float
    crop_bgr: np.ndarray  # (h, w, 3) uint8 the JPEG's image (after scaling)


def crop_texture(color_bgr: np.ndarray, uv_px: np.ndarray, keep: np.ndarray | None = None, margin_px: int = 8,
                 scale: float = 1.0, jpeg_quality: int = 90) -> Texture:
    """Tight crop of (H, W, 3) uint8 ``color_bgr`` around ``uv_px`` (N, 2) colour pixels (the rows
    in ``keep`` only, when given) -> JPEG + normalized (N, 2) UVs into that crop."""
    hc, wc = color_bgr.shape[:2]
    sel = uv_px if keep is None else uv_px[keep]
    sel = sel[np.isfinite(sel).all(1)]
    if len(sel) == 0:
        sel = np.array([[0, 0], [wc - 1, hc - 1]], np.float32)
    x0 = int(max(0, np.floor(sel[:, 0].min()) - margin_px))
    y0 = int(max(0, np.floor(sel[:, 1].min()) - margin_px))
    x1 = int(min(wc, np.ceil(sel[:, 0].max()) + 1 + margin_px))
    y1 = int(min(hc, np.ceil(sel[:, 1].max()) + 1 + margin_px))
    x1, y1 = max(x1, x0 + 1), max(y1, y0 + 1)
    crop = color_bgr[y0:y1, x0:x1]
    if scale != 1.0:
        crop = cv2.resize(crop, (max(1, round((x1 - x0) * scale)), max(1, round((y1 - y0) * scale))),
                          interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(".jpg", crop, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    # colour pixel centre (x, y) -> crop coords; UV = (x - x0 + 0.5) / width (pixel centres at i + 0.5).
    uv = np.empty((len(uv_px), 2), np.float32)
    uv[:, 0] = (uv_px[:, 0] - x0 + 0.5) / (x1 - x0)
    uv[:, 1] = (uv_px[:, 1] - y0 + 0.5) / (y1 - y0)
    uv = np.clip(np.nan_to_num(uv, nan=0.0), 0.0, 1.0)
    return Texture(jpeg=buf.tobytes(), uv=uv, box_px=(x0, y0, x1, y1), scale=float(scale), crop_bgr=crop)
