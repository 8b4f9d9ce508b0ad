"""Place the back view on the front view: Kabsch on the two skeletons, outline refinement, ICP.

Both views are in the camera space of their own frame (Kinect convention, metres). The result is
the rigid transform ``T (4, 4) float64`` with ``p_front = T @ p_back`` (homogeneous). The back
view's skeleton arrives mirrored by the segmenter, so joint ``j`` of both skeletons is the same
anatomical joint and the skeleton fit is a plain Kabsch over the joints both views track.

The skeleton fit is then refined by the views' outlines (:func:`silhouette_refine`): each view's
outer rim, placed and projected into the other camera, must lie on that camera's outline. It
fixes translation across the image and roll (the degrees of freedom an outline sees); depth,
pitch and yaw stay with the skeleton fit (see the measurements above SIL_DOF).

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
    sil_rmse_m: float = float("nan")  # RMS outline residual of the final T (both views' rims), metres at the body
    sil_points: int = 0  # rim points within the residual window (of both views)
    sil_shift_m: float = 0.0  # how far the outline refinement moved the back view (at its centroid)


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
                max_icp_shift_m: float = 0.08, use_icp: bool = True, use_silhouette: bool = True,
                max_sil_rmse_m: float = 0.02, max_sil_shift_m: float = 0.08) -> Alignment:
    """Back view (view.json field map) onto the front one -> :class:`Alignment`.

    Skeleton fit, then the outline refinement (``use_silhouette``), then ICP (``use_icp``).
    CaptureError("alignment_failed") when the skeletons do not fit (RMS > max_joint_rmse_m), the
    final placement's outlines disagree (fewer than half of the rim points within 4 px of the other
    camera's outline, or their RMS residual > max_sil_rmse_m), or the ICP residual exceeds
    max_icp_rmse_m. A refinement moving the view further than its max shift from where it started
    is rejected (the previous placement is kept). The outline residual is always measured."""
    Ts, jr, swapped = fit_turn(front, back)
    if jr > max_joint_rmse_m:
        raise CaptureError("alignment_failed",
                           f"skeletons do not fit: {100 * jr:.1f} cm RMS over trusted joints (limit {100 * max_joint_rmse_m:.1f} cm)")
    fm, bm = front["mesh"], back["mesh"]
    sil = (silhouette(fm), silhouette(bm))
    T, sil_shift = Ts, 0.0
    if use_silhouette:
        sf = silhouette_refine(fm, bm, Ts, _sil=sil)
        if np.isfinite(sf.rmse_m) and sf.shift_m <= max_sil_shift_m:
            T, sil_shift = sf.T, sf.shift_m
    rmse, pairs, shift = float("nan"), 0, 0.0
    if use_icp:
        keep_b, keep_f = ~_near_boundary(bm), ~_near_boundary(fm)
        src = np.asarray(bm["vertices_m"], np.float64)[keep_b]
        dst = np.asarray(fm["vertices_m"], np.float64)[keep_f]
        src_n, dst_n = _normals(bm)[keep_b], _normals(fm)[keep_f]
        if len(src) and len(dst):
            Ti, rmse, pairs = icp_point_to_plane(src, src_n, dst, dst_n, T)
            c = src.mean(0)
            shift = float(np.linalg.norm(apply(Ti, c[None]) - apply(T, c[None])))
            if np.isfinite(rmse) and shift <= max_icp_shift_m:
                T = Ti
            if np.isfinite(rmse) and rmse > max_icp_rmse_m:
                raise CaptureError("alignment_failed",
                                   f"surface residual {1000 * rmse:.1f} mm after ICP (limit {1000 * max_icp_rmse_m:.1f} mm)")
    sr = outline_residual(fm, bm, T, _sil=sil)
    if sr[2] >= 200 and (sr[1] < 0.5 * sr[2] or not sr[0] <= max_sil_rmse_m):
        raise CaptureError("alignment_failed",
                           f"the views' outlines disagree: {sr[1]} of {sr[2]} rim points within 4 px of the other "
                           f"camera's outline, residual {1000 * sr[0]:.1f} mm (limit {1000 * max_sil_rmse_m:.1f} mm)")
    return Alignment(T, Ts, jr, rmse, pairs, shift, swapped, sr[0], sr[1], sil_shift)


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


# -- silhouette refinement -------------------------------------------------------------------------
# Measured on the synthetic session (2.1 m): the two views share no surface, their rims are 1-5 cm
# apart in depth (the views end before the contour: each camera sees less than half of the body,
# and the segmenter drops faces at depth jumps), but each view's outer rim, placed by the true
# transform and projected into the other camera, lies on that camera's silhouette outline (median
# 0.5-0.9 px inside; 0.5 px = the outline itself). An outline fixes translation across the image
# (x, y) and roll (about the optical axis) well. Yaw moves it only by (rim depth gap) x angle
# (~0.4 px for 3 degrees) and came back within 0.5-1 degree but biased by ~0.5 degree with sensor
# noise, so it is off by default. Depth (z) and pitch barely move an outline; their only trace is
# perspective scale, which is biased (the far view's contour generator lies behind the near one's:
# fitting all six moved a perfect placement 32 mm towards the camera and tilted it 2 degrees), so
# those stay with the skeleton fit.
SIL_DOF = (2, 3, 4)  # rz, tx, ty of (rx, ry, rz, tx, ty, tz) about the back view's centroid, front frame


@dataclass
class Silhouette:
    """A view's outline in its own camera. Pixel coordinates are normalised image coordinates
    (X/Z, -Y/Z) divided by the view's pixel pitch ``h`` (recovered from its own depth grid, so no
    intrinsics are needed), shifted by ``o`` so that pixel centres fall on integers."""
    h: float  # pixel pitch, radians (1 / fx)
    o: np.ndarray  # (2,) offset, pixels
    sdf: np.ndarray  # (H, W) float32 signed distance to the outline, pixels (< 0 inside; -0.5 = rim pixel)
    gx: np.ndarray  # (H, W) float32 d sdf / d column
    gy: np.ndarray  # (H, W) float32 d sdf / d row
    rim: np.ndarray  # (R,) int indices of the view's boundary vertices on its outer outline
    depth_m: float  # median depth of the view's vertices, metres (pixels -> metres at the body)

    def pixels(self, P: np.ndarray) -> np.ndarray:
        """(N, 3) camera-space points -> (N, 2) float64 pixel coordinates (column, row)."""
        z = np.maximum(P[:, 2], 1e-6)
        return np.stack([P[:, 0] / z, -P[:, 1] / z], 1) / self.h - self.o

    def sample(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bilinear sdf (N,) and gradient (N, 2) at (N, 2) pixel coordinates (clamped to the image)."""
        H, W = self.sdf.shape
        x = np.clip(q[:, 0], 0, W - 1.001)
        y = np.clip(q[:, 1], 0, H - 1.001)
        x0, y0 = x.astype(np.int64), y.astype(np.int64)
        fx, fy = x - x0, y - y0

        def bl(im):
            return ((im[y0, x0] * (1 - fx) + im[y0, x0 + 1] * fx) * (1 - fy)
                    + (im[y0 + 1, x0] * (1 - fx) + im[y0 + 1, x0 + 1] * fx) * fy)
        return bl(self.sdf), np.stack([bl(self.gx), bl(self.gy)], 1)


