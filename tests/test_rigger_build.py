"""The rigger's whole build on the synthetic session: surface fidelity, closure, weights, model."""
import numpy as np
import pytest
import trimesh

from bodycast import schema
from bodycast.surface_distance import surface_error
from bodycast.model import BodyModel
from bodycast.bone_frames import bone_rotations, skin_matrices
from bodycast.skinning import lbs
from services.rigger import surface
from services.rigger.build import new_scan_id

from rigger_data import PART_OF_INFLUENCE, capture, model, vertex_truth_parts


@pytest.fixture(scope="module")
def built():
    return model("skin", False)


def test_surface_within_5mm_of_truth_and_closed(built):
    m, rep = built
    _, gv, gf = capture(False)
    err = surface_error(m.vertices_m, m.faces, gv, gf)
    print(f"\nperfect capture: {err}, boundary {rep.boundary_length_m:.3f} m, {rep.surface_vertices} surface vertices")
    assert err["model_to_truth_mean_mm"] < 5.0
    assert rep.boundary_length_m < 0.5  # closed, or only small holes
    assert m.boundary_length_m == pytest.approx(rep.boundary_length_m)


def test_surface_is_a_clean_manifold(built):
    m, _ = built
    welded = trimesh.Trimesh(m.vertices_m.astype(np.float64), m.faces, process=True)  # merges seam copies
    F = welded.faces
    assert len(np.unique(np.sort(F, 1), axis=0)) == len(F), "duplicate faces"
    assert (welded.area_faces > 0).all(), "degenerate faces"
    u, c = surface.edges_of(F)
    assert c.max() <= 2, "non-manifold edges"
    assert welded.is_winding_consistent
    assert welded.volume > 0.03  # outward (CCW from outside), a body's volume in m^3
    assert surface.boundary_length(welded.vertices, F) == pytest.approx(m.boundary_length_m, abs=1e-6)


def test_surface_within_10mm_with_imperfections():
    m, rep = model("skin", True)
    _, gv, gf = capture(True)
    err = surface_error(m.vertices_m, m.faces, gv, gf)
    print(f"\nimperfect capture: {err}, boundary {rep.boundary_length_m:.3f} m, joint rmse {rep.joint_rmse_m * 1000:.1f} mm")
    assert err["model_to_truth_mean_mm"] < 10.0
    assert rep.boundary_length_m < 1.0


def test_weights_are_a_partition_of_unity_with_4_influences(built):
    m, _ = built
    w, j = m.skin_weights, m.skin_joints
    assert w.shape == (len(m.vertices_m), 4) and j.shape == w.shape
    assert w.dtype == np.float32 and j.dtype == np.uint8
    assert (w >= 0).all() and np.allclose(w.sum(1), 1.0, atol=1e-5)
    assert j.max() <= 24
    assert ((w > 0).sum(1) <= 4).all()
    assert (np.diff(w, axis=1) <= 1e-7).all(), "influences sorted strongest first"


def test_strongest_influence_is_a_bone_of_the_vertex_own_body_part(built):
    m, _ = built
    truth = vertex_truth_parts(m.vertices_m)
    mine = PART_OF_INFLUENCE[m.skin_joints[:, 0]]
    ok = truth >= 0
    agree = float((mine[ok] == truth[ok]).mean())
    print(f"\nstrongest influence in the vertex's own part: {100 * agree:.2f} % of {ok.sum()} vertices")
    assert agree > 0.97
    for part in np.unique(truth[ok]):  # no part is mostly given to another
        sel = ok & (truth == part)
        assert (mine[sel] == part).mean() > 0.85, part


def test_weights_are_smooth_across_the_mesh(built):
    m, _ = built
    n = len(m.vertices_m)
    dense = np.zeros((n, 25), np.float32)
    np.add.at(dense, (np.repeat(np.arange(n), 4), m.skin_joints.ravel()), m.skin_weights.ravel())
    u, _ = surface.edges_of(m.faces)
    jump = np.abs(dense[u[:, 0]] - dense[u[:, 1]]).sum(1)
    print(f"\nweight change along an edge (L1): median {np.median(jump):.4f}, p99 {np.quantile(jump, .99):.3f}, max {jump.max():.3f}")
    assert np.quantile(jump, 0.99) < 0.4  # joint blends spread over a few edges (9 mm each)
    assert np.median(jump) < 0.05 and jump.max() < 1.0


