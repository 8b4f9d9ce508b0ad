"""Automatic scan-frame selection: scanning pose, stillness, stances, the best frame of each.

* :func:`check_scanning_pose` — the scanning pose: arms raised sideways (both upper-arm-to-wrist
  directions 50-130 degrees from the body's down axis, pointing outwards, arms nearly straight),
  the whole body in view (every joint tracked or inferred and projected inside the depth image,
  the mask clear of the image border) and nothing occluding (no joint whose depth pixel shows
  something nearer than the joint by more than ``occluder_m`` outside the body mask; at most
  ``max_inferred`` inferred joints). Its verdict travels as the ``scan_pose`` flag of ``scan.view``
  (a schema field: the name stays).
* :class:`Selector` — a *stance* starts when the pose has been held still for ``still_s``
  (every steady joint, hand tips and thumbs excluded, within ``still_tol_m`` of its mean over
  that window, on the sensor clock) and lasts while the pose holds and no steady joint strays
  more than ``still_tol_m`` from the stance's anchor (that window's mean), up to ``stance_max_s``
  after its start (then it is decided, and the next stance needs the pose to break first).
  Frames after the first ``still_s`` are candidates; the stance's frame is the most complete,
  least blurred one: ``score = valid_px / max + sharpness / max - 0.02 * holes`` (maxima over the
  stance's candidates), ties to the least motion. Facing is decided for the whole stance from the
  summed per-frame facing scores (:mod:`services.segmenter.facing`).
* Auto capture: once one stance towards and one away have been seen, the pair is the capture
  (a later stance of the same facing replaces the earlier one until the capture is made). A
  stance whose facing stays unknown takes the opposite of the other stance's facing when that one
  is known. After an auto capture, automatic selection pauses until ``reset``.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from bodycast.camera import Intrinsics
from bodycast.skeleton import INDEX, NOT_TRACKED

from .facing import FacingParams, classify
from .quality import STEADY_JOINTS

ARMS = ((INDEX["ShoulderLeft"], INDEX["ElbowLeft"], INDEX["WristLeft"]),
        (INDEX["ShoulderRight"], INDEX["ElbowRight"], INDEX["WristRight"]))


@dataclass
class PoseCheck:
    ok: bool
    arms: bool
    in_view: bool
    unoccluded: bool
    abduction_deg: tuple[float, float]
    why: str = ""


def check_scanning_pose(joints_m: np.ndarray, state: np.ndarray, *, intr: Intrinsics | None = None,
                        depth_mm: np.ndarray | None = None, mask: np.ndarray | None = None,
                        bbox: tuple[int, int, int, int] | None = None, min_abduction_deg: float = 50.0,
                        max_abduction_deg: float = 130.0, min_straight: float = 0.8, occluder_m: float = 0.25,
                        max_inferred: int = 4) -> PoseCheck:
    """Scanning-pose test of one skeleton: ``joints_m`` (25, 3) metres camera space, ``state``
    (25,) uint8 tracking states; the image checks run when ``intr``/``depth_mm``/``mask``/``bbox``
    (the depth grid's intrinsics, (H, W) uint16 mm, (H, W) bool body mask, its (r0, r1, c0, c1))
    are given."""
    j = np.asarray(joints_m, np.float64)
    up = j[INDEX["SpineShoulder"]] - j[INDEX["SpineBase"]]
    up = up / (np.linalg.norm(up) or 1.0)
    mid = 0.5 * (j[INDEX["ShoulderLeft"]] + j[INDEX["ShoulderRight"]])
    abd = []
    arms_ok = True
    for sh, el, wr in ARMS:
        v = j[wr] - j[sh]
        L = np.linalg.norm(v)
        chain = np.linalg.norm(j[el] - j[sh]) + np.linalg.norm(j[wr] - j[el])
        a = float(np.degrees(np.arccos(np.clip(np.dot(v / (L or 1.0), -up), -1, 1))))
        abd.append(a)
        outward = np.dot(j[wr] - mid, j[sh] - mid) > 0
        arms_ok &= bool(min_abduction_deg <= a <= max_abduction_deg and L >= min_straight * chain and outward)
    why = [] if arms_ok else ["arms"]
    st = np.asarray(state)
    in_view = bool((st > NOT_TRACKED).all())
    unocc = int(np.count_nonzero(st == 1)) <= max_inferred
    if intr is not None:
        uv = intr.project(j)
        m = 3
        in_view &= bool(((uv[:, 0] >= m) & (uv[:, 0] < intr.width_px - m) & (uv[:, 1] >= m)
                         & (uv[:, 1] < intr.height_px - m) & (j[:, 2] > 0.3)).all())
        if bbox is not None and mask is not None:
            r0, r1, c0, c1 = bbox
            h, w = mask.shape
            in_view &= r0 > 0 and c0 > 0 and r1 < h and c1 < w
        if depth_mm is not None and mask is not None and in_view:
            u = np.clip(np.round(uv[:, 0]).astype(int), 0, intr.width_px - 1)
            v = np.clip(np.round(uv[:, 1]).astype(int), 0, intr.height_px - 1)
            z = depth_mm[v, u].astype(np.float64) / 1000.0
            nearer = (z > 0) & (z < j[:, 2] - occluder_m) & ~mask[v, u]
            unocc &= not bool(nearer.any())
    if not in_view:
        why.append("not_in_view")
    if not unocc:
        why.append("occluded")
    return PoseCheck(ok=arms_ok and in_view and unocc, arms=arms_ok, in_view=in_view, unoccluded=unocc,
                     abduction_deg=(abd[0], abd[1]), why=",".join(why))


@dataclass
class Candidate:
    t_s: float
    seq: int
    valid_px: int
    sharpness: float
    holes: int
    motion_m: float
    view: dict  # the view field map (view.json)
    source: object = None  # what to rebuild the view from at full colour resolution (pipeline.py), or None


@dataclass
class Stance:
    facing: str  # towards | away | unknown
    score: float  # mean facing score
    t0_s: float
    t1_s: float
    frames: int
    best: Candidate
    candidates: int


@dataclass
class SelectorParams:
    """Stance detection (module docstring), seconds on the sensor clock and metres. The stance's
    facing threshold is the views' own (``FacingParams.threshold``, given to :class:`Selector`)."""
    still_s: float = 0.5
    still_tol_m: float = 0.03
    stance_max_s: float = 1.0
    keep: int = 6  # best candidate frames kept per stance


def _score(c: Candidate, vmax: float, smax: float) -> float:
    return c.valid_px / max(vmax, 1.0) + c.sharpness / max(smax, 1e-9) - 0.02 * c.holes


@dataclass
class _Open:
    t0: float
    anchor: np.ndarray
    frames: int = 0
    facing_sum: float = 0.0
    cands: list = field(default_factory=list)
    vmax: float = 0.0
    smax: float = 0.0
    t_last: float = 0.0
    done: bool = False  # reached stance_max_s: finalized, waiting for the pose to break


class Selector:
    """Feed every built view with :meth:`update`; it returns a :class:`Stance` when one ends."""

    def __init__(self, p: SelectorParams = SelectorParams(), facing_threshold: float = FacingParams.threshold):
        self.p = p
        self.facing_threshold = facing_threshold  # the views' own (FacingParams.threshold)
        self.window: deque = deque()  # (t_s, (S, 3) steady joints) of consecutive pose frames
        self.open: _Open | None = None
        self.stances: list[Stance] = []

    def reset(self) -> None:
        self.window.clear()
        self.open = None

    def update(self, t_s: float, joints_m: np.ndarray, in_pose: bool, facing_score: float, cand: Candidate | None,
               ) -> Stance | None:
        """One frame: sensor time (s), (25, 3) joints, scan-pose flag, facing score, the frame's
        candidate data (None = no usable view). Returns a finished stance or None."""
        out = None
        steady = np.asarray(joints_m, np.float64)[STEADY_JOINTS]
        o = self.open
        if o is not None:
            strayed = float(np.max(np.linalg.norm(steady - o.anchor, axis=1)))
            if not in_pose or strayed > self.p.still_tol_m or cand is None:
                out = self._close()
                self.window.clear()
            elif not o.done:
                o.frames += 1
                o.facing_sum += facing_score
                o.t_last = t_s
                self._add(o, cand)
                if t_s - o.t0 >= self.p.stance_max_s:
                    out = self._close(keep_open=True)
                return out
            else:
                return None
        if not in_pose or cand is None:
            self.window.clear()
            return out
        self.window.append((t_s, steady, facing_score))
        while len(self.window) > 1 and t_s - self.window[1][0] >= self.p.still_s - 1e-6:
            self.window.popleft()  # keep the window just spanning still_s
        # still over the whole window, and the window spans still_s (frames at both ends)
        pts = np.stack([w[1] for w in self.window])
        mean = pts.mean(0)
        spread = float(np.max(np.linalg.norm(pts - mean, axis=2)))
        if spread > self.p.still_tol_m:
            # drop the oldest frames until the rest are still again
            while len(self.window) > 1:
                self.window.popleft()
                pts = np.stack([w[1] for w in self.window])
                mean = pts.mean(0)
                if float(np.max(np.linalg.norm(pts - mean, axis=2))) <= self.p.still_tol_m:
                    break
            return out
        if t_s - self.window[0][0] >= self.p.still_s - 1e-6:
            o = _Open(t0=self.window[0][0], anchor=mean, frames=len(self.window),
                      facing_sum=float(sum(w[2] for w in self.window)), t_last=t_s)
            self._add(o, cand)
            self.open = o
        return out

    def _add(self, o: _Open, c: Candidate) -> None:
        o.vmax = max(o.vmax, c.valid_px)
        o.smax = max(o.smax, c.sharpness)
        o.cands.append(c)
        if len(o.cands) > self.p.keep:
            o.cands.sort(key=lambda k: (-_score(k, o.vmax, o.smax), k.motion_m))
            del o.cands[self.p.keep:]

    def _close(self, keep_open: bool = False) -> Stance | None:
        o = self.open
        if keep_open:
            o.done = True
        else:
            self.open = None
        if o is None or not o.cands:
            return None
        best = sorted(o.cands, key=lambda k: (-_score(k, o.vmax, o.smax), k.motion_m))[0]
        mean = o.facing_sum / max(o.frames, 1)
        st = Stance(facing=classify(mean, self.facing_threshold), score=mean, t0_s=o.t0, t1_s=o.t_last,
                    frames=o.frames, best=best, candidates=len(o.cands))
        o.cands = []
        self.stances = [*self.stances[-7:], st]  # a short history (they hold views)
        return st

    def flush(self) -> Stance | None:
        """End the open stance (end of input)."""
        if self.open is None or self.open.done:
            self.open = None
            return None
        return self._close()


def pair_stances(front: Stance | None, back: Stance | None, unknown: list[Stance]) -> tuple[Stance | None, Stance | None]:
    """Fill a missing side from a stance of unknown facing (the latest one) when the other is known."""
    if unknown:
        if front is not None and back is None:
            back = unknown[-1]
        elif back is not None and front is None:
            front = unknown[-1]
    return front, back
