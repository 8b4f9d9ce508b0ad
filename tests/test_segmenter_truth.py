"""Mesh accuracy against the synthetic sensor's ground truth (the posed mesh, camera space).

Statistics (open3d RaycastingScene, exact point-to-triangle distances):
* accuracy: unsigned distance of every mesh vertex to the ground-truth surface; imperfections off:
  the maximum must be under 2 mm; imperfections on (depth noise ~3 mm at 2 m, flying pixels,
  joint jitter): the 95th percentile under 10 mm after cleaning;
* normals: angle between each vertex normal and the normal of the nearest ground-truth triangle;
  median under 6 degrees (clean: mm rounding remains) / 10 degrees (noisy);
* coverage: the visible ground-truth surface, sampled by 2 x 2 rays per depth pixel cast at the
  truth mesh, each hit weighted by the surface area it stands for (z^2 / (4 fx fy) / cos, cos
  clamped at 0.2); a hit is covered when the segmenter's mesh passes within one depth pixel
  (z / fx) of it. Imperfections off: >= 95 % of that area.
"""
import functools

import numpy as np
import open3d as o3d
import pytest

from services.segmenter.pipeline import Params, ViewBuilder
from segmenter_data import frameset, source, truth_frame

CASES = [("quick", 0.75), ("quick", 3.25)]  # facing the camera, facing away


def _scene(v, f):
    s = o3d.t.geometry.RaycastingScene()
    s.add_triangles(o3d.core.Tensor(np.ascontiguousarray(v, np.float32)),
                    o3d.core.Tensor(np.ascontiguousarray(f, np.uint32)))
    return s


@functools.cache
def _built(session, t, imperfections):
    f = truth_frame(session, t, imperfections)
    vb = ViewBuilder(source(session, imperfections, True).calibration, Params())
    return f, vb.build(frameset(f), f.bodies[0])


def _normal_error_deg(gt, b):
    cp = gt.compute_closest_points(o3d.core.Tensor(b.mesh.vertices_m))
    n = cp["primitive_normals"].numpy()
    return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", n, b.mesh.normals), -1, 1)))


def _coverage(f, built, cal):
    gt = _scene(f.truth["vertices_m"], f.truth["faces"])
    intr = cal.depth
    r0, r1, c0, c1 = built.mask.bbox
    r0, c0 = max(r0 - 10, 0), max(c0 - 10, 0)
    r1, c1 = min(r1 + 10, intr.height_px), min(c1 + 10, intr.width_px)
    v, u = np.mgrid[r0:r1:0.5, c0:c1:0.5]
    d = np.stack([(u + 0.25 - intr.cx_px) / intr.fx_px, -(v + 0.25 - intr.cy_px) / intr.fy_px, np.ones_like(u)], -1)
    rays = np.concatenate([np.zeros_like(d), d], -1).reshape(-1, 6).astype(np.float32)
    hit = gt.cast_rays(o3d.core.Tensor(rays))
    t = hit["t_hit"].numpy()
    ok = np.isfinite(t)
    dd = d.reshape(-1, 3)[ok]
    p = dd * t[ok, None]
    n = hit["primitive_normals"].numpy()[ok]
    cos = np.abs(np.einsum("ij,ij->i", n, dd / np.linalg.norm(dd, axis=1, keepdims=True)))
    w = p[:, 2] ** 2 / (4 * intr.fx_px * intr.fy_px) / np.maximum(cos, 0.2)
    ours = _scene(built.mesh.vertices_m, built.mesh.faces)
    dist = ours.compute_distance(o3d.core.Tensor(p.astype(np.float32))).numpy()
    covered = dist <= p[:, 2] / intr.fx_px
    return float(w[covered].sum() / w.sum()), float(w.sum())


@pytest.mark.parametrize("session,t", CASES)
def test_clean_depth_vertices_within_2mm_and_95_percent_coverage(session, t):
    f, b = _built(session, t, False)
    gt = _scene(f.truth["vertices_m"], f.truth["faces"])
    dist = gt.compute_distance(o3d.core.Tensor(b.mesh.vertices_m)).numpy()
    print(f"{session}@{t}s clean: {len(dist)} vertices, median {np.median(dist)*1e3:.3f} mm, "
          f"max {dist.max()*1e3:.3f} mm")
    assert dist.max() < 0.002
    ang = _normal_error_deg(gt, b)
    print(f"  normals: median {np.median(ang):.2f} deg, p90 {np.percentile(ang, 90):.2f} deg")
    assert np.median(ang) < 6  # the depth is still rounded to mm (0.5 mm over a 5.7 mm spacing)
    cov, area = _coverage(f, b, source(session, False, True).calibration)
    print(f"  coverage {cov:.4f} of {area:.3f} m^2 visible")
    assert cov >= 0.95


@pytest.mark.parametrize("session,t", CASES)
def test_noisy_depth_vertices_within_10mm_p95_after_cleaning(session, t):
    f, b = _built(session, t, True)
    gt = _scene(f.truth["vertices_m"], f.truth["faces"])
    dist = gt.compute_distance(o3d.core.Tensor(b.mesh.vertices_m)).numpy()
    p95, p99 = np.percentile(dist, [95, 99])
    print(f"{session}@{t}s noisy: median {np.median(dist)*1e3:.2f} mm, p95 {p95*1e3:.2f} mm, "
          f"p99 {p99*1e3:.2f} mm, max {dist.max()*1e3:.1f} mm")
    assert p95 < 0.010
    ang = _normal_error_deg(gt, b)
    print(f"  normals: median {np.median(ang):.2f} deg, p90 {np.percentile(ang, 90):.2f} deg")
    assert np.median(ang) < 10
    # cleaning matters: without the jump cut the flying pixels would stay in the mesh
    raw = ViewBuilder(source(session, True, True).calibration, Params(jump_rel=10.0, depth_gate_m=0, mask_open_iters=0))
    rb = raw.build(frameset(f), f.bodies[0])
    rd = gt.compute_distance(o3d.core.Tensor(rb.mesh.vertices_m)).numpy()
    assert np.percentile(rd, 99) > p99
