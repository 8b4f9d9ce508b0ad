"""The thesis's construction (--method cages) on the recorded clean capture: 21 rigid parts cut from
the two views, closed by strips, joined by linking meshes, prefab hands and feet."""
import numpy as np
import pytest
from scipy import sparse
from scipy.sparse.csgraph import connected_components

from bodycast import bone_frames, scancodec, schema, skinning
from bodycast.mesh import signed_volume
from bodycast.skeleton import INDEX
from bodycast.surface_distance import point_to_surface_m
from services.rigger.cages import N_PARTS, PART_INFLUENCE, PART_NAMES
from services.rigger.parts import FEET, HANDS

from rigger_data import PART_OF_INFLUENCE, capture, model, vertex_truth_parts

PREFAB = np.array(HANDS + FEET)


@pytest.fixture(scope="module")
def built():
    return model("cages", False)


def _welded(m):
    """Faces on vertices merged by position (the atlas duplicates its chart-border vertices)."""
    _, inv = np.unique(np.round(np.asarray(m.vertices_m, np.float64), 7), axis=0, return_inverse=True)
    return inv.ravel()[m.faces], int(inv.max()) + 1


def _linking(m):
    p = m.parts[m.faces]
    return (p != p[:, :1]).any(1)


def test_cage_model_has_the_21_parts(built):
    m, rep = built
    assert m.method == "cages" and m.parts is not None and len(m.parts) == len(m.vertices_m)
    assert len(PART_NAMES) == N_PARTS == 21
    counts = np.bincount(m.parts, minlength=N_PARTS)
    assert counts.size == N_PARTS and (counts > 20).all(), dict(zip(PART_NAMES, counts))
    assert rep.holes_filled == 4  # the two hands and two feet are prefabs
    schema.validate("body_model", m.to_msg())


def test_every_vertex_has_one_influence_its_parts_joint(built):
    m, _ = built
    w, j = m.skin_weights, m.skin_joints
    assert np.array_equal(w[:, 0], np.ones(len(w), np.float32)) and not w[:, 1:].any()
    assert (j[:, 0] == PART_INFLUENCE[m.parts]).all()


def test_linking_triangles_join_neighbouring_parts(built):
    m, _ = built
    link = _linking(m)
    frac = link.mean()
    print(f"\nlinking triangles: {100 * frac:.1f} % of the faces")
    assert 0.01 < frac < 0.2
    # every linking triangle joins parts whose bones touch (head and feet never meet)
    bone_joint = np.stack([PART_INFLUENCE, bone_frames.CHILD[PART_INFLUENCE]], 1)
    touch = np.array([[len(set(bone_joint[a]) & set(bone_joint[b])) > 0 or a == b for b in range(N_PARTS)]
                      for a in range(N_PARTS)])
    # parts sharing one bone (shoulder and upper arm, elbow and lower arm, knee and lower leg) touch too
    same = PART_INFLUENCE[:, None] == PART_INFLUENCE[None]
    p = m.parts[m.faces[link]].astype(np.int64)
    pairs = np.concatenate([p[:, [0, 1]], p[:, [1, 2]], p[:, [0, 2]]])
    ok = touch[pairs[:, 0], pairs[:, 1]] | same[pairs[:, 0], pairs[:, 1]]
    # the torso's parts and the hips/shoulders meet across the body: allow any torso-limb-root pair
    torso = np.isin(pairs, [0, 1, 2, 3, 8, 12, 17]).all(1)
    assert (ok | torso).mean() > 0.99, np.unique(pairs[~(ok | torso)], axis=0)
    # and every pair of parts joined by a bone is joined by linking triangles
    joined = {tuple(sorted(x)) for x in pairs.tolist() if x[0] != x[1]}
    for a, b in ((0, 1), (1, 2), (3, 4), (4, 5), (5, 6), (6, 7), (8, 9), (9, 10), (10, 11)):
        for o in (0, 9):
            a2, b2 = (a + o if a >= 3 else a), (b + o if b >= 3 else b)
            assert (a2, b2) in joined, (PART_NAMES[a2], PART_NAMES[b2])


