"""Place the back view on the front view: Kabsch on the two skeletons, then rigid ICP.

Both views are in the camera space of their own frame (Kinect convention, metres). The result is
the rigid transform ``T (4, 4) float64`` with ``p_front = T @ p_back`` (homogeneous). The back
view's skeleton arrives mirrored by the segmenter, so joint ``j`` of both skeletons is the same
anatomical joint and the skeleton fit is a plain Kabsch over the joints both views track.

ICP is point-to-plane on the surface both views see: a pair is used only when its points are
within ``max_dist``, neither lies on (or next to) its view's rim, and their outward normals agree
(so the palm seen from the back is never pulled onto the back of the hand seen from the front).
Measured on the synthetic session (2.1 m): each camera sees less than half of the body, the two
views share no surface off their rims, so ICP finds too few pairs and the skeleton fit stands;
ICP on rim points instead moved a perfect skeleton fit by 7-12 mm (rims are different curves).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from bodycast.skeleton import INDEX, MIRROR, TRACKED, bones

# Joints stable enough for the skeleton fit (torso, shoulders, hips, elbows, knees): hands, feet and
# the head are noisy and move between the two captures.
TRUSTED = tuple(INDEX[n] for n in (
    "SpineBase", "SpineMid", "SpineShoulder", "Neck", "ShoulderLeft", "ShoulderRight", "HipLeft", "HipRight",
    "ElbowLeft", "ElbowRight", "KneeLeft", "KneeRight", "Head", "WristLeft", "WristRight", "AnkleLeft", "AnkleRight"))


class CaptureError(ValueError):
    """A capture the rigger cannot build a model from. ``reason`` is the drop-counter key."""

    def __init__(self, reason: str, detail: str):
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


@dataclass
class Alignment:
    T: np.ndarray  # (4, 4) float64, back camera space -> front camera space
    T_skeleton: np.ndarray  # (4, 4) float64 from the skeleton fit alone
    joint_rmse_m: float  # RMS distance of the trusted joints after the skeleton fit
    icp_rmse_m: float  # RMS point-to-plane residual of the ICP pairs (nan when no ICP ran)
    icp_pairs: int  # correspondences used in the last ICP iteration
    icp_shift_m: float  # how far ICP moved the back view from the skeleton fit (at its centroid)
    swapped: bool = False  # the back skeleton's left/right labels were exchanged for the fit


def kabsch(src: np.ndarray, dst: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    """(N, 3) src, (N, 3) dst -> (4, 4) float64 rigid T minimising sum w |T src - dst|^2."""
    src = np.asarray(src, np.float64)
    dst = np.asarray(dst, np.float64)
    w = np.ones(len(src)) if w is None else np.asarray(w, np.float64)
    w = w / w.sum()
    cs, cd = w @ src, w @ dst
    H = ((src - cs) * w[:, None]).T @ (dst - cd)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    R = Vt.T @ np.diag([1, 1, d]) @ U.T
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = cd - R @ cs
    return T


def apply(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(N, 3) points through a (4, 4) transform."""
    return np.asarray(p, np.float64) @ T[:3, :3].T + T[:3, 3]


def bone_lengths(position_m: np.ndarray) -> np.ndarray:
    """(24,) bone lengths (metres) in :func:`bodycast.skeleton.bones` order."""
    p = np.asarray(position_m, np.float64)
    return np.array([np.linalg.norm(p[c] - p[a]) for a, c in bones()])


def check_same_person(front: dict, back: dict, max_rel: float = 0.2) -> float:
    """Median relative difference of the trusted bones' lengths; CaptureError if > max_rel."""
    both = (np.asarray(front["tracking_state"]) == TRACKED) & (np.asarray(back["tracking_state"]) == TRACKED)
    lf, lb = bone_lengths(front["position_m"]), bone_lengths(back["position_m"])
    keep = [k for k, (a, c) in enumerate(bones()) if both[a] and both[c] and a in TRUSTED and c in TRUSTED]
    if len(keep) < 6:
        raise CaptureError("untracked", f"only {len(keep)} trusted bones tracked in both views")
    rel = np.abs(lf[keep] - lb[keep]) / np.maximum(0.5 * (lf[keep] + lb[keep]), 1e-6)
    med = float(np.median(rel))
    if med > max_rel:
        raise CaptureError("different_people",
                           f"bone lengths of the two views differ by {100 * med:.0f}% (median), limit {100 * max_rel:.0f}%")
    return med


