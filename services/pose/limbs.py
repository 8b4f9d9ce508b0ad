"""Occlusion and missing depth along the limbs: bone lengths decide.

A landmark's 2D position is usually right even when it is occluded (the model infers it), but
the depth read there then belongs to the occluder: a hand behind the back reads the back, a
forearm crossing the body reads the chest. Along each limb chain (shoulder -> elbow -> wrist ->
hand landmarks; hip -> knee -> ankle -> heel / toe), parents first, a child whose distance from
its parent is not within ``tolerance`` of the bone's expected length — or whose depth is
missing — is placed on its own colour ray at the expected length from the parent (a ray-sphere
intersection). Of the two intersections the one whose depth offset from the parent agrees best
with the model's own 3D landmarks (``world_m``, depth differences scaled to metres) wins; with
no intersection, the ray's closest point to the sphere. Such landmarks are *inferred*.

Expected lengths (:class:`BoneLengths`) are running medians of the lengths measured when both
ends were visible with depth; until a bone has a few, only depthless landmarks are placed (at a
typical adult length).
"""
from __future__ import annotations

import numpy as np

from . import landmarks as L

#: (parent, child) landmark pairs, parents first, and typical adult lengths (metres)
BONES = (
    (L.LEFT_SHOULDER, L.LEFT_ELBOW, 0.29), (L.LEFT_ELBOW, L.LEFT_WRIST, 0.26),
    (L.LEFT_WRIST, L.LEFT_INDEX, 0.10), (L.LEFT_WRIST, L.LEFT_PINKY, 0.09), (L.LEFT_WRIST, L.LEFT_THUMB, 0.06),
    (L.RIGHT_SHOULDER, L.RIGHT_ELBOW, 0.29), (L.RIGHT_ELBOW, L.RIGHT_WRIST, 0.26),
    (L.RIGHT_WRIST, L.RIGHT_INDEX, 0.10), (L.RIGHT_WRIST, L.RIGHT_PINKY, 0.09), (L.RIGHT_WRIST, L.RIGHT_THUMB, 0.06),
    (L.LEFT_HIP, L.LEFT_KNEE, 0.42), (L.LEFT_KNEE, L.LEFT_ANKLE, 0.41),
    (L.LEFT_ANKLE, L.LEFT_HEEL, 0.07), (L.LEFT_ANKLE, L.LEFT_FOOT, 0.15),
    (L.RIGHT_HIP, L.RIGHT_KNEE, 0.42), (L.RIGHT_KNEE, L.RIGHT_ANKLE, 0.41),
    (L.RIGHT_ANKLE, L.RIGHT_HEEL, 0.07), (L.RIGHT_ANKLE, L.RIGHT_FOOT, 0.15),
)


_PARENT = np.array([a for a, _, _ in BONES])
_CHILD = np.array([b for _, b, _ in BONES])
_TYPICAL = np.array([t for _, _, t in BONES])


class BoneLengths:
    """Running median (last ``window`` good measurements) of each bone's length, metres: a ring
    buffer per bone; the medians are recomputed only for the bones a frame measured."""

    def __init__(self, window: int = 90, min_count: int = 5):
        self.window, self.min_count = int(window), int(min_count)
        self.buf = np.zeros((len(BONES), self.window))
        self.count = np.zeros(len(BONES), np.int64)  # measurements so far (ring position: count % window)
        self._median = np.full(len(BONES), np.nan)

    def expected(self) -> np.ndarray:
        """(len(BONES),) metres: the running median, NaN before ``min_count`` measurements."""
        return self._median.copy()

    def update(self, points: np.ndarray, good: np.ndarray) -> None:
        """Record the lengths of bones whose two landmarks are ``good`` (visible, with depth,
        as lifted: before any fix)."""
        good = np.asarray(good, bool)
        d = np.linalg.norm(points[_CHILD] - points[_PARENT], axis=1)
        ref = np.where(np.isfinite(self._median), self._median, _TYPICAL)
        # a wild value never enters the median
        k = np.flatnonzero(good[_PARENT] & good[_CHILD] & (0.5 * ref < d) & (d < 1.6 * ref))
        if not k.size:
            return
        self.buf[k, self.count[k] % self.window] = d[k]
        self.count[k] += 1
        ready = k[self.count[k] >= self.min_count]
        full = ready[self.count[ready] >= self.window]
        if full.size:
            self._median[full] = np.median(self.buf[full], axis=1)
        for b in ready[self.count[ready] < self.window]:  # still filling: the first count slots
            self._median[b] = np.median(self.buf[b, :self.count[b]])


def _on_ray(o, d, c, length, dz_want):
    """The point of ray o + lam d (lam > 0) at ``length`` from c whose depth offset from c is
    closest to dz_want; the ray's closest point to c when none is that far."""
    a = d @ d
    oc = o - c
    b = 2 * d @ oc
    cc = oc @ oc - length ** 2
    disc = b * b - 4 * a * cc
    if disc < 0:
        lam = -b / (2 * a)
        return o + lam * d
    r = np.sqrt(disc)
    cands = [o + lam * d for lam in ((-b - r) / (2 * a), (-b + r) / (2 * a)) if lam > 0]
    if not cands:
        return o - b / (2 * a) * d
    return min(cands, key=lambda p: abs((p[2] - c[2]) - dz_want))


def fix_limbs(points: np.ndarray, ok: np.ndarray, origin: np.ndarray, directions: np.ndarray,
              world_m: np.ndarray | None, lengths: np.ndarray, tolerance: float = 0.25
              ) -> tuple[np.ndarray, np.ndarray]:
    """points (33, 3) inside points (NaN = no depth), ok (33,) depth read; origin, directions:
    the landmarks' rays (:class:`services.pose.lift.Lifted`); world_m (33, 3) or None; lengths
    (len(BONES),) expected metres, NaN = not known yet: only a depthless child is placed then,
    at the typical length. Returns (points (33, 3), inferred (33,) bool)."""
    P = np.array(points, np.float64)
    inferred = ~np.asarray(ok, bool)
    scale = 1.0
    for k, (a, b, typical) in enumerate(BONES):
        if not np.isfinite(P[a]).all():
            continue
        L_exp = lengths[k]
        if np.isfinite(P[b]).all() and not inferred[b]:
            d = np.linalg.norm(P[b] - P[a])
            if not np.isfinite(L_exp) or abs(d - L_exp) <= tolerance * L_exp:
                continue
        if not np.isfinite(L_exp):
            L_exp = typical
        dz = 0.0
        if world_m is not None:
            wl = np.linalg.norm(world_m[b] - world_m[a])
            scale = L_exp / wl if wl > 1e-6 else 1.0
            dz = (world_m[b, 2] - world_m[a, 2]) * scale  # BlazePose z (away from the camera) is Kinect +Z
        P[b] = _on_ray(origin, directions[b], P[a], L_exp, dz)
        inferred[b] = True
    return P, inferred