def test_the_model_is_in_one_piece_on_the_true_surface(built):
    m, rep = built
    F, n = _welded(m)
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]]])
    k, comp = connected_components(sparse.csr_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)),
                                   directed=False)
    assert k == 1
    d = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    assert len(np.unique(d, axis=0)) == len(d)  # one consistent winding
    assert signed_volume(m.vertices_m, m.faces) > 0  # outward
    _, gv, gf = capture(False)
    d = point_to_surface_m(m.vertices_m, gv, gf)
    scanned = ~np.isin(m.parts, PREFAB)
    print(f"\nvertex -> truth: scanned parts mean {1000 * d[scanned].mean():.2f} mm, max {1000 * d[scanned].max():.1f} mm;"
          f" prefab hands/feet mean {1000 * d[~scanned].mean():.1f} mm, max {1000 * d[~scanned].max():.1f} mm;"
          f" open edges {rep.boundary_length_m:.3f} m")
    assert d[scanned].max() < 0.02 and d.max() < 0.06
    assert rep.boundary_length_m < 1.0  # only the views' own small holes stay open
    back = point_to_surface_m(gv, m.vertices_m, m.faces)
    assert np.quantile(back, 0.95) < 0.03  # the truth is covered: no missing pieces


def test_parts_follow_the_body(built):
    m, _ = built
    truth = vertex_truth_parts(m.vertices_m)
    ok = truth >= 0
    agree = (PART_OF_INFLUENCE[m.skin_joints[:, 0]] == truth)[ok].mean()
    assert agree > 0.95


def test_cages_travel_through_the_scan_codec(built):
    m, _ = built
    name, payload = scancodec.encode(m)
    d = scancodec.decode(name, payload)
    assert d.method == "cages" and d.parts is not None and len(d.parts) == len(d.vertices_m)
    # Draco reorders vertices (and splits the few where two fans touch at one corner): match
    # them by position (within the 1 mm quantization)
    assert abs(len(d.vertices_m) - len(m.vertices_m)) <= 0.001 * len(m.vertices_m)
    from scipy.spatial import cKDTree
    dist, j = cKDTree(m.vertices_m).query(d.vertices_m)
    assert dist.max() < 1.5e-3
    same_place = dist < 1e-4  # seam duplicates share a position and always share a part
    assert (d.parts == m.parts[j]).mean() > 0.999 and (d.parts[same_place] == m.parts[j[same_place]]).mean() > 0.999
    assert np.array_equal(d.skin_weights[:, 0], np.ones(len(d.parts), np.float32))
    assert (d.skin_joints[:, 0] == PART_INFLUENCE[d.parts]).all()


def _bent(joints: np.ndarray) -> np.ndarray:
    """The bind skeleton with the left forearm bent 40 degrees about the elbow and the right shin
    40 degrees back about the knee (everything below those joints carried along)."""
    from scipy.spatial.transform import Rotation

    P = np.asarray(joints, np.float64).copy()
    for root, below, axis in (("ElbowLeft", ("WristLeft", "HandLeft", "HandTipLeft", "ThumbLeft"), (0, 0, 1)),
                              ("KneeRight", ("AnkleRight", "FootRight"), (1, 0, 0))):
        R = Rotation.from_rotvec(np.radians(40) * np.asarray(axis, float)).as_matrix()
        c = P[INDEX[root]]
        for n in below:
            P[INDEX[n]] = c + R @ (P[INDEX[n]] - c)
    return P


def test_posing_keeps_every_part_rigid_and_stretches_the_links(built):
    m, _ = built
    P = _bent(m.joints_m)
    M = bone_frames.skin_matrices(m.joints_m, m.bind_rotation_xyzw, P, bone_frames.bone_rotations(P))
    v = skinning.lbs(m.vertices_m, m.skin_joints.astype(np.int64), m.skin_weights, M)
    rng = np.random.default_rng(0)
    moved = 0
    for p in range(N_PARTS):
        idx = np.flatnonzero(m.parts == p)
        a, b = rng.choice(idx, 300), rng.choice(idx, 300)
        before = np.linalg.norm(m.vertices_m[a] - m.vertices_m[b], axis=1)
        after = np.linalg.norm(v[a] - v[b], axis=1)
        assert np.abs(after - before).max() < 1e-4, PART_NAMES[p]
        moved += np.abs(v[idx] - m.vertices_m[idx]).max() > 0.01
    assert moved >= 4  # the bent forearm, hand, shin and foot moved
    # linking triangles take up the difference: some of their edges change length
    F = m.faces[_linking(m)]
    ln = lambda X: np.linalg.norm(X[F[:, 0]] - X[F[:, 1]], axis=1)  # noqa: E731
    assert np.abs(ln(v) - ln(np.asarray(m.vertices_m, np.float64))).max() > 0.005


def test_cage_parts_travel_in_the_glb(built, tmp_path):
    from services.rigger.gltf import read_glb, write_glb
    m, _ = built
    write_glb(m, str(tmp_path / "cages.glb"))
    r = read_glb(str(tmp_path / "cages.glb"))
    assert np.array_equal(r["parts"], m.parts) and r["extras"]["method"] == "cages"
    assert np.array_equal(r["joints"], m.skin_joints) and np.allclose(r["weights"], m.skin_weights)
