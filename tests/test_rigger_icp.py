"""services/rigger/icp.py: point-to-plane ICP where two surfaces overlap."""
import numpy as np

from services.rigger.icp import icp_point_to_plane
from services.rigger.rigid import apply, increment


def _T(rotvec, t):
    return increment(np.r_[rotvec, t], np.zeros(3))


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
    src = apply(np.linalg.inv(true), P[b])  # the second patch in its own frame
    src_n = d[b] @ np.linalg.inv(true)[:3, :3].T
    T0 = _T([0.02, 0.3 + 0.03, 0], [0.07, 0.01, 0.1]) @ np.eye(4)
    T, rmse, pairs = icp_point_to_plane(src, src_n, P[a], d[a], T0, prior_t_m=1.0, prior_r_rad=1.0)
    err0 = np.linalg.norm(apply(T0, src) - P[b], axis=1).mean()
    err = np.linalg.norm(apply(T, src) - P[b], axis=1).mean()
    assert pairs > 500 and err < 0.05 * err0 and err < 0.002, (err0, err)


def _cylinder_patch(a0_deg, a1_deg, r=0.08, h=0.5, step=0.004, centre=(0.0, 0.0, 2.1)) -> dict:
    """A view-mesh field map: a grid over the cylinder of radius r (axis along y through centre)
    between angles a0..a1 degrees (0 = the side facing a camera at the origin), 4 mm spacing."""
    na, nh = int(np.ceil(np.radians(a1_deg - a0_deg) * r / step)) + 1, int(h / step) + 1
    A, Y = np.meshgrid(np.radians(np.linspace(a0_deg, a1_deg, na)), np.linspace(-h / 2, h / 2, nh))
    P = np.stack([r * np.sin(A), Y, -r * np.cos(A)], -1) + centre
    i = np.arange(na * nh).reshape(nh, na)
    q = i[:-1, :-1].ravel(), i[:-1, 1:].ravel(), i[1:, :-1].ravel(), i[1:, 1:].ravel()
    F = np.concatenate([np.stack([q[0], q[2], q[1]], 1), np.stack([q[1], q[2], q[3]], 1)])
    return {"vertices_m": P.reshape(-1, 3).astype(np.float32), "faces": F.astype(np.int32)}


def test_views_that_do_not_overlap_leave_the_placement_alone():
    # The back view continues the same curved surface past the end of the front view, 5 degrees
    # apart, at its true placement: there is nothing to align, so ICP must not move it. The old
    # rule (the front view's rim left out of the search) gave each back point a false partner one
    # ring inside the front's rim and moved the view 6 mm; on a low-poly 1.94 m figure such pairs
    # moved a perfect skeleton fit by ~40 mm (benchmarks.lib.persons rigify-tall, bench fidelity).
    from services.rigger.align import icp_refine

    front, back = _cylinder_patch(-70, 70), _cylinder_patch(75, 150)
    T, rmse, pairs, shift = icp_refine(front, back, np.eye(4))
    assert pairs < 150 and np.isnan(rmse) and shift == 0.0, (pairs, rmse, shift)
    assert np.allclose(T, np.eye(4))
