"""Depth-only body segmentation for ``sensor.body_index``, around a skeleton.

A depth pixel belongs to the body when its 3D point lies within the body's rough volume: a
capsule around each of the 24 bones of the skeleton (:data:`RADIUS_M` per bone, by the joint
the bone ends at) and not below the lowest foot (the floor the person stands on). Nothing but
the depth image, its intrinsics and the joints is used, so it works for any depth camera
(real sensor noise included: holes stay holes, flying pixels far off the body fall out).

Cost: only the pixels inside the skeleton's image bounding box (plus the largest radius), within
its depth range and above the floor are tested, one bone at a time in the bone's own image
window, each pixel until a bone holds it; the pixels' rays are computed once per calibration
(as x and y planes: a pixel's point at depth z is (x z, y z, z), no (H, W, 3) point cloud).
"""
from __future__ import annotations

import numpy as np

from bodycast.camera import Intrinsics
from bodycast.skeleton import INDEX, N_JOINTS, PARENTS

from .lift import project, rays

BACKGROUND = 255

#: (25,) capsule radius (metres) of the bone ending at each joint (SpineBase: the pelvis sphere)
RADIUS_M = np.full(N_JOINTS, 0.09)
for _n, _r in {"SpineBase": 0.17, "SpineMid": 0.19, "SpineShoulder": 0.19, "Neck": 0.09, "Head": 0.14,
               "ShoulderLeft": 0.12, "ShoulderRight": 0.12, "HipLeft": 0.16, "HipRight": 0.16,
               "KneeLeft": 0.11, "KneeRight": 0.11, "AnkleLeft": 0.09, "AnkleRight": 0.09,
               "FootLeft": 0.09, "FootRight": 0.09, "HandTipLeft": 0.07, "HandTipRight": 0.07,
               "ThumbLeft": 0.06, "ThumbRight": 0.06}.items():
    RADIUS_M[INDEX[_n]] = _r
_FEET = [INDEX[n] for n in ("FootLeft", "FootRight", "AnkleLeft", "AnkleRight")]