def silhouette(mesh: dict, pad_px: int = 48) -> Silhouette:
    """The outline of a view mesh (a depth-grid mesh: one vertex per valid pixel) in its camera."""
    import cv2

    P = np.asarray(mesh["vertices_m"], np.float64)
    z = np.maximum(P[:, 2], 1e-6)
    n = np.stack([P[:, 0] / z, -P[:, 1] / z], 1)
    F = np.asarray(mesh["faces"], np.int64)
    e = np.abs(n[F[:, 1]] - n[F[:, 0]])  # grid edges: one of the two components is one pixel pitch
    step = e.max(1)
    h = float(np.median(step[step > 0])) if (step > 0).any() else 1.0 / 365.5
    q = n / h
    o = np.median(q - np.round(q), 0)
    q = q - o
    med = np.median(q, 0)
    inside = (P[:, 2] > 0.1) & (np.abs(q - med) < 2000).all(1)  # a stray vertex never blows up the image
    lo = np.floor(q[inside].min(0)) - pad_px
    o = o + lo
    q = q - lo
    W, H = int(np.ceil(q[inside, 0].max())) + pad_px + 1, int(np.ceil(q[inside, 1].max())) + pad_px + 1
    iq = np.round(q).astype(np.int64)
    m = np.zeros((H, W), np.uint8)
    m[iq[inside, 1], iq[inside, 0]] = 1
    m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))  # pinholes of a sparse grid
    din = cv2.distanceTransform(m, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    dout = cv2.distanceTransform(1 - m, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    sdf = np.where(m > 0, 0.5 - din, dout - 0.5).astype(np.float32)
    gy, gx = np.gradient(sdf)
    b = mesh.get("boundary")
    if b is None or len(b) != len(P):
        b = _near_boundary(mesh, rings=0)
    own = np.full(len(P), -np.inf, np.float32)
    own[inside] = sdf[iq[inside, 1], iq[inside, 0]]
    rim = np.flatnonzero(np.asarray(b).astype(bool) & (own > -1.0))  # outer outline, not occlusion rims
    return Silhouette(h, o, sdf, gx.astype(np.float32), gy.astype(np.float32), rim, float(np.median(P[:, 2])))


def _skew(v: np.ndarray) -> np.ndarray:
    """(N, 3) -> (N, 3, 3) cross-product matrices [v]x."""
    z = np.zeros(len(v))
    return np.stack([np.stack([z, -v[:, 2], v[:, 1]], 1), np.stack([v[:, 2], z, -v[:, 0]], 1),
                     np.stack([-v[:, 1], v[:, 0], z], 1)], 1)


def _increment(x: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(6,) (rotation vector, translation) about centre c -> (4, 4) left increment."""
    from scipy.spatial.transform import Rotation

    D = np.eye(4)
    D[:3, :3] = Rotation.from_rotvec(x[:3]).as_matrix()
    D[:3, 3] = x[3:] + c - D[:3, :3] @ c
    return D


def silhouette_residuals(T: np.ndarray, sf: Silhouette, sb: Silhouette, Pf: np.ndarray, Pb: np.ndarray,
                         c: np.ndarray, jac: bool = True):
    """Outline residuals (pixels) of the back view's outer rim in the front camera and of the
    front's in the back camera, for T (back -> front), and their Jacobians (N, 6) for a left
    increment (rotation vector, translation) about c (front frame). Returns (r, J, depth_m)."""
    R = T[:3, :3]
    Pr = apply(T, Pb[sb.rim])  # back rim in the front frame
    Qr = (Pf[sf.rim] - T[:3, 3]) @ R  # front rim in the back frame
    s1, g1 = sf.sample(sf.pixels(Pr))
    s2, g2 = sb.sample(sb.pixels(Qr))
    r = np.concatenate([s1, s2]) + 0.5
    if not jac:
        return r, None, np.concatenate([Pr[:, 2], Qr[:, 2]])

    def dpix(P, s):  # (N, 2, 3) d pixels / d point
        z = np.maximum(P[:, 2], 1e-6)
        J = np.zeros((len(P), 2, 3))
        J[:, 0, 0] = 1 / z
        J[:, 0, 2] = -P[:, 0] / z ** 2
        J[:, 1, 1] = -1 / z
        J[:, 1, 2] = P[:, 1] / z ** 2
        return J / s.h
    # front frame: P' = P + w x (P - c) + t  -> dP/dw = -[P - c]x, dP/dt = I
    A1 = np.concatenate([-_skew(Pr - c), np.broadcast_to(np.eye(3), (len(Pr), 3, 3))], 2)
    # back frame: Q' = Q - R^T (w x (p_f - c) + t) -> dQ/dw = R^T [p_f - c]x, dQ/dt = -R^T
    A2 = np.concatenate([R.T @ _skew(Pf[sf.rim] - c), np.broadcast_to(-R.T, (len(Qr), 3, 3))], 2)
    J1 = np.einsum("ni,nij,njk->nk", g1, dpix(Pr, sf), A1)
    J2 = np.einsum("ni,nij,njk->nk", g2, dpix(Qr, sb), A2)
    return r, np.concatenate([J1, J2]), np.concatenate([Pr[:, 2], Qr[:, 2]])


@dataclass
class SilhouetteFit:
    T: np.ndarray  # (4, 4) float64 refined back -> front
    rmse_px: float  # robust RMS outline residual (inliers), pixels
    rmse_m: float  # the same at the body (pixels x depth x pitch), metres
    inliers: int  # rim points used in the last step
    rim_points: int  # rim points of both views
    shift_m: float  # how far the refinement moved the back view (at its centroid)


def silhouette_refine(front_mesh: dict, back_mesh: dict, T0: np.ndarray, dof=SIL_DOF,
                      scales_px: tuple = (8.0, 4.0, 2.0), iters: int = 12, min_points: int = 200,
                      _sil: tuple | None = None) -> SilhouetteFit:
    """Rigid refinement of the back view's placement T0 (back -> front, (4, 4)) by its outline:
    each view's outer rim, placed and projected into the other camera, should lie on that
    camera's outline. Gauss-Newton with a Tukey kernel over a shrinking scale (pixels: the 8 px
    stage brings back starts up to 6 cm / 5 degrees off; a last 1 px stage was tried and lets the
    bottom outlines, which lie ~0.3 px outside, pull the view up by ~1 mm) on the
    degrees of freedom ``dof`` (indices into (rx, ry, rz, tx, ty, tz) about the back view's
    centroid, front frame; default: the three an outline fixes well, see SIL_DOF). With fewer than
    ``min_points`` rim points T0 comes back unchanged (its residual still reported)."""
    sf, sb = _sil or (silhouette(front_mesh), silhouette(back_mesh))
    Pf = np.asarray(front_mesh["vertices_m"], np.float64)
    Pb = np.asarray(back_mesh["vertices_m"], np.float64)
    c = apply(T0, Pb).mean(0)
    dof = np.asarray(dof)
    T = T0.copy()
    n_rim = len(sf.rim) + len(sb.rim)

    def resid(T, k):
        r, _, z = silhouette_residuals(T, sf, sb, Pf, Pb, c, jac=False)
        ok = np.abs(r) < k
        rm = float(np.sqrt(np.mean(r[ok] ** 2))) if ok.any() else float("nan")
        return rm, int(ok.sum()), float(np.median(z)) if len(z) else sf.depth_m

    if n_rim >= min_points:
        for k in scales_px:
            for _ in range(iters):
                r, J, _ = silhouette_residuals(T, sf, sb, Pf, Pb, c)
                u = r / k
                w = np.where(np.abs(u) < 1, (1 - u ** 2) ** 2, 0.0)  # Tukey biweight
                if (w > 0).sum() < min_points:
                    break
                Jd = J[:, dof]
                Jw = Jd * w[:, None]
                H = Jw.T @ Jd + 1e-6 * np.eye(len(dof))
                step = np.linalg.solve(H, -(Jw.T @ r))
                x = np.zeros(6)
                x[dof] = step
                T = _increment(x, c) @ T
                if np.linalg.norm(step) < 1e-6:
                    break
    rm, n_in, z = resid(T, 4.0)
    shift = float(np.linalg.norm(apply(T, c[None]) - apply(T0, c[None])))
    return SilhouetteFit(T, rm, rm * z * 0.5 * (sf.h + sb.h), n_in, n_rim, shift)


def outline_residual(front_mesh: dict, back_mesh: dict, T: np.ndarray, window_px: float = 4.0,
                     _sil: tuple | None = None) -> tuple[float, int, int]:
    """(RMS outline residual in metres at the body, points used, rim points) of placement T: both
    views' outer rim points projected into the other camera, distance to its outline, over the
    points within ``window_px`` (the rest are occluded or torn rims, or the placement is off).
    The RMS is nan when fewer than 50 points are within the window."""
    sf, sb = _sil or (silhouette(front_mesh), silhouette(back_mesh))
    Pf = np.asarray(front_mesh["vertices_m"], np.float64)
    Pb = np.asarray(back_mesh["vertices_m"], np.float64)
    r, _, z = silhouette_residuals(T, sf, sb, Pf, Pb, np.zeros(3), jac=False)
    ok = np.abs(r) < window_px
    if ok.sum() < 50:
        return float("nan"), int(ok.sum()), len(r)
    return float(np.sqrt(np.mean((r[ok] * z[ok]) ** 2)) * 0.5 * (sf.h + sb.h)), int(ok.sum()), len(r)
