"""``--method template``: the parametric MakeHuman body fitted to the recorded captures (both views,
front only, imperfections), its pieces (target blending, shape fit, displacement layer), and the
model the streamer and viewers take unchanged. Needs the template's targets in .assets/
(``scripts/fetch-person.sh``); skipped with the reason when they are not there.

The recorded person is itself the MakeHuman base body, so these figures flatter the template
(the benchmarks lead with persons from other sources)."""
import gzip

import cv2
import numpy as np
import pytest
import trimesh

from bodycast import makehuman, scancodec, schema, template_body
from bodycast.bone_frames import bone_rotations
from bodycast.model import BodyModel
from bodycast.surface_distance import surface_error
from services.rigger import surface
from services.rigger.build import Params, build_model
from services.rigger.errors import CaptureError
from services.rigger.template import displace, fit, pose

from rigger_data import capture, own_part_fraction

# -- the template body (floor) ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def tmpl():
    return template_body.load()


def test_template_shapes_units_and_linear_blend(tmpl):
    K = tmpl.n_shapes
    assert tmpl.base_m.shape == (template_body.N_FULL, 3) and tmpl.deltas_m.shape == (K, template_body.N_FULL, 3)
    body = tmpl.body(np.zeros(K))
    assert body.shape == (makehuman.N_BODY, 3)
    assert 1.6 < np.ptp(body[:, 1]) < 1.75  # metres: the base body is a 1.67 m young adult
    male = np.zeros(K)
    male[tmpl.names.index("caucasian-male-young.target.gz")] = 1.0
    assert 1.70 < np.ptp(tmpl.body(male)[:, 1]) < 1.80
    a, b = np.zeros(K), np.zeros(K)
    a[0], b[5] = 0.3, 0.6
    np.testing.assert_allclose(tmpl.blend(a + b) - tmpl.base_m, (tmpl.blend(a) - tmpl.base_m) + (tmpl.blend(b) - tmpl.base_m),
                               atol=1e-6)
    np.testing.assert_allclose(tmpl.blend(np.full(K, 3.0)), tmpl.blend(np.ones(K)))  # clipped to [0, 1]
    # joints are linear in the weights too
    np.testing.assert_allclose(tmpl.joints(a + b) - tmpl.joints(0 * a), np.tensordot(a + b, tmpl.joint_deltas_m, 1),
                               atol=1e-6)


def test_template_joints_are_the_demo_persons(tmpl):
    """At zero weights the template is the demo person: its Kinect joints where makehuman puts them."""
    p = makehuman.load()
    J = tmpl.joints(np.zeros(tmpl.n_shapes))
    floor = tmpl.base_m[:makehuman.N_BODY, 1].min()
    for name, (_, pos) in p.kinect_map.items():
        np.testing.assert_allclose(J[template_body.INDEX[name]] - [0, floor, 0], pos, atol=1e-5)
    np.testing.assert_allclose(tmpl.body(np.zeros(tmpl.n_shapes)) - [0, floor, 0], p.vertices, atol=1e-5)


def test_template_weights_uv_and_closed_mesh(tmpl):
    assert tmpl.skin_weights.shape == (makehuman.N_BODY, 4)
    np.testing.assert_allclose(tmpl.skin_weights.sum(1), 1.0, atol=1e-5)
    used = np.unique(tmpl.skin_joints[tmpl.skin_weights > 0])
    assert not set(used.tolist()) & {3, 15, 19, 21, 22, 23, 24}  # leaves carry no bone of their own
    np.testing.assert_array_equal(tmpl.uv_vertex[tmpl.uv_faces], tmpl.faces)
    assert tmpl.uv.min() >= 0 and tmpl.uv.max() <= 1
    u, c = surface.edges_of(tmpl.faces.astype(np.int64))
    assert (c == 2).all()  # closed, manifold


def test_read_target_is_decimetres_to_metres(tmp_path):
    f = tmp_path / "t.target.gz"
    f.write_bytes(gzip.compress(b"0 1 2 3\n4 -1 0 .5\n"))
    D = template_body.read_target(f, n=6)
    np.testing.assert_allclose(D[0], [0.1, 0.2, 0.3], atol=1e-7)
    np.testing.assert_allclose(D[4], [-0.1, 0.0, 0.05], atol=1e-7)
    assert not D[[1, 2, 3, 5]].any()
    g = tmp_path / "empty.target.gz"
    g.write_bytes(gzip.compress(b""))
    assert not template_body.read_target(g, n=3).any()


def test_missing_targets_say_what_to_run(tmp_path, monkeypatch):
    monkeypatch.setenv("BODYCAST_ASSETS", str(tmp_path))
    with pytest.raises(template_body.TemplateMissing, match="fetch-person.sh"):
        template_body.default_folder()


