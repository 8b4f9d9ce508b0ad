"""Body mask cleaning: the tracked body's pixels of ``sensor.body_index``, cleaned.

Steps (all on the depth camera's grid, (H, W)):

1. ``raw = (body_index == body_number) & (depth_mm > 0)``, optionally gated to depths near the
   skeleton (``depth_gate_m`` around the joints' depth range), which removes floor and wall pixels
   the body-index segmentation sometimes leaks into.
2. Alternating erosion and dilation (OpenCV morphology):
   * ``rule="opencv"`` (default): an opening (``open_iters`` erosions, then as many dilations)
     with a ``kernel_px`` x ``kernel_px`` elliptical kernel removes specks and breaks thin
     bridges to nearby objects; a closing (``close_iters`` dilations then erosions) fills pin
     holes and narrow cracks. With the default 3x3 kernel an erosion drops a pixel that has
     *any* empty 8-neighbour (the thesis's rule needs 4), so one opening iteration is stronger
     than one thesis erosion but restores the silhouette exactly where the shape is wider than
     the kernel; a 3x3 closing sets a pixel with *any* filled neighbour whose neighbourhood is
     then fully filled, which is close to the thesis's "3 filled neighbours" restore.
   * ``rule="thesis"``: the thesis's own rank filter, computed with ``cv2.boxFilter`` neighbour
     counts: erode a pixel with >= 4 empty 8-neighbours, then restore an eroded pixel that has
     >= 3 filled 8-neighbours; ``open_iters`` rounds. It removes specks and 1-pixel lines and
     keeps straight edges and corners exactly, but fills no holes and cuts no 2-pixel bridge
     (read as "set any empty pixel with 3 filled neighbours" it would grow every straight edge by
     a pixel per round). Kept to compare against (tests do).
3. Keep only the largest 8-connected region (``cv2.connectedComponentsWithStats``).

``holes`` counts interior holes of the valid mask (cleaned mask with depth: what becomes the
mesh) with at least ``min_hole_px`` pixels (4-connected background components not reaching the
bounding box's border).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

BACKGROUND = 255


@dataclass
class MaskResult:
    mask: np.ndarray  # (H, W) bool: cleaned body mask (may include pixels without depth after closing)
    valid: np.ndarray  # (H, W) bool: mask & depth > 0 (the pixels that become vertices)
    raw_px: int  # pixels of the body in body_index before cleaning
    valid_px: int
    holes: int  # interior holes in the valid mask (>= min_hole_px)
    bbox: tuple[int, int, int, int]  # (r0, r1, c0, c1) rows/cols of the valid pixels, half-open; zeros when empty
    removed_px: int  # raw pixels removed by cleaning (noise, other objects)


def _kernel(k: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))


def thesis_filter(m: np.ndarray, rounds: int = 1, erode_empty: int = 4, restore_filled: int = 3) -> np.ndarray:
    """The thesis's neighbour rule on a (H, W) uint8 0/1 mask: per round, erode pixels with
    >= ``erode_empty`` empty 8-neighbours, then restore the eroded pixels that still have
    >= ``restore_filled`` filled 8-neighbours ("restore" gives pixels back, it never grows the
    mask past its input). Returns (H, W) uint8 0/1."""
    m = m.astype(np.uint8)
    for _ in range(rounds):
        n = cv2.boxFilter(m, cv2.CV_16S, (3, 3), normalize=False, borderType=cv2.BORDER_CONSTANT) - m
        e = (m.astype(bool) & ((8 - n) < erode_empty)).astype(np.uint8)
        n = cv2.boxFilter(e, cv2.CV_16S, (3, 3), normalize=False, borderType=cv2.BORDER_CONSTANT) - e
        m = (e.astype(bool) | (m.astype(bool) & (n >= restore_filled))).astype(np.uint8)
    return m


def largest_region(m: np.ndarray) -> np.ndarray:
    """(H, W) uint8 0/1 -> (H, W) bool: the largest 8-connected foreground region only."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    if n <= 1:
        return np.zeros(m.shape, bool)
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return labels == best


