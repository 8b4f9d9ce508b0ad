"""Colour lookup through the calibration: occlusion z-buffer, hidden-vertex fill, crop and UVs."""
import cv2
import numpy as np
import pytest

from bodycast.camera import Calibration, Intrinsics, kinect2
from services.segmenter import depth_mesh, texture
from segmenter_scenes import render, sphere_colour

BIG_C, BIG_R = np.array([0.0, 0.0, 2.0]), 0.3
SMALL_C, SMALL_R = np.array([0.06, 0.02, 1.45]), 0.04  # an "arm" in front, red
RED = (0, 0, 255)


@pytest.fixture(scope="module")
def scene():
    sc = render([(BIG_C, BIG_R, 0, None), (SMALL_C, SMALL_R, 0, RED)])
    cal = sc["calib"]
    valid = sc["body_index"] == 0
    rows, cols = np.flatnonzero(valid.any(1)), np.flatnonzero(valid.any(0))
    rays = depth_mesh.ray_grid(cal.depth)
    m = depth_mesh.grid_mesh(sc["depth_mm"], valid, rays, (rows[0], rows[-1] + 1, cols[0], cols[-1] + 1), 0.02)
    uv_px, zc = texture.project_to_color(m.vertices_m, cal)
    vis = texture.zbuffer_visible(uv_px, zc, uv_px, zc, (cal.color.width_px, cal.color.height_px),
                                  texture.default_cell_px(cal))
    return sc, cal, m, uv_px, zc, vis


def _sample(img, uv_px):
    x = np.clip(np.round(uv_px[:, 0]).astype(int), 0, img.shape[1] - 1)
    y = np.clip(np.round(uv_px[:, 1]).astype(int), 0, img.shape[0] - 1)
    return img[y, x].astype(float)


def test_projection_matches_the_calibration():
    cal = kinect2()
    p = np.array([[0.3, -0.2, 2.0], [-0.5, 0.4, 3.0]])
    uv, z = texture.project_to_color(p, cal)
    assert np.allclose(uv, cal.color.project(cal.depth_to_color(p)), atol=1e-3)
    assert np.allclose(z, p[:, 2])
    # with distortion: OpenCV's model on (X, -Y, Z)
    dist = np.array([0.05, -0.1, 0.0, 0.0, 0.02])
    c2 = Calibration(cal.depth, Intrinsics(1920, 1080, 1060.7, 1060.7, 959.5, 539.5, dist), cal.R, cal.t_m)
    uv2, _ = texture.project_to_color(p, c2)
    q = c2.depth_to_color(p)
    x, y = q[:, 0] / q[:, 2], -q[:, 1] / q[:, 2]
    r2 = x * x + y * y
    k = 1 + dist[0] * r2 + dist[1] * r2 ** 2 + dist[4] * r2 ** 3
    assert np.allclose(uv2, np.stack([959.5 + 1060.7 * x * k, 539.5 + 1060.7 * y * k], -1), atol=1e-3)


def test_colour_camera_hides_a_crescent_of_the_far_surface(scene):
    sc, cal, m, uv_px, zc, vis = scene
    far = m.vertices_m[:, 2] > 1.6
    hidden_far = far & ~vis
    # the depth camera sees past the small sphere where the colour camera (5 cm aside) does not
    assert hidden_far.sum() > 30
    # ... and these are exactly the far vertices whose colour pixel shows the red sphere
    col = _sample(sc["color_bgr"], uv_px)
    red = (col[:, 2] > 200) & (col[:, 1] < 40)
    assert red[far].sum() > 30
    assert (red & far & vis).sum() == 0
    # conservative by about a z-buffer cell at the occluder's edge, no more
    assert (far & ~vis).sum() <= 4 * (red & far).sum()
    # the near sphere is never hidden
    assert vis[~far].all()


def test_hidden_vertices_get_the_nearest_visible_colour_and_texture_matches_the_surface(scene):
    sc, cal, m, uv_px, zc, vis = scene
    uv = texture.fill_hidden(uv_px, vis, m.grid_index, m.vertices_m[:, 2])
    tex = texture.crop_texture(sc["color_bgr"], uv, keep=vis, margin_px=4, jpeg_quality=95)
    img = cv2.imdecode(np.frombuffer(tex.jpeg, np.uint8), cv2.IMREAD_COLOR)
    h, w = img.shape[:2]
    assert (w, h) == (tex.box_px[2] - tex.box_px[0], tex.box_px[3] - tex.box_px[1])
    px = np.stack([tex.uv[:, 0] * w - 0.5, tex.uv[:, 1] * h - 0.5], -1)
    got = _sample(img, px)
    far = m.vertices_m[:, 2] > 1.6
    raw = _sample(sc["color_bgr"], uv)
    assert not ((raw[:, 2] > 200) & (raw[:, 1] < 40) & far).any(), "the occluder's colour was copied onto the far surface"
    # in the JPEG, chroma subsampling smears the red edge by a pixel or two: allow a trace
    red = (got[:, 2] > 180) & (got[:, 1] < 60)
    assert red[far].sum() <= 3, "background/occluder colour bled onto the far surface"
    # visible far vertices: sampled colour = the analytic surface colour (away from band edges)
    want = sphere_colour(m.vertices_m.astype(float), BIG_C)
    q = m.vertices_m[:, 1] - BIG_C[1] + 1.0
    interior = np.abs(q / 0.05 - np.round(q / 0.05)) > 0.2
    sel = far & vis & interior & (m.boundary == 0)
    err = np.abs(got[sel] - want[sel]).max(1)
    assert np.median(err) < 12 and np.percentile(err, 95) < 40
    assert tex.uv.min() >= 0 and tex.uv.max() <= 1


def test_without_the_zbuffer_the_red_would_bleed(scene):
    """The check above can fail: sampling the raw projection puts red on the far surface."""
    sc, cal, m, uv_px, zc, vis = scene
    col = _sample(sc["color_bgr"], uv_px)
    far = m.vertices_m[:, 2] > 1.6
    assert ((col[:, 2] > 200) & (col[:, 1] < 40) & far).sum() > 30


def test_points_outside_the_colour_frame_are_not_visible():
    cal = kinect2()
    p = np.array([[0.0, 0.0, 2.0], [3.0, 0.0, 2.0]])
    uv, z = texture.project_to_color(p, cal)
    vis = texture.zbuffer_visible(uv, z, uv, z, (1920, 1080), 4)
    assert vis.tolist() == [True, False]
