"""Mask cleaning: specks, nearby objects, pin holes, the depth gate; opencv and thesis rules."""
import numpy as np
import pytest

from services.segmenter.mask import clean_mask, count_holes, thesis_filter


def _scene(rng):
    bi = np.full((424, 512), 255, np.uint8)
    depth = np.full((424, 512), 3000, np.uint16)
    yy, xx = np.mgrid[0:424, 0:512]
    body = ((yy - 212) / 150.0) ** 2 + ((xx - 256) / 60.0) ** 2 < 1  # an upright ellipse
    bi[body] = 0
    depth[body] = 2000
    # salt noise around the body, a separate object labelled as the body (a chair leg), pin holes
    noise = (rng.random((424, 512)) < 0.01) & ~body
    bi[noise] = 0
    depth[noise] = 2000
    bi[100:140, 400:410] = 0
    depth[100:140, 400:410] = 2100
    holes = [(200, 250), (240, 270), (150, 240)]
    for r, c in holes:
        bi[r, c] = 255
    return bi, depth, body


@pytest.mark.parametrize("rule", ["opencv", "thesis"])
def test_clean_keeps_the_body_drops_noise_and_other_objects(rule):
    bi, depth, body = _scene(np.random.default_rng(0))
    m = clean_mask(bi, 0, depth, rule=rule)
    assert not m.mask[100:140, 400:410].any(), "the separate object survived"
    outside = m.mask & ~body
    assert outside.sum() < 20
    # the silhouette is kept: at most a thin rim lost
    assert (m.mask & body).sum() > 0.98 * body.sum()
    if rule == "opencv":
        assert m.holes == 0, "pin holes must be filled"
    assert m.removed_px > 0 and m.raw_px > m.valid_px * 0.99


def test_depth_gate_and_missing_depth():
    bi, depth, body = _scene(np.random.default_rng(1))
    depth[240:250, 245:255] = 0  # a patch without readings inside the body: a hole in the mesh
    m = clean_mask(bi, 0, depth, depth_range_m=(1.6, 2.4), close_iters=1)
    assert not m.valid[240:250, 245:255].any()
    assert m.holes == 1
    # a wall pixel labelled as the body (3 m) is outside the gate
    bi2 = bi.copy()
    bi2[200:260, 300:330] = 0  # touches the body's right side, but at the wall's depth
    m2 = clean_mask(bi2, 0, depth, depth_range_m=(1.6, 2.4))
    assert not m2.valid[200:260, 320:330].any()


def test_holes_are_counted():
    m = np.zeros((100, 100), np.uint8)
    m[10:90, 10:90] = 1
    m[30:36, 30:36] = 0
    m[60:70, 50:55] = 0
    assert count_holes(m) == 2
    m[50, 80] = 0  # a one-pixel hole: below min_hole_px
    assert count_holes(m, min_hole_px=4) == 2


def test_thesis_rule_exact_neighbour_counts():
    m = np.zeros((12, 12), np.uint8)
    m[2:8, 2:8] = 1
    # a square survives: corners (5 empty neighbours) are eroded, then restored (3 filled)
    assert (thesis_filter(m, 1) == m).all()
    speck = m.copy()
    speck[10, 10] = 1  # 8 empty neighbours: eroded, and nothing restores it
    assert (thesis_filter(speck, 1) == m).all()
    hole = m.copy()
    hole[4, 4] = 0  # restore only gives eroded pixels back: a hole stays (the opencv closing fills it)
    assert (thesis_filter(hole, 1) == hole).all()
    line = m.copy()
    line[10, 1:11] = 1  # a 1-pixel line: 6 empty neighbours -> eroded; 1-2 filled left -> not restored
    assert thesis_filter(line, 1)[10].sum() == 0


def test_empty_body_gives_an_empty_result():
    bi = np.full((424, 512), 255, np.uint8)
    depth = np.full((424, 512), 2000, np.uint16)
    m = clean_mask(bi, 0, depth)
    assert m.raw_px == 0 and m.valid_px == 0 and m.bbox == (0, 0, 0, 0)
