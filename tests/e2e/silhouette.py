"""Is there a moving person in a video from a fixed camera? The receiver's video (front camera,
no HUD) shows a still room, so whatever differs from the per-pixel temporal median is the body."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Silhouettes:
    area: np.ndarray      # (F,) float, fraction of the frame covered by the moving body per frame
    centroid: np.ndarray  # (F, 2) float, (x, y) of that silhouette, pixels; NaN where empty
    change: np.ndarray    # (F - step,) float, fraction of pixels whose silhouette flips over `step` frames


def read_gray(path: str, every: int = 3, width: int = 320) -> np.ndarray:
    """(F, H, W) uint8 grey frames of a video, every ``every``-th one, scaled to ``width`` px."""
    import av
    import cv2
    out = []
    with av.open(path) as c:
        for i, f in enumerate(c.decode(c.streams.video[0])):
            if i % every == 0:
                g = f.to_ndarray(format="gray")
                out.append(cv2.resize(g, (width, int(round(g.shape[0] * width / g.shape[1]))), interpolation=cv2.INTER_AREA))
    return np.stack(out) if out else np.zeros((0, 1, 1), np.uint8)


def silhouettes(frames: np.ndarray, threshold: int = 18, step: int = 10) -> Silhouettes:
    """Per frame of ``frames`` ((F, H, W) uint8), the pixels more than ``threshold`` grey levels from
    the temporal median (the room), after a 3x3 opening that drops single-pixel codec noise."""
    import cv2
    bg = np.median(frames, axis=0).astype(np.int16)
    masks = np.abs(frames.astype(np.int16) - bg) > threshold
    k = np.ones((3, 3), np.uint8)
    masks = np.stack([cv2.morphologyEx(m.astype(np.uint8), cv2.MORPH_OPEN, k) > 0 for m in masks])
    area = masks.mean(axis=(1, 2))
    ys, xs = np.mgrid[0:frames.shape[1], 0:frames.shape[2]]
    n = masks.sum(axis=(1, 2))
    with np.errstate(invalid="ignore", divide="ignore"):
        cen = np.stack([(masks * xs).sum(axis=(1, 2)) / n, (masks * ys).sum(axis=(1, 2)) / n], axis=1)
    change = (masks[step:] ^ masks[:-step]).mean(axis=(1, 2)) if len(masks) > step else np.zeros(0)
    return Silhouettes(area, np.where(n[:, None] > 0, cen, np.nan), change)
