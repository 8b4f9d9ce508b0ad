"""Kinect-like sensor imperfections, each switchable.

- depth noise: Gaussian along the ray, sigma = 1.0 mm + 0.5 mm * (z / 1 m)^2 (1.5 mm at 1 m,
  3 mm at 2 m, 5.5 mm at 3 m), then rounded to whole millimetres like the real sensor;
- flying pixels: on the person's silhouette (a person pixel next to background more than 5 cm
  behind), about half the pixels on either side get a depth between the two surfaces, and some
  get no reading (0);
- joint jitter: Gaussian, 3 mm per axis;
- inferred joints: a joint with a surface more than 20 cm in front of it in the depth image
  (e.g. a hand behind the back) or outside the image is reported as inferred (state 1).
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from bodycast.camera import Intrinsics
from bodycast.skeleton import INFERRED, N_JOINTS, TRACKED


@dataclass(frozen=True)
class Imperfections:
    depth_noise: bool = True
    flying_pixels: bool = True
    joint_jitter: bool = True
    inferred_joints: bool = True

    @classmethod
    def of(cls, x) -> "Imperfections":
        """True/False (all on/off), an Imperfections, or a dict of the fields (fields not named
        keep their default: on)."""
        if isinstance(x, Imperfections):
            return x
        if isinstance(x, dict):
            return cls(**x)
        return cls(*([bool(x)] * len(fields(cls))))

    @property
    def any(self) -> bool:
        return any(getattr(self, f.name) for f in fields(self))


def noise_sigma_m(z_m: np.ndarray) -> np.ndarray:
    """Depth noise standard deviation (metres) at depth z (metres)."""
    return 0.001 + 0.0005 * np.asarray(z_m) ** 2


def add_depth_noise(z: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(H, W) float64 metres (inf = none) -> noisy copy."""
    ok = np.isfinite(z)
    out = z.copy()
    out[ok] += rng.standard_normal(int(ok.sum())) * noise_sigma_m(z[ok])
    return out


def flying_pixels(z: np.ndarray, person: np.ndarray, rng: np.random.Generator, jump_m: float = 0.05,
                  p_mix: float = 0.5, p_drop: float = 0.1) -> np.ndarray:
    """Mix depths across the person's silhouette edges. z (H, W) metres, person (H, W) bool."""
    try:
        from . import raster_jit
    except ImportError:  # pragma: no cover - numba is in requirements.txt
        raster_jit = None
    if raster_jit is not None:
        out = np.empty_like(z)
        raster_jit.flying_pixels(np.ascontiguousarray(z, np.float64), np.ascontiguousarray(person),
                                 rng.random(z.shape), rng.random(z.shape), jump_m, p_mix, p_drop, out)
        return out
    out = z.copy()
    H, W = z.shape
    zf = np.where(np.isfinite(z), z, 10.0)
    edge = np.zeros_like(person)
    partner = np.zeros(z.shape, np.float64)
    for dv, du in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        sh_p = np.zeros_like(person)
        sh_z = np.full(z.shape, 10.0)
        vs = slice(max(dv, 0), H + min(dv, 0))
        vd = slice(max(-dv, 0), H + min(-dv, 0))
        us = slice(max(du, 0), W + min(du, 0))
        ud = slice(max(-du, 0), W + min(-du, 0))
        sh_p[vd, ud] = person[vs, us]
        sh_z[vd, ud] = zf[vs, us]
        e = (person != sh_p) & (np.abs(sh_z - zf) > jump_m) & ~edge
        partner[e] = sh_z[e]
        edge |= e
    idx = np.nonzero(edge)
    n = len(idx[0])
    if n == 0:
        return out
    r = rng.random(n)
    a = rng.random(n)
    mix = r < p_mix
    drop = (r >= p_mix) & (r < p_mix + p_drop)
    zi = zf[idx]
    pz = partner[idx]
    newz = np.where(mix, zi * (1 - a * 0.8) + pz * a * 0.8, zi)
    newz = np.where(drop, np.inf, newz)
    newz = np.where(newz >= 9.99, np.inf, newz)
    out[idx] = newz
    return out


def to_mm(z: np.ndarray, max_m: float = 8.0) -> np.ndarray:
    """(H, W) float64 metres (inf = none) -> uint16 millimetres, 0 = no reading."""
    ok = np.isfinite(z) & (z > 0) & (z < max_m)
    out = np.zeros(z.shape, np.uint16)
    out[ok] = np.round(z[ok] * 1000.0).astype(np.uint16)
    return out


def jitter(joints: np.ndarray, rng: np.random.Generator, sigma_m: float = 0.003) -> np.ndarray:
    return joints + rng.standard_normal(joints.shape) * sigma_m


def tracking_states(joints: np.ndarray, z_clean: np.ndarray, intr: Intrinsics, behind_m: float = 0.2) -> np.ndarray:
    """(25,) uint8 states from joint visibility in the clean depth image (H, W) metres."""
    st = np.full(N_JOINTS, TRACKED, np.uint8)
    uv = intr.project(joints)
    u = np.round(uv[:, 0]).astype(np.int64)
    v = np.round(uv[:, 1]).astype(np.int64)
    inside = (u >= 0) & (u < intr.width_px) & (v >= 0) & (v < intr.height_px) & (joints[:, 2] > 0)
    st[~inside] = INFERRED
    for j in np.nonzero(inside)[0]:
        # the nearest surface in a 3x3 neighbourhood: occluded only if all of it is well in front
        patch = z_clean[max(v[j] - 1, 0):v[j] + 2, max(u[j] - 1, 0):u[j] + 2]
        if np.nanmax(np.where(np.isfinite(patch), patch, 99.0)) < joints[j, 2] - behind_m:
            st[j] = INFERRED
    return st