def skeleton_fit(front: dict, back: dict, swap: bool = False) -> tuple[np.ndarray, float]:
    """Kabsch of the back skeleton onto the front one over trusted joints both views track, with
    one round of outlier rejection. ``swap``: exchange the back's left/right labels first.
    Returns (T (4, 4), RMS joint residual in metres)."""
    pf = np.asarray(front["position_m"], np.float64)
    pb = np.asarray(back["position_m"], np.float64)
    sb = np.asarray(back["tracking_state"])
    if swap:
        pb, sb = pb[MIRROR], sb[MIRROR]
    ok = (np.asarray(front["tracking_state"]) == TRACKED) & (sb == TRACKED)
    idx = np.array([j for j in TRUSTED if ok[j]])
    if len(idx) < 4:
        raise CaptureError("untracked", f"only {len(idx)} trusted joints tracked in both views")
    T = kabsch(pb[idx], pf[idx])
    r = np.linalg.norm(apply(T, pb[idx]) - pf[idx], axis=1)
    keep = r <= max(2.5 * np.median(r), 0.03)
    if keep.sum() >= 4 and not keep.all():
        idx = idx[keep]
        T = kabsch(pb[idx], pf[idx])
        r = np.linalg.norm(apply(T, pb[idx]) - pf[idx], axis=1)
    return T, float(np.sqrt(np.mean(r ** 2)))


def icp_point_to_plane(src: np.ndarray, src_n: np.ndarray, dst: np.ndarray, dst_n: np.ndarray, T0: np.ndarray,
                       max_dist: tuple = (0.04, 0.02, 0.012), iters: int = 8, min_cos: float = 0.5,
                       min_pairs: int = 150, prior_t_m: float = 0.02, prior_r_rad: float = 0.05,
                       sigma_m: float = 0.003) -> tuple[np.ndarray, float, int]:
    """Rigid point-to-plane ICP of (N, 3) src (normals src_n) onto (M, 3) dst (normals dst_n),
    metres, from T0. Pairs: nearest dst point within the stage's max_dist whose normal agrees
    (cos >= min_cos); Huber-weighted Gauss-Newton steps about the source centroid.

    Front and back overlap only where both see the surface edge-on, so the pairs' normals are
    nearly perpendicular to the optical axes and leave depth unconstrained: a Gaussian prior
    pulls the correction towards T0 (std prior_t_m, prior_r_rad; residual std sigma_m).
    Returns (T, rmse_m, pairs); with fewer than ``min_pairs`` pairs T0 comes back, rmse nan."""
    tree = cKDTree(dst)
    c = apply(T0, src).mean(0)
    rmse, npairs = float("nan"), 0
    lam = np.array([(sigma_m / prior_r_rad) ** 2] * 3 + [(sigma_m / prior_t_m) ** 2] * 3)
    tot = np.zeros(6)  # accumulated (rotation vector, translation) about c, relative to T0
    T = T0.copy()
    for stage, md in enumerate(max_dist):
        for _ in range(iters):
            p = apply(T, src)
            n_s = src_n @ T[:3, :3].T
            d, j = tree.query(p, distance_upper_bound=md)
            ok = np.isfinite(d)
            ok[ok] &= np.einsum("ij,ij->i", n_s[ok], dst_n[j[ok]]) >= min_cos
            if ok.sum() < min_pairs:
                return (T0, float("nan"), int(ok.sum())) if stage == 0 else (T, rmse, npairs)
            ps, q, n = p[ok] - c, dst[j[ok]] - c, dst_n[j[ok]]
            r = np.einsum("ij,ij->i", ps - q, n)
            hub = 0.3 * md
            w = np.where(np.abs(r) <= hub, 1.0, hub / np.maximum(np.abs(r), 1e-12))
            A = np.concatenate([np.cross(ps, n), n], 1)
            Aw = A * w[:, None]
            H = Aw.T @ A + np.diag(lam * w.sum())
            x = np.linalg.solve(H, -(Aw.T @ r) - lam * w.sum() * tot)
            tot = tot + x
            a, b, cc = x[:3]
            Rx = np.array([[1, -cc, b], [cc, 1, -a], [-b, a, 1]])
            U, _, Vt = np.linalg.svd(Rx)
            R = U @ Vt
            dT = np.eye(4)
            dT[:3, :3] = R
            dT[:3, 3] = x[3:] + c - R @ c
            T = dT @ T
            rmse, npairs = float(np.sqrt(np.mean(r ** 2))), int(ok.sum())
            if np.linalg.norm(x) < 1e-6:
                break
    return T, rmse, npairs


