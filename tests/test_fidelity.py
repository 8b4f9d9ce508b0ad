"""benchmarks/fidelity.py and benchmarks/lib/persons.py: the moving body at the receiver against the
ground truth, and the test persons the project has never seen. Figures are sanity bounds, not
targets (the targets live in the benchmark's report)."""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from benchmarks import fidelity
from benchmarks.lib import persons

ROOT = Path(__file__).resolve().parent.parent
FIELDS = ("frames", "mean_surface_error_mm", "p95_surface_error_mm", "silhouette_iou", "side_silhouette_iou", "per_part",
          "method", "skinning", "imperfections", "per_frame", "worst_frame", "person", "person_height_m", "bind_pose")


@pytest.fixture(scope="module")
def result():
    return fidelity.measure(frames=3, samples=5000)


def test_measure_gives_the_fields_and_sane_values(result, tmp_path):
    r = fidelity.public(result)
    assert set(FIELDS) <= set(r), sorted(set(FIELDS) - set(r))
    assert r["frames"] == len(r["per_frame"]) == 3 and r["method"] == "skin" and r["skinning"] == "dqs"
    assert r["imperfections"] is True and r["person"] == "makehuman" and 1.5 < r["person_height_m"] < 1.8
    assert 0 < r["mean_surface_error_mm"] < 20 and r["mean_surface_error_mm"] <= r["p95_surface_error_mm"]
    for k in ("silhouette_iou", "side_silhouette_iou"):
        assert 0.8 < r[k] <= 1.0, (k, r[k])
    assert set(r["per_part"]) == set(fidelity.PARTS) and all(p["samples"] > 0 for p in r["per_part"].values())
    stamps = [f["stamp_ns"] for f in r["per_frame"]]
    assert stamps == sorted(stamps) and r["worst_frame"] in r["per_frame"]
    assert r["worst_frame"]["mean_mm"] == max(f["mean_mm"] for f in r["per_frame"])
    b = r["bind_pose"]
    assert 0 < b["near_mean_mm"] < 20 and 0 < b["far_mean_mm"] < 20
    import json
    json.dumps(r)  # what --json prints
    png = fidelity.render_worst(result, tmp_path / "worst.png")
    assert Path(png).stat().st_size > 10_000


def test_render_worst_refuses_a_result_read_back_from_json(result, tmp_path):
    with pytest.raises(ValueError, match="_worst"):
        fidelity.render_worst(fidelity.public(result), tmp_path / "x.png")


def test_a_session_without_motion_is_a_clear_error():
    with pytest.raises(fidelity.FidelityError, match="no motion phase"):
        fidelity.measure(session="quick", frames=1)


@pytest.fixture(scope="module")
def barrel(tmp_path_factory):
    return persons.make_person("barrel", tmp_path_factory.mktemp("persons"))


def test_a_person_the_rigger_cannot_model_is_one_clear_error(barrel):
    from services.rigger.errors import CaptureError

    glb, jm = barrel
    with pytest.raises(CaptureError) as e:
        fidelity.measure(person=glb, joint_map=jm, frames=1, samples=1000)
    assert e.value.reason == "untracked"
    # and at the command line: one line on stderr, exit 2, no traceback
    env = {k: v for k, v in os.environ.items() if k != "BODYCAST_DEBUG"}
    r = subprocess.run([sys.executable, "-m", "bodycast.cli", "bench", "fidelity", "--person", str(glb),
                        "--joint-map", str(jm), "--frames", "1"], capture_output=True, text=True, timeout=180, env=env,
                       cwd=ROOT)
    lines = [s for s in r.stderr.splitlines() if s.startswith("bodycast ")]
    assert r.returncode == 2 and "Traceback" not in r.stderr and len(lines) == 1 and "untracked" in lines[0], r.stderr[-1500:]


def test_the_persons_generator_writes_a_gltf_the_sensor_reads(tmp_path):
    from services.sensor.synthetic.gltf_person import load_gltf_person

    glb, jm = persons.make_person("rigify-tall", tmp_path)
    p = load_gltf_person(glb, jm)
    assert abs(p.height_m - 1.94) < 0.01
    assert {"spine", "spine.003", "upper_arm.L", "thigh.L"} <= set(p.bone_names)
    assert len(p.faces) < 4000 and p.skin_weights.shape == (len(p.vertices), 4)
    np.testing.assert_allclose(p.skin_weights.sum(1), 1.0, atol=1e-5)
    # SpineMid at mid-depth of the trunk (MakeHuman's sits 46 mm from its back): rays through it
    # front to back and back to front hit the trunk's surface as far in front of it as behind it
    import open3d as o3d
    sm = p.kinect_map["SpineMid"][1].astype(np.float32)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(p.vertices.astype(np.float32)), o3d.core.Tensor(p.faces.astype(np.uint32)))
    rays = np.array([[*sm, 0, 0, 1], [*sm, 0, 0, -1]], np.float32)
    front, back = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
    assert 0.05 < front < 0.2 and abs(front - back) < 0.01, (front, back)


def test_body_parts_cover_the_person_and_the_model():
    from bodycast import demo_person, makehuman
    from services.sensor.synthetic.rig import Rig

    mh = makehuman.load()
    parts = fidelity.truth_vertex_parts(mh, Rig(mh))
    assert set(np.unique(parts)) == set(range(len(fidelity.PARTS)))
    # the head's vertices are the highest, the feet's the lowest
    y = mh.vertices[:, 1]
    assert y[parts == fidelity.PARTS.index("head")].mean() > y[parts == fidelity.PARTS.index("torso")].mean()
    assert y[parts == fidelity.PARTS.index("feet")].mean() < y[parts == fidelity.PARTS.index("legs")].mean()
    mp = fidelity.model_vertex_parts(demo_person.body_model())
    assert set(np.unique(mp)) == set(range(len(fidelity.PARTS)))


def test_side_camera_is_a_proper_rotation_looking_along_x():
    R, eye = fidelity.side_camera(np.array([0.1, 0.0, 2.1]), 2.1)
    assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
    assert np.allclose(R @ ([0.1, 0.0, 2.1] - eye), [0, 0, 2.1])
    a = np.zeros((4, 4), bool)
    a[:2] = True
    assert fidelity.iou(a, a) == 1.0 and fidelity.iou(a, ~a) == 0.0 and fidelity.iou(a, np.zeros_like(a)) == 0.0