# -- the pieces ------------------------------------------------------------------------------------


def _posed_shape(tmpl, w):
    """The template of shape ``w`` turned to face a camera 2 m away: (joints (25, 3), bone frames
    (25, 4), vertices (13380, 3), normals)."""
    R = np.diag([-1.0, 1.0, -1.0])  # body +Z (front) -> camera -Z (towards the sensor)
    J = tmpl.joints(w) @ R.T + [0, 0, 2.0]
    q = bone_rotations(J)
    M = pose.pose_matrices(tmpl.joints(w), J, q)
    V = pose.posed(tmpl.body(w), tmpl.skin_joints, tmpl.skin_weights, M)
    from bodycast.mesh import vertex_normals
    return J, q, V, vertex_normals(V, tmpl.faces)


def test_shape_fit_finds_a_different_body(tmpl):
    """A heavier, taller male body seen from the front: the fit from the base body gets its surface
    back to within 2 mm (from centimetres)."""
    w = np.zeros(tmpl.n_shapes)
    w[tmpl.names.index("caucasian-male-young.target.gz")] = 0.8
    w[tmpl.names.index("universal-male-young-averagemuscle-maxweight.target.gz")] = 0.6
    J, q, V, N = _posed_shape(tmpl, w)
    front = N[:, 2] < -0.2  # what a camera at the origin sees
    base = np.zeros(tmpl.n_shapes)  # the base body on the same skeleton, no fit
    V0 = pose.posed(tmpl.body(base), tmpl.skin_joints, tmpl.skin_weights, pose.pose_matrices(tmpl.joints(base), J, q))
    f = fit.fit_shape(tmpl, J, q, V[front], N[front], rounds=4)
    e0 = np.linalg.norm(V0 - V, axis=1).mean()
    e = np.linalg.norm(f.vertices_m - V, axis=1).mean()
    print(f"\nshape fit: {1e3 * e0:.1f} -> {1e3 * e:.2f} mm mean vertex error, weights {np.round(f.weights, 2)}")
    assert e0 > 0.01 and e < 0.002  # (the weights themselves are not unique: several targets overlap)
    np.testing.assert_allclose(f.stretch, 1.0, atol=0.05)  # the bones' lengths are the template's own


def test_displacement_hugs_seen_points_fades_where_unseen_and_is_bounded():
    """A sphere of radius 0.2 m whose +z half is observed 1 cm further out."""
    s = trimesh.creation.icosphere(subdivisions=4, radius=0.2)
    V, F = np.asarray(s.vertices), np.asarray(s.faces)
    N = V / np.linalg.norm(V, axis=1, keepdims=True)
    seen = N[:, 2] > 0.3
    P, Pn = (N * 0.21)[seen], N[seen]
    d, cred = displace.displacement(V, N, F, P, Pn)
    assert cred[seen].mean() > 0.9 and not cred[N[:, 2] < 0].any()
    assert abs(np.median(d[N[:, 2] > 0.6]) - 0.01) < 0.001
    assert np.abs(d[N[:, 2] < -0.6]).max() < 0.002  # the unseen side keeps the body's own surface
    far = displace.displacement(V, N, F, (N * 0.5)[seen], Pn)[0]  # points 30 cm off: never paired
    assert np.abs(far).max() < 1e-9
    d2, _ = displace.displacement(V, N, F, (N * 0.235)[seen], Pn, max_m=0.02)
    assert np.abs(d2).max() <= 0.02 + 1e-12


# -- the whole build on the recorded captures ------------------------------------------------------


@pytest.fixture(scope="module")
def built():
    cap, _, _ = capture(False)
    return build_model(cap, Params(method="template"))


@pytest.fixture(scope="module")
def built_front_only():
    cap, _, _ = capture(False)
    cap = {k: v for k, v in cap.items() if k != "back"}
    return build_model(cap, Params(method="template"))


def _closed(m) -> bool:
    welded = trimesh.Trimesh(m.vertices_m.astype(np.float64), m.faces, process=True)  # merges UV seam copies
    u, c = surface.edges_of(welded.faces)
    return bool((c == 2).all()) and welded.is_winding_consistent and welded.volume > 0


def test_template_model_hugs_the_truth_and_is_closed(built):
    m, rep = built
    _, gv, gf = capture(False)
    err = surface_error(m.vertices_m, m.faces, gv, gf)
    print(f"\ntemplate, both views: {err}, {rep.timings_s}")
    assert err["model_to_truth_mean_mm"] < 2.5 and err["truth_to_model_mean_mm"] < 2.5
    assert err["truth_to_model_p95_mm"] < 8.0
    assert _closed(m) and rep.boundary_length_m == 0.0
    assert m.method == "template" and rep.fit_rmse_m < 0.003


