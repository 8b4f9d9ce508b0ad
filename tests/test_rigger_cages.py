"""The thesis's baseline (--method cages): 21 rigid parts joined by linking meshes."""
import numpy as np
import pytest

from bodycast import schema
from services.rigger.cages import N_PARTS, PART_INFLUENCE, PART_NAMES

from rigger_data import PART_OF_INFLUENCE, vertex_truth_parts, model


@pytest.fixture(scope="module")
def built():
    return model("cages", False)


def test_cage_model_has_the_21_parts(built):
    m, _ = built
    assert m.method == "cages" and m.parts is not None and len(m.parts) == len(m.vertices_m)
    assert len(PART_NAMES) == N_PARTS == 21
    counts = np.bincount(m.parts, minlength=N_PARTS)
    assert counts.size == N_PARTS and (counts > 20).all(), dict(zip(PART_NAMES, counts))
    schema.validate("body_model", m.to_msg())


def test_parts_are_rigid_and_links_blend_two_neighbours(built):
    m, _ = built
    w, j = m.skin_weights, m.skin_joints
    assert np.allclose(w.sum(1), 1, atol=1e-6) and (w >= 0).all()
    nz = (w > 0).sum(1)
    assert nz.max() <= 2
    own = PART_INFLUENCE[m.parts]
    assert (j[:, 0] == own).all()  # strongest = its part's bone
    rigid = nz == 1
    assert np.allclose(w[rigid, 0], 1.0)
    link = ~rigid
    assert (w[link, 0] >= 0.5).all() and (j[link, 1] != j[link, 0]).all()
    frac = link.mean()
    print(f"\nlinking-mesh vertices: {100 * frac:.1f} %")
    assert 0.01 < frac < 0.3


def test_parts_follow_the_body(built):
    m, _ = built
    truth = vertex_truth_parts(m.vertices_m)
    ok = truth >= 0
    agree = (PART_OF_INFLUENCE[m.skin_joints[:, 0]] == truth)[ok].mean()
    assert agree > 0.95


def test_cage_parts_travel_in_the_glb(built, tmp_path):
    from services.rigger.gltf import read_glb, write_glb
    m, _ = built
    write_glb(m, str(tmp_path / "cages.glb"))
    r = read_glb(str(tmp_path / "cages.glb"))
    assert np.array_equal(r["parts"], m.parts) and r["extras"]["method"] == "cages"
    assert np.array_equal(r["joints"], m.skin_joints) and np.allclose(r["weights"], m.skin_weights)
