"""Quality figures of one view: sharpness of the colour, motion of the skeleton, completeness."""
from __future__ import annotations

import cv2
import numpy as np

# Joints whose Kinect positions are too noisy to judge stillness or motion by (hand tips, thumbs).
from bodycast.skeleton import INDEX

NOISY_JOINTS = tuple(INDEX[n] for n in ("HandTipLeft", "ThumbLeft", "HandTipRight", "ThumbRight"))
STEADY_JOINTS = np.array([i for i in range(25) if i not in NOISY_JOINTS])


def sharpness(crop_bgr: np.ndarray, at_px: np.ndarray | None = None) -> float:
    """Variance of the Laplacian (4-neighbour, green channel ~ luminance) of a (h, w, 3) uint8
    crop (higher = less blur). ``at_px`` (N, 2) float crop pixel positions (x, y): only the
    Laplacian at those pixels (the body) counts; None = the whole crop."""
    g = crop_bgr[..., 1] if crop_bgr.ndim == 3 else crop_bgr
    h, w = g.shape
    if h < 3 or w < 3:
        return 0.0
    if at_px is None or not len(at_px):
        lap = cv2.Laplacian(g, cv2.CV_32F, ksize=1)
        return float(np.var(lap))
    x = np.clip(at_px[:, 0].astype(np.int32), 1, w - 2)
    y = np.clip(at_px[:, 1].astype(np.int32), 1, h - 2)
    gi = g.astype(np.int32)
    lap = gi[y - 1, x] + gi[y + 1, x] + gi[y, x - 1] + gi[y, x + 1] - 4 * gi[y, x]
    return float(np.var(lap))


def motion(position_m: np.ndarray, prev_m: np.ndarray | None, state: np.ndarray | None = None) -> float:
    """Largest displacement (metres) of the steady joints between two (25, 3) skeletons; 0 when
    there is no previous one. Joints not tracked (state 0) in this frame are ignored."""
    if prev_m is None:
        return 0.0
    d = np.linalg.norm(np.asarray(position_m, np.float64) - np.asarray(prev_m, np.float64), axis=1)
    keep = np.zeros(25, bool)
    keep[STEADY_JOINTS] = True
    if state is not None:
        keep &= np.asarray(state) > 0
    d = d[keep]
    return float(d.max()) if d.size and np.isfinite(d).all() else 0.0
