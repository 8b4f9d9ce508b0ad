"""Alignment of the back view on the front one: Kabsch, label conventions, ICP, same-person check."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bodycast.skeleton import MIRROR
from services.rigger import align
from services.rigger.align import CaptureError

from rigger_data import capture


def _T(rotvec, t):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = t
    return T


def test_kabsch_recovers_a_rigid_transform():
    rng = np.random.default_rng(1)
    src = rng.normal(size=(20, 3))
    T = _T([0.1, 2.9, -0.2], [0.3, -0.1, 4.0])
    assert np.allclose(align.kabsch(src, align.apply(T, src)), T, atol=1e-9)


def test_back_view_lands_on_the_far_side_of_the_body_for_either_label_convention():
    cap, gv, _ = capture(False)
    T, r, swapped = align.fit_turn(cap["front"], cap["back"])
    assert r < 1e-3 and abs(np.degrees(Rotation.from_matrix(T[:3, :3]).magnitude()) - 180) < 2
    assert align.facing_away_fraction(cap["back"]["mesh"], T) > 0.9
    # the same back view with its skeleton labelled the other way round gives the same placement
    b = dict(cap["back"])
    b["body"] = dict(b["body"], position_m=b["body"]["position_m"][MIRROR], tracking_state=b["body"]["tracking_state"][MIRROR])
    T2, r2, swapped2 = align.fit_turn(cap["front"], b)
    assert swapped2 != swapped and np.allclose(T2, T, atol=1e-6)
    # placed back-view points lie on the true surface (front frame)
    import open3d as o3d
    s = o3d.t.geometry.RaycastingScene()
    s.add_triangles(o3d.core.Tensor(gv), o3d.core.Tensor(capture(False)[2].astype(np.uint32)))
    d = s.compute_distance(o3d.core.Tensor(align.apply(T, cap["back"]["mesh"]["vertices_m"]).astype(np.float32))).numpy()
    assert d.mean() < 0.002


def test_icp_refines_a_perturbed_alignment_where_the_surfaces_overlap():
    # two overlapping patches of one ellipsoid: ICP must undo a 2 cm / 2 degree error
    rng = np.random.default_rng(0)
    u = rng.normal(size=(8000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    ax = np.array([0.12, 0.25, 0.08])
    P = u * ax + [0, 0, 2.0]
    d = u / ax
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    a, b = u[:, 0] > -0.4, u[:, 0] < 0.4
    true = _T([0, 0.3, 0], [0.05, 0.0, 0.1])
    src = align.apply(np.linalg.inv(true), P[b])  # the second patch in its own frame
    src_n = d[b] @ np.linalg.inv(true)[:3, :3].T
    T0 = _T([0.02, 0.3 + 0.03, 0], [0.07, 0.01, 0.1]) @ np.eye(4)
    T, rmse, pairs = align.icp_point_to_plane(src, src_n, P[a], d[a], T0, prior_t_m=1.0, prior_r_rad=1.0)
    err0 = np.linalg.norm(align.apply(T0, src) - P[b], axis=1).mean()
    err = np.linalg.norm(align.apply(T, src) - P[b], axis=1).mean()
    assert pairs > 500 and err < 0.05 * err0 and err < 0.002, (err0, err)


def test_no_shared_surface_leaves_icp_idle():
    # the views share no surface off their rims: ICP finds too few pairs and keeps the placement it
    # was given (the outline-refined skeleton fit, itself within 0.5 mm of the skeleton fit here)
    cap, _, _ = capture(False)
    al = align.align_views(cap["front"], cap["back"])
    assert al.icp_pairs < 150 and al.icp_shift_m == 0.0 and not np.isfinite(al.icp_rmse_m)
    assert al.sil_shift_m < 5e-4 and np.isfinite(al.sil_rmse_m)
    off = align.align_views(cap["front"], cap["back"], use_silhouette=False)
    assert np.allclose(off.T, off.T_skeleton) and off.sil_shift_m == 0.0 and np.isfinite(off.sil_rmse_m)


def test_same_person_check():
    cap, _, _ = capture(False)
    assert align.check_same_person(cap["front"]["body"], cap["back"]["body"]) < 0.01
    big = dict(cap["back"]["body"], position_m=cap["back"]["body"]["position_m"] * 1.4)
    with pytest.raises(CaptureError, match="bone lengths"):
        align.check_same_person(cap["front"]["body"], big)