def count_holes(m: np.ndarray, min_hole_px: int = 4) -> int:
    """Interior holes (background regions enclosed by the mask, 4-connected) of at least
    ``min_hole_px`` pixels. ``m`` (h, w) 0/1 or bool."""
    inv = np.pad(~m.astype(bool), 1, constant_values=True).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(inv, connectivity=4)
    if n <= 2:
        return 0
    outside = labels[0, 0]
    areas = stats[1:, cv2.CC_STAT_AREA]
    ids = np.arange(1, n)
    return int(np.count_nonzero((ids != outside) & (areas >= min_hole_px)))


def clean_mask(body_index: np.ndarray, body_number: int, depth_mm: np.ndarray, *, rule: str = "opencv",
               kernel_px: int = 3, open_iters: int = 1, close_iters: int = 1,
               depth_range_m: tuple[float, float] | None = None, min_hole_px: int = 4) -> MaskResult:
    """Clean one body's mask. ``body_index`` (H, W) uint8, ``depth_mm`` (H, W) uint16 mm;
    ``depth_range_m`` = (near, far) metres gate (None = no gate). See the module docstring."""
    if body_index.shape != depth_mm.shape:
        raise ValueError(f"body_index {body_index.shape} and depth {depth_mm.shape} differ")
    raw = body_index == body_number
    raw_px = int(np.count_nonzero(raw))
    H, W = raw.shape
    mask = np.zeros((H, W), bool)
    valid = np.zeros((H, W), bool)
    if raw_px == 0:
        return MaskResult(mask=mask, valid=valid, raw_px=0, valid_px=0, holes=0, bbox=(0, 0, 0, 0), removed_px=0)
    # work on the body's bounding box (+ a margin for the morphology) only
    rows, cols = np.flatnonzero(raw.any(1)), np.flatnonzero(raw.any(0))
    pad = kernel_px * max(open_iters, close_iters, 1) + 2
    R0, R1 = max(0, rows[0] - pad), min(H, rows[-1] + 1 + pad)
    C0, C1 = max(0, cols[0] - pad), min(W, cols[-1] + 1 + pad)
    d = depth_mm[R0:R1, C0:C1]
    ok = d > 0
    if depth_range_m is not None:
        lo, hi = int(max(depth_range_m[0], 0) * 1000), int(depth_range_m[1] * 1000)
        ok &= (d >= lo) & (d <= hi)
    m8 = (raw[R0:R1, C0:C1] & ok).astype(np.uint8)
    if rule == "thesis":
        m8 = thesis_filter(m8, max(open_iters, 1))
    elif rule == "opencv":
        k = _kernel(kernel_px)
        if open_iters > 0:
            m8 = cv2.morphologyEx(m8, cv2.MORPH_OPEN, k, iterations=open_iters)
        if close_iters > 0:
            m8 = cv2.morphologyEx(m8, cv2.MORPH_CLOSE, k, iterations=close_iters, borderType=cv2.BORDER_CONSTANT,
                                  borderValue=0)
    else:
        raise ValueError(f"mask rule {rule!r}: expected opencv or thesis")
    sub = largest_region(m8)
    mask[R0:R1, C0:C1] = sub
    valid[R0:R1, C0:C1] = sub & ok
    valid_px = int(np.count_nonzero(valid))
    if valid_px:
        rows = np.flatnonzero(valid.any(1))
        cols = np.flatnonzero(valid.any(0))
        bbox = (int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1)
        r0, r1, c0, c1 = bbox
        holes = count_holes(valid[r0:r1, c0:c1], min_hole_px)
    else:
        bbox, holes = (0, 0, 0, 0), 0
    return MaskResult(mask=mask, valid=valid, raw_px=raw_px, valid_px=valid_px, holes=holes, bbox=bbox,
                      removed_px=int(np.count_nonzero(raw & ~mask)))