def test_model_message_and_bind_pose(built):
    m, rep = built
    msg = m.to_msg()
    schema.validate("body_model", msg)
    back = BodyModel.from_msg(msg)
    assert np.array_equal(back.vertices_m, m.vertices_m) and back.method == "skin"
    cap, _, _ = capture(False)
    fb = cap["front"]["body"]
    assert np.allclose(m.joints_m, fb["position_m"])
    q = bone_rotations(fb["position_m"], fb["orientation_xyzw"], fb["has_orientation"])
    assert np.allclose(np.abs(np.einsum("ij,ij->i", m.bind_rotation_xyzw, q)), 1.0, atol=1e-5)
    assert m.uv.min() >= 0 and m.uv.max() <= 1 and len(m.texture_jpeg) > 1000
    assert rep.timings_s["total"] > 0 and m.build_s > 0
    a, b = new_scan_id(), new_scan_id()
    assert b > a


def test_posing_moves_the_forearm_rigidly_with_its_bones(built):
    """Bend the left elbow 70 degrees (frames from bodycast.bone_frames, skinning.lbs, as the viewer
    does): forearm vertices turn rigidly about the elbow, the hand goes with them, the torso stays."""
    from bodycast.skeleton import INDEX
    from scipy.spatial.transform import Rotation
    m, _ = built
    J = m.joints_m.astype(np.float64)
    e = INDEX["ElbowLeft"]
    below = [INDEX[n] for n in ("WristLeft", "HandLeft", "HandTipLeft", "ThumbLeft")]
    R = Rotation.from_rotvec(np.radians(70) * np.array([0, 0, 1.0])).as_matrix()
    P = J.copy()
    P[below] = (J[below] - J[e]) @ R.T + J[e]
    q = bone_rotations(P)  # posed from positions only: take the bind frames the same way
    M = skin_matrices(J, bone_rotations(J), P, q)
    posed = lbs(m.vertices_m, m.skin_joints.astype(np.int64), m.skin_weights, M)
    def only(bones):
        return (m.skin_weights * np.isin(m.skin_joints, bones)).sum(1) > 0.9999
    fore = only([e])
    torso = only([0, 1, 20, 12, 16])
    assert fore.sum() > 100 and torso.sum() > 1000
    d0 = np.linalg.norm(m.vertices_m[fore] - J[e], axis=1)
    d1 = np.linalg.norm(posed[fore] - P[e], axis=1)
    assert np.abs(d0 - d1).max() < 1e-4  # rigid about the elbow
    assert np.abs(posed[torso] - m.vertices_m[torso]).max() < 1e-5
    moved = np.linalg.norm(posed[fore] - m.vertices_m[fore], axis=1)
    assert np.median(moved) > 0.1
    hand = only([INDEX["WristLeft"], INDEX["HandLeft"]])
    h = INDEX["HandLeft"]
    d_bind = np.linalg.norm(m.vertices_m[hand] - J[h], axis=1)
    d_pose = np.linalg.norm(posed[hand] - P[h], axis=1)
    assert hand.sum() > 100 and np.median(np.abs(d_pose - d_bind)) < 0.005  # the hand goes along


def test_the_person_may_step_and_turn_between_the_views():
    """The back view taken 30 cm to the side, 20 cm further and turned 15 degrees more: the
    skeleton fit absorbs any rigid move of the person between the two captures."""
    from scipy.spatial.transform import Rotation
    from services.rigger.build import build_model
    cap, gv, gf = capture(False)
    G = Rotation.from_rotvec([0, np.radians(15), 0]).as_matrix()
    t = np.array([0.3, 0.0, 0.2])
    c = np.asarray(cap["back"]["body"]["position_m"], np.float64)[0]

    def move(p):
        return ((np.asarray(p, np.float64) - c) @ G.T + c + t).astype(np.float32)

    b = cap["back"]
    mesh = dict(b["mesh"], vertices_m=move(b["mesh"]["vertices_m"]))
    body = dict(b["body"], position_m=move(b["body"]["position_m"]))
    m, rep = build_model(dict(cap, back=dict(b, mesh=mesh, body=body)))
    err = surface_error(m.vertices_m, m.faces, gv, gf)
    assert rep.joint_rmse_m < 1e-3 and err["model_to_truth_mean_mm"] < 5.0