def align_views(front: dict, back: dict, max_joint_rmse_m: float = 0.08, max_icp_rmse_m: float = 0.015,
                max_icp_shift_m: float = 0.08, use_icp: bool = True) -> Alignment:
    """Back view (view.json field map) onto the front one -> :class:`Alignment`.

    CaptureError("alignment_failed") when the skeletons do not fit (RMS > max_joint_rmse_m) or
    the ICP residual exceeds max_icp_rmse_m. ICP moving the view further than max_icp_shift_m
    from the skeleton fit is rejected (the skeleton fit is kept)."""
    Ts, jr, swapped = fit_turn(front, back)
    if jr > max_joint_rmse_m:
        raise CaptureError("alignment_failed",
                           f"skeletons do not fit: {100 * jr:.1f} cm RMS over trusted joints (limit {100 * max_joint_rmse_m:.1f} cm)")
    T, rmse, pairs, shift = Ts, float("nan"), 0, 0.0
    if use_icp:
        fm, bm = front["mesh"], back["mesh"]
        keep_b, keep_f = ~_near_boundary(bm), ~_near_boundary(fm)
        src = np.asarray(bm["vertices_m"], np.float64)[keep_b]
        dst = np.asarray(fm["vertices_m"], np.float64)[keep_f]
        src_n, dst_n = _normals(bm)[keep_b], _normals(fm)[keep_f]
        if len(src) and len(dst):
            Ti, rmse, pairs = icp_point_to_plane(src, src_n, dst, dst_n, Ts)
            c = src.mean(0)
            shift = float(np.linalg.norm(apply(Ti, c[None]) - apply(Ts, c[None])))
            if np.isfinite(rmse) and shift <= max_icp_shift_m:
                T = Ti
            if np.isfinite(rmse) and rmse > max_icp_rmse_m:
                raise CaptureError("alignment_failed",
                                   f"surface residual {1000 * rmse:.1f} mm after ICP (limit {1000 * max_icp_rmse_m:.1f} mm)")
    return Alignment(T, Ts, jr, rmse, pairs, shift, swapped)


def facing_away_fraction(back_mesh: dict, T: np.ndarray) -> float:
    """Fraction of the back view's surface (area-weighted) whose outward normal, placed by T in
    the front frame, points away from the front camera: ~1 for the right placement of a back
    view (its surface is the far side of the body), ~0 for a front-facing placement."""
    V = apply(T, back_mesh["vertices_m"])
    F = np.asarray(back_mesh["faces"], np.int64)
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    c = V[F].mean(1)
    s = np.einsum("ij,ij->i", n, c)  # > 0: normal points away from the camera at the origin
    a = np.linalg.norm(n, axis=1)
    return float(a[s > 0].sum() / max(a.sum(), 1e-12))


def fit_turn(front: dict, back: dict) -> tuple[np.ndarray, float, bool]:
    """Skeleton fit that does not depend on the left/right convention of the back skeleton.

    A person seen from behind is labelled by the Kinect as if facing it, and the segmenter swaps
    the labels back; a source that already labels anatomically ends up swapped once too often.
    Both labelings are fitted; the one whose placement puts the back view's surface on the far
    side of the body (normals away from the front camera) wins. Returns (T, joint RMS, swapped)."""
    cands = []
    for swap in (False, True):
        try:
            T, r = skeleton_fit(front["body"], back["body"], swap)
        except CaptureError:
            if swap:
                raise
            continue
        cands.append((facing_away_fraction(back["mesh"], T), -r, swap, T, r))
    best = max(cands, key=lambda c: (c[0] > 0.5, c[1]))  # surface on the far side first, then the smaller residual
    _, _, swap, T, r = best
    return T, r, swap


def _near_boundary(mesh: dict, rings: int = 1) -> np.ndarray:
    """(N,) bool: open-boundary vertices of a view mesh and ``rings`` rings of neighbours. Rim
    samples are where a depth view is least reliable, and the two views' rims are different
    curves (each camera sees less than half of the body), so they never pair up."""
    F = np.asarray(mesh["faces"], np.int64)
    b = mesh.get("boundary")
    if b is None or len(b) != len(mesh["vertices_m"]):
        from .surface import edges_of
        u, c = edges_of(F)
        b = np.zeros(len(mesh["vertices_m"]), bool)
        b[u[c == 1].ravel()] = True
    b = np.asarray(b).astype(bool).copy()
    for _ in range(rings):
        b[F[b[F].any(1)].ravel()] = True
    return b


def _normals(mesh: dict) -> np.ndarray:
    """(N, 3) area-weighted outward vertex normals from the view mesh's own faces. The view's
    ``normals`` field is not used: the segmenter's (smoothed over the pixel grid) cost Poisson
    0.7 mm of mean error on the synthetic session (2.17 vs 1.45 mm)."""
    from .surface import vertex_normals
    return vertex_normals(np.asarray(mesh["vertices_m"], np.float64), np.asarray(mesh["faces"]))
