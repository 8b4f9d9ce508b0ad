"""One synthetic frame through ViewBuilder: a valid scan.view, consistent mesh arrays, outward
normals, JPEG colour decoded at full and at half size giving the same texture placement."""
import functools

import cv2
import numpy as np

from bodycast import codec
from services.segmenter.pipeline import Params, ViewBuilder
from services.segmenter.texture import reduced_color
from segmenter_data import frameset, source


@functools.cache
def _frame():
    return source("quick", True, False).frame(9)  # front stance


def _colours(view):
    tex = cv2.imdecode(np.frombuffer(view["mesh"]["texture_jpeg"], np.uint8), cv2.IMREAD_COLOR)
    h, w = tex.shape[:2]
    uv = view["mesh"]["uv"]
    return tex[np.clip((uv[:, 1] * h).astype(int), 0, h - 1), np.clip((uv[:, 0] * w).astype(int), 0, w - 1)].astype(float)


def test_view_is_a_valid_scan_view_with_consistent_arrays():
    f = _frame()
    b = ViewBuilder(source("quick", True, False).calibration, Params()).build(frameset(f), f.bodies[0])
    v = b.view
    parts = codec.encode(codec.make_header("scan_view", f.seq, f.stamp_ns, "kinect_camera"),
                         {"view": v, "scan_pose": b.scan_pose})
    back = codec.decode(parts)
    m = back["view"]["mesh"]
    n = len(m["vertices_m"])
    assert m["faces"].min() >= 0 and m["faces"].max() < n
    assert m["normals"].shape == (n, 3) and np.allclose(np.linalg.norm(m["normals"], axis=1), 1, atol=1e-4)
    assert m["uv"].shape == (n, 2) and m["uv"].min() >= 0 and m["uv"].max() <= 1
    assert set(np.unique(m["boundary"])) <= {0, 1} and 0 < m["boundary"].sum() < 0.3 * n
    # outward = towards the camera for what the camera sees
    towards = np.einsum("ij,ij->i", m["normals"], -m["vertices_m"]) > 0
    assert towards.mean() > 0.97
    assert b.scan_pose and v["facing"] == "towards" and v["valid_px"] > 10000 and v["holes"] <= 3
    assert v["sharpness"] > 0 and v["motion_m"] == 0.0
    x0, y0, x1, y1 = v["texture_box_px"]
    assert 0 <= x0 < x1 <= 1920 and 0 <= y0 < y1 <= 1080


def test_half_size_jpeg_decode_places_the_texture_the_same():
    f = _frame()
    cal = source("quick", True, False).calibration
    jpg = cv2.imencode(".jpg", f.color_bgr, [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes()
    views = []
    for k in (1, 2):
        fs = frameset(f)
        fs.color_bgr, fs.color_jpeg = None, jpg
        views.append(ViewBuilder(cal, Params(color_reduce=k)).build(fs, f.bodies[0]).view)
    full, half = views
    assert np.abs(full["texture_box_px"] - half["texture_box_px"]).max() <= 3
    inner = full["mesh"]["boundary"] == 0
    d = np.abs(_colours(full) - _colours(half)).max(1)[inner]
    assert np.median(d) < 12, np.median(d)
    # the reduced calibration maps pixel centres consistently: u_full = 2 u_half + 0.5
    p = np.array([[0.2, -0.3, 2.0], [-0.4, 0.5, 2.5]])
    uf = cal.color.project(cal.depth_to_color(p))
    r = reduced_color(cal, 2)
    uh = r.color.project(r.depth_to_color(p))
    assert np.allclose(uf, 2 * uh + 0.5)
