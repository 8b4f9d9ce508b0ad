"""The texture atlas: charts, colour fidelity against the synthetic person, hole filling."""
import cv2
import numpy as np
from scipy.spatial import cKDTree

from services.rigger.atlas import bilinear, push_pull_fill

from rigger_data import capture, model


def test_push_pull_fills_holes_from_their_neighbourhood():
    img = np.zeros((64, 96, 3), np.float32)
    img[:, :48] = (200, 10, 10)
    img[:, 48:] = (10, 10, 200)
    known = np.ones((64, 96), bool)
    known[20:40, 10:30] = False  # a hole inside the left colour
    known[:, 90:] = False  # an unseen border
    out = push_pull_fill(img * known[..., None], known)
    assert np.allclose(out[known], img[known], atol=1e-3)
    assert np.abs(out[25:35, 15:25] - (200, 10, 10)).max() < 2
    assert np.abs(out[:, 92:] - (10, 10, 200)).max() < 2


def test_atlas_colours_match_what_the_camera_saw():
    from bodycast import makehuman
    from services.sensor.synthetic import render
    cap, gv, gf = capture(False)
    m, rep = model("skin", False)
    img = cv2.imdecode(np.frombuffer(m.texture_jpeg, np.uint8), cv2.IMREAD_COLOR)
    assert img.shape[1] == 2 * img.shape[0]
    H, W = img.shape[:2]
    got = bilinear(img, m.uv[:, 0] * W - 0.5, m.uv[:, 1] * H - 0.5)
    # expected: the synthetic shading of each truth vertex as lit in the frame that saw it
    n = render.vertex_normals(gv, gf)
    p = makehuman.load()
    lit_front = render.shade_vertices(n, p.colors)
    lit_back = render.shade_vertices(n * np.array([-1, 1, -1], np.float32), p.colors)
    want = np.where((n[:, 2] < 0)[:, None], lit_front, lit_back)
    _, j = cKDTree(gv).query(m.vertices_m)
    e = np.abs(got - want[j]).mean(1)
    print(f"\natlas colour error (0-255): mean {e.mean():.1f}, median {np.median(e):.1f}, p90 {np.quantile(e, .9):.1f}; "
          f"seen {100 * rep.seen_fraction:.1f} % of chart texels")
    assert e.mean() < 12 and np.median(e) < 5
    assert rep.seen_fraction > 0.9
    front = m.uv[:, 0] < 0.5
    assert 0.3 < front.mean() < 0.7  # two charts, front and back