def test_template_weights_are_the_templates_own(built):
    m, _ = built
    np.testing.assert_allclose(m.skin_weights.sum(1), 1.0, atol=1e-5)
    frac = own_part_fraction(m)
    print(f"\nstrongest influence in the vertex's own part: {100 * frac:.1f} %")
    assert frac > 0.97


def test_template_texture_is_baked_and_the_model_travels(built):
    m, rep = built
    img = cv2.imdecode(np.frombuffer(m.texture_jpeg, np.uint8), cv2.IMREAD_COLOR)
    assert img.shape == (512, 512, 3)
    assert 0.6 < rep.seen_fraction <= 1.0
    msg = m.to_msg()
    schema.validate("body_model", msg)
    name, payload = scancodec.encode(BodyModel.from_msg(msg))
    back = scancodec.decode(name, payload, m.scan_id)
    assert back.method == "template" and len(back.vertices_m) == len(m.vertices_m)
    from scipy.spatial import cKDTree
    assert cKDTree(m.vertices_m).query(back.vertices_m)[0].max() < 2e-3  # the codec reorders, quantises


def test_front_only_capture_gives_a_closed_textured_body(built, built_front_only):
    m, rep = built_front_only
    _, gv, gf = capture(False)
    err = surface_error(m.vertices_m, m.faces, gv, gf)
    print(f"\ntemplate, front only: {err}, seen {rep.seen_fraction:.2f}")
    assert err["model_to_truth_mean_mm"] < 3.0 and err["truth_to_model_mean_mm"] < 3.0
    assert _closed(m)
    assert rep.seen_fraction < built[1].seen_fraction  # the back was inferred, not seen
    assert np.isnan(rep.joint_rmse_m)  # no alignment ran
    img = cv2.imdecode(np.frombuffer(m.texture_jpeg, np.uint8), cv2.IMREAD_COLOR)
    assert img is not None and img.std() > 10  # coloured, not a flat fill


def test_imperfect_capture_within_5mm():
    cap, gv, gf = capture(True)
    m, rep = build_model(cap, Params(method="template"))
    err = surface_error(m.vertices_m, m.faces, gv, gf)
    print(f"\ntemplate, imperfections: {err}")
    assert err["model_to_truth_mean_mm"] < 5.0 and err["truth_to_model_mean_mm"] < 5.0
    assert _closed(m)


def test_bad_captures_are_refused_with_a_reason():
    cap, _, _ = capture(False)
    with pytest.raises(CaptureError) as e:
        build_model({"capture_id": 1, "back": cap["back"]}, Params(method="template"))
    assert e.value.reason == "view_missing"
    bad = dict(cap["front"], body=dict(cap["front"]["body"], position_m=np.full((25, 3), np.nan, np.float32)))
    with pytest.raises(CaptureError) as e:
        build_model({"capture_id": 1, "front": bad}, Params(method="template"))
    assert e.value.reason == "bad_skeleton"
    with pytest.raises(CaptureError) as e:  # a back view that is there must be a usable one
        build_model(dict(cap, back={"mesh": {"vertices_m": np.zeros((3, 3), np.float32)}}), Params(method="template"))
    assert e.value.reason == "view_missing"


def test_a_person_not_from_makehuman_gets_a_closed_rigged_template_body(shared_data):
    """CesiumMan (CC-BY 4.0, glTF, its own rig and proportions) through the sensor, the segmenter
    and the template method, animated at a receiver (``bench fidelity``, 2 motion frames). The
    template does build, closed and rigged, for a person it was not made from; how far it is from
    the truth is recorded, not flattered: CesiumMan's head is a 26 cm cylinder that no MakeHuman
    shape reaches, its feet sit higher and shorter (bind pose 17 mm mean, head 30 mm; skin:
    5.8 mm), which is why ``skin`` stays the default. The bounds below catch a regression, not a
    target."""
    from benchmarks.fidelity import measure, public
    person = shared_data("gltf/CesiumMan.glb")
    r = public(measure(person=str(person), method="template", frames=2, samples=3000))
    print(f"\nCesiumMan, template: bind {r['bind_pose']}, motion mean {r['mean_surface_error_mm']} mm, "
          f"IoU {r['silhouette_iou']}, net.scan {r['net_scan_bytes']} B")
    assert r["method"] == "template" and r["rigger"]["vertices"] > 10000
    assert r["bind_pose"]["mean_mm"] < 25 and r["silhouette_iou"] > 0.6
    assert r["net_scan_bytes"] < 64 * 1024  # the compact wire form, whoever the person is
