"""Grid triangulation: quad cases, depth-jump cuts, winding/normals towards the camera, boundary."""
import numpy as np
import pytest

from bodycast.camera import Intrinsics, kinect2
from services.segmenter import depth_mesh
from segmenter_scenes import render

CAL = kinect2()
RAYS = depth_mesh.ray_grid(CAL.depth)


def _mesh(depth_mm, valid):
    rows, cols = np.flatnonzero(valid.any(1)), np.flatnonzero(valid.any(0))
    bbox = (rows[0], rows[-1] + 1, cols[0], cols[-1] + 1)
    return depth_mesh.grid_mesh(depth_mm, valid, RAYS, bbox, jump_rel=0.02)


def _edge_boundary(faces, n):
    """Brute force: vertices on edges used by exactly one face."""
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    uniq, cnt = np.unique(e, axis=0, return_counts=True)
    b = np.zeros(n, bool)
    b[uniq[cnt == 1].ravel()] = True
    return b


def test_ray_grid_matches_backproject_without_distortion():
    v, u = 100, 300
    p = CAL.depth.backproject(u, v, 2.0)
    assert np.allclose(RAYS[v, u] * 2.0, p[:2], atol=1e-6)


def test_ray_grid_undoes_distortion():
    intr = Intrinsics(512, 424, 365.0, 365.0, 256.0, 212.0, np.array([0.09, -0.27, 0.001, -0.001, 0.09]))
    rays = depth_mesh.ray_grid(intr)
    import cv2
    pts = np.stack([rays[..., 0], -rays[..., 1], np.ones(rays.shape[:2])], -1).reshape(-1, 1, 3)
    uv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), intr.K, intr.distortion)
    v, u = np.mgrid[0:424, 0:512]
    err = np.abs(uv.reshape(424, 512, 2) - np.stack([u, v], -1))
    assert np.percentile(err, 99) < 0.01


def test_plane_full_quads_two_triangles_each_winding_and_normals_towards_camera():
    depth = np.full((424, 512), 2000, np.uint16)
    valid = np.zeros((424, 512), bool)
    valid[100:110, 200:220] = True
    m = _mesh(depth, valid)
    assert len(m.vertices_m) == 10 * 20
    assert len(m.faces) == 2 * 9 * 19
    v = m.vertices_m.astype(np.float64)
    fn = np.cross(v[m.faces[:, 1]] - v[m.faces[:, 0]], v[m.faces[:, 2]] - v[m.faces[:, 0]])
    cen = v[m.faces].mean(1)
    # counter-clockwise seen from the camera: normals point back at the camera (origin)
    assert (np.einsum("ij,ij->i", fn, -cen) > 0).all()
    assert np.allclose(m.normals, [0, 0, -1], atol=1e-5)
    # boundary = the rectangle's outline
    expect = np.zeros((10, 20), bool)
    expect[[0, -1], :] = True
    expect[:, [0, -1]] = True
    got = np.zeros((424, 512), bool)
    got[m.pix[:, 0], m.pix[:, 1]] = m.boundary.astype(bool)
    assert (got[100:110, 200:220] == expect).all()


def test_three_valid_corners_give_one_triangle_of_those_corners():
    depth = np.full((424, 512), 2000, np.uint16)
    for missing in range(4):
        valid = np.zeros((424, 512), bool)
        valid[50:52, 60:62] = True
        r, c = divmod(missing, 2)
        valid[50 + r, 60 + c] = False
        m = _mesh(depth, valid)
        assert len(m.faces) == 1 and len(m.vertices_m) == 3
        v = m.vertices_m.astype(np.float64)
        n = np.cross(v[m.faces[0, 1]] - v[m.faces[0, 0]], v[m.faces[0, 2]] - v[m.faces[0, 0]])
        assert n[2] < 0, f"missing corner {missing}: triangle faces away from the camera"
        assert m.boundary.all()


def test_depth_jump_cuts_triangles_and_isolated_pixels_vanish():
    depth = np.full((424, 512), 2000, np.uint16)
    depth[:, 256:] = 2300  # a 30 cm step (> 2 % of 2 m)
    depth[200, 100] = 2500  # a flying pixel
    valid = np.zeros((424, 512), bool)
    valid[150:250, 200:300] = True
    valid[195:205, 95:105] = True
    m = _mesh(depth, valid)
    z = m.vertices_m[:, 2][m.faces]
    assert (z.max(1) - z.min(1) < 0.05).all()
    assert not np.any((m.pix[:, 0] == 200) & (m.pix[:, 1] == 100))
    # both sides of the step are open along the cut
    b = np.zeros((424, 512), bool)
    b[m.pix[:, 0], m.pix[:, 1]] = m.boundary.astype(bool)
    assert b[160:240, 255].all() and b[160:240, 256].all()


def test_slanted_surface_within_threshold_is_kept():
    # plane tilted 75 degrees about the vertical: neighbours differ by ~ pitch * tan(75) (< 2 % of z)
    v, u = np.mgrid[0:424, 0:512]
    x = (u - CAL.depth.cx_px) / CAL.depth.fx_px
    z = 2.0 / (1 - np.tan(np.radians(75)) * x)  # plane z = 2 + tan(75) * X
    ok = (z > 0.5) & (z < 4)
    depth = np.where(ok, np.round(z * 1000), 0).astype(np.uint16)
    valid = np.zeros((424, 512), bool)
    valid[150:250, 240:270] = True
    valid &= ok
    m = _mesh(depth, valid)
    assert len(m.faces) >= 0.95 * 2 * 99 * 29


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_grid_boundary_equals_edge_count_boundary_on_random_masks(seed):
    rng = np.random.default_rng(seed)
    depth = (2000 + rng.integers(-60, 60, (424, 512))).astype(np.uint16)
    valid = np.zeros((424, 512), bool)
    valid[100:160, 100:180] = rng.random((60, 80)) < 0.8
    m = _mesh(depth, valid)
    assert len(m.faces) > 100
    assert (m.boundary.astype(bool) == _edge_boundary(m.faces, len(m.vertices_m))).all()
    # every edge is used at most twice (manifold edges)
    e = np.sort(np.concatenate([m.faces[:, [0, 1]], m.faces[:, [1, 2]], m.faces[:, [2, 0]]]), axis=1)
    assert np.unique(e, axis=0, return_counts=True)[1].max() <= 2


def test_sphere_vertices_on_surface_normals_outward():
    c, r = np.array([0.1, 0.05, 2.0]), 0.3
    sc = render([(c, r, 0, None)])
    valid = sc["body_index"] == 0
    m = _mesh(sc["depth_mm"], valid)
    d = np.linalg.norm(m.vertices_m - c, axis=1) - r
    # mm rounding of the depth only (<= 0.5 mm along the ray)
    assert np.abs(d).max() < 0.0008
    out = (m.vertices_m - c) / np.linalg.norm(m.vertices_m - c, axis=1, keepdims=True)
    inner = m.boundary == 0
    assert np.median(np.einsum("ij,ij->i", m.normals[inner], out[inner])) > 0.99
    assert (np.einsum("ij,ij->i", m.normals[inner], out[inner]) > 0.5).all()
    # the silhouette (grazing) is open: boundary vertices sit at the rim
    assert m.boundary.sum() > 0
