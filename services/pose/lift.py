"""Lifting 2D colour landmarks to 3D with the depth image.

A landmark at colour pixel (u, v) lies on the colour camera's ray through that pixel. Where the
ray meets the surface is read from the depth image: the ray's point at a guessed distance is
projected into the depth image, a patch of depth pixels around it gives the front surface's
depth robustly (:func:`front_surface`), the distance is updated and the step repeated (the
5 cm colour-depth baseline moves the patch by well under a pixel after the first step).

Robust depth in a patch: samples with no reading (0) are ignored; the *front-most* cluster of
at least ``min_share`` of the valid samples within ``window_m`` wins, and its median is the
depth. A landmark visible in the colour image sits on the front-most surface along its ray, so
the background behind a silhouette edge and sparse flying pixels in between lose; a patch with
too few valid samples gives NaN (missing depth), which the caller infers another way
(:mod:`services.pose.kinect_map`).

Frames: colour and depth cameras in the Kinect convention (:mod:`bodycast.camera`), metres;
results are in the depth camera's space (the Kinect's camera space, where sensor.bodies lives).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bodycast.camera import Calibration, Intrinsics, backproject_pixels, project_points


def _distorted(intr: Intrinsics) -> bool:
    return bool(np.any(np.asarray(intr.distortion, np.float64) != 0))


def rays(intr: Intrinsics, uv: np.ndarray) -> np.ndarray:
    """(N, 2) pixels -> (N, 3) float64 ray directions with Z = 1 (camera space, distortion-aware)."""
    uv = np.asarray(uv, np.float64).reshape(-1, 2)
    if not _distorted(intr):
        return intr.backproject(uv[:, 0], uv[:, 1], np.ones(len(uv)))
    return backproject_pixels(intr, uv[:, 0], uv[:, 1], np.ones(len(uv)))


def project(intr: Intrinsics, p: np.ndarray) -> np.ndarray:
    """(N, 3) camera-space metres -> (N, 2) float64 pixels (distortion-aware)."""
    p = np.asarray(p, np.float64).reshape(-1, 3)
    if not _distorted(intr):
        return intr.project(p)
    return project_points(intr, p)


def sample_patches(depth_mm: np.ndarray, uv: np.ndarray, radius_px: int = 3) -> np.ndarray:
    """Depth samples around each pixel: (N, 2) float pixels on the depth grid ->
    (N, (2r+1)^2) float64 metres, NaN where there is no reading or the pixel is outside."""
    h, w = depth_mm.shape
    c = np.rint(np.asarray(uv, np.float64).reshape(-1, 2))
    c = np.where(np.isfinite(c), c, -10_000).astype(np.int64)
    d = np.arange(-radius_px, radius_px + 1)
    du, dv = np.meshgrid(d, d)
    u = c[:, :1] + du.ravel()[None]
    v = c[:, 1:] + dv.ravel()[None]
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    z = depth_mm[np.clip(v, 0, h - 1), np.clip(u, 0, w - 1)].astype(np.float64) / 1000.0
    return np.where(inside & (z > 0), z, np.nan)


def front_surface(samples_m: np.ndarray, window_m: float = 0.05, min_share: float = 0.2,
                  min_count: int = 3) -> np.ndarray:
    """(N, S) depth samples (metres, NaN = none) -> (N,) depth of the front-most cluster that
    holds at least ``min_share`` of the valid samples (and ``min_count``) within ``window_m``
    (its median), NaN where there is none."""
    s = np.sort(np.asarray(samples_m, np.float64), axis=1)  # NaNs last
    n_valid = np.sum(np.isfinite(s), axis=1)
    need = np.maximum(min_count, np.ceil(min_share * n_valid))
    # count[i, k]: samples within [s_k, s_k + window] (sorted rows: a searchsorted per row)
    upper = s + window_m
    count = (s[:, None, :] <= upper[:, :, None]).sum(-1) - np.arange(s.shape[1])[None]
    ok = np.isfinite(s) & (count >= need[:, None])
    rows = np.flatnonzero(ok.any(axis=1))
    out = np.full(len(s), np.nan)
    k = np.argmax(ok, axis=1)[rows]
    n = count[rows, k]
    # the median of the sorted run s[k : k + n]: its middle element(s)
    out[rows] = 0.5 * (s[rows, k + (n - 1) // 2] + s[rows, k + n // 2])
    return out


def lift(cal: Calibration, depth_mm: np.ndarray, uv_color: np.ndarray, z_guess_m=2.0, iterations: int = 2,
         radius_px: int = 3) -> "Lifted":
    """Colour landmarks -> surface points in depth-camera space.

    cal: the sensor's calibration; depth_mm (H, W) uint16 (depth grid, 0 = none); uv_color
    (N, 2) colour pixels; z_guess_m: scalar or (N,) starting distance along the colour camera's
    Z. Returns :class:`Lifted` (depth camera space)."""
    R = np.asarray(cal.R, np.float64)
    t = np.asarray(cal.t_m, np.float64)
    d_c = rays(cal.color, uv_color)  # colour camera rays, Z = 1
    d_d = d_c @ R  # the same directions in depth space: R^T d
    o_d = -(t @ R)  # the colour camera's centre in depth space: -R^T t
    zc = np.broadcast_to(np.asarray(z_guess_m, np.float64), (len(d_c),)).copy()
    zs = np.full(len(d_c), np.nan)
    centre = np.full((len(d_c), 2), np.nan)
    for _ in range(max(1, iterations)):
        p = o_d + d_d * zc[:, None]
        uv_d = project(cal.depth, p)
        # a patch whose centre pixel did not move reads the same samples: only the moved ones again
        c = np.rint(uv_d)
        moved = ~(c == centre).all(1)
        centre = c
        zs[moved] = front_surface(sample_patches(depth_mm, uv_d[moved], radius_px))
        good = np.isfinite(zs) & (np.abs(d_d[:, 2]) > 1e-9)
        zc = np.where(good, (zs - o_d[2]) / np.where(good, d_d[:, 2], 1.0), zc)
    ok = np.isfinite(zs)
    pts = o_d + d_d * zc[:, None]
    pts[~ok] = np.nan
    return Lifted(pts, ok, o_d, d_d)


@dataclass
class Lifted:
    """Lifted landmarks, depth camera space, metres: points (N, 3) float64 on the surface (NaN
    rows where the depth is missing), ok (N,) bool, and each landmark's colour ray as
    ``origin + lam * directions[i]`` (origin (3,): the colour camera's centre; directions
    (N, 3), unit colour-camera Z), for placing a landmark whose depth could not be read."""
    points: np.ndarray
    ok: np.ndarray
    origin: np.ndarray
    directions: np.ndarray