class Segmenter:
    """``mask(depth_mm, joints_m, states) -> (H, W) uint8`` body index (0 = body, 255 = not)
    for one depth camera (``intr``: its intrinsics, distortion included)."""

    def __init__(self, intr: Intrinsics, floor_margin_m: float = 0.02):
        self.intr = intr
        self.floor_margin_m = float(floor_margin_m)
        h, w = intr.height_px, intr.width_px
        v, u = np.mgrid[0:h, 0:w]
        r = rays(intr, np.stack([u.ravel(), v.ravel()], -1)).reshape(h, w, 3).astype(np.float32)
        # each pixel's ray (x, y, 1): its point at depth z is (x z, y z, z)
        self.rx, self.ry = np.ascontiguousarray(r[..., 0]), np.ascontiguousarray(r[..., 1])

    def mask(self, depth_mm: np.ndarray, joints_m: np.ndarray, states: np.ndarray | None = None,
             body_number: int = 0) -> np.ndarray:
        """depth_mm (H, W) uint16; joints_m (25, 3) depth camera space; states (25,) (joints
        with state 0 are left out). Returns (H, W) uint8: ``body_number`` on the body, 255 off it."""
        h, w = depth_mm.shape
        out = np.full((h, w), BACKGROUND, np.uint8)
        J = np.asarray(joints_m, np.float64)
        use = np.isfinite(J).all(1) & (J[:, 2] > 0.1)
        if states is not None:
            use &= np.asarray(states) > 0
        if use.sum() < 4:
            return out
        uv = project(self.intr, J[use])
        rmax = RADIUS_M.max()
        zmin = max(J[use, 2].min() - rmax, 0.1)
        pad = rmax * max(self.intr.fx_px, self.intr.fy_px) / zmin
        u0, u1 = int(max(np.floor(uv[:, 0].min() - pad), 0)), int(min(np.ceil(uv[:, 0].max() + pad) + 1, w))
        v0, v1 = int(max(np.floor(uv[:, 1].min() - pad), 0)), int(min(np.ceil(uv[:, 1].max() + pad) + 1, h))
        if u0 >= u1 or v0 >= v1:
            return out
        uvj = np.full((N_JOINTS, 2), np.nan)
        uvj[use] = uv
        z = depth_mm[v0:v1, u0:u1].astype(np.float32) / 1000.0
        rx, ry = self.rx[v0:v1, u0:u1], self.ry[v0:v1, u0:u1]
        # only pixels within the skeleton's depth range can be on it (the wall behind is most of the box)
        valid = (z > 0) & (z >= J[use, 2].min() - rmax) & (z <= J[use, 2].max() + rmax)
        # the floor: nothing below the lowest foot joint (along the body's up, SpineBase -> SpineShoulder)
        feet = [j for j in _FEET if use[j]]
        if feet and use[INDEX["SpineBase"]] and use[INDEX["SpineShoulder"]]:
            up = J[INDEX["SpineShoulder"]] - J[INDEX["SpineBase"]]
            up /= max(np.linalg.norm(up), 1e-9)
            lowest = min(J[j] @ up for j in feet) - self.floor_margin_m
            up = up.astype(np.float32)
            h_up = rx * up[0]  # each point's height along up: z (x up_x + y up_y + up_z)
            h_up += ry * up[1]
            h_up += up[2]
            h_up *= z
            valid &= h_up >= lowest
        body = _capsules(rx * z, ry * z, z, valid, self._bones(J, use, uvj), u0, v0)
        out[v0:v1, u0:u1][body] = body_number
        return out

    def _bones(self, J: np.ndarray, use: np.ndarray, uvj: np.ndarray) -> list[tuple]:
        """The bones with both ends used: (start point (3,) float32, bone vector (3,) float32,
        |bone|^2, radius^2, image window u_lo, v_lo, u_hi, v_hi): the ends' pixels +- the
        capsule's radius seen at its nearest depth, whole depth pixels, inclusive."""
        c = np.flatnonzero(use & use[_START])
        p = _START[c]
        r = RADIUS_M[c]
        bp = r * max(self.intr.fx_px, self.intr.fy_px) / np.maximum(np.minimum(J[p, 2], J[c, 2]) - r, 0.1)
        lo = np.floor(np.minimum(uvj[p], uvj[c]) - bp[:, None]).astype(np.int64)
        hi = np.ceil(np.maximum(uvj[p], uvj[c]) + bp[:, None]).astype(np.int64)
        ab = (J[c] - J[p]).astype(np.float32)
        ab2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
        return list(zip(J[p].astype(np.float32), ab, ab2.tolist(), (r * r).tolist(), *lo.T.tolist(), *hi.T.tolist()))


#: (25,) the joint the bone ending at each joint starts at (SpineBase: itself, the pelvis sphere)
_START = np.where(PARENTS >= 0, PARENTS, np.arange(N_JOINTS)).astype(np.int64)


def _capsules(X: np.ndarray, Y: np.ndarray, Z: np.ndarray, valid: np.ndarray, bones: list[tuple], u0: int,
              v0: int) -> np.ndarray:
    """(h, w) bool: which of the box's points (X, Y, Z (h, w), the box's corner at depth pixel
    (u0, v0)) lie in a capsule; each bone tests only the valid points in its window not already
    inside an earlier one."""
    gh, gw = valid.shape
    body = np.zeros((gh, gw), bool)
    for a, ab, ab2, r2, ulo, vlo, uhi, vhi in bones:
        i0, i1 = max(ulo - u0, 0), min(uhi - u0 + 1, gw)
        j0, j1 = max(vlo - v0, 0), min(vhi - v0 + 1, gh)
        if i0 >= i1 or j0 >= j1:
            continue
        sub = body[j0:j1, i0:i1]
        win = valid[j0:j1, i0:i1] & ~sub
        if not win.any():
            continue
        qx, qy, qz = X[j0:j1, i0:i1][win] - a[0], Y[j0:j1, i0:i1][win] - a[1], Z[j0:j1, i0:i1][win] - a[2]
        t = np.clip((qx * ab[0] + qy * ab[1] + qz * ab[2]) * (1.0 / ab2), 0.0, 1.0)
        qx -= t * ab[0]
        qy -= t * ab[1]
        qz -= t * ab[2]
        sub[win] = qx * qx + qy * qy + qz * qz <= r2
    return body
