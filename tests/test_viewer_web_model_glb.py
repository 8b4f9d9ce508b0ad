"""The body model as the page's .glb (services/viewer/web/model_glb.py): wound outward whatever the
model's winding, and skinned by a pose message it lands where the desktop viewer's skinning does."""
import dataclasses

import numpy as np
import pytest

from benchmarks.web import arm_pose
from bodycast import demo_person
from bodycast.gltf import read_glb
from bodycast.mesh import signed_volume
from bodycast.rotations import quat_to_mat
from bodycast.skeleton import PARENTS, TOPO_ORDER
from services.viewer.web import pose_message
from services.viewer.web.model_glb import glb_bytes


@pytest.fixture(scope="module")
def model():
    return demo_person.body_model()


def test_the_page_gets_the_faces_wound_outward_either_way(model):
    inside_out = dataclasses.replace(model, faces=np.ascontiguousarray(np.asarray(model.faces)[:, ::-1]))
    for m in (model, inside_out):
        data, scan_id = glb_bytes(m)
        g = read_glb(data)
        assert scan_id == model.scan_id and len(g["faces"]) == len(model.faces)
        assert signed_volume(g["vertices"], g["faces"]) > 0  # counter-clockwise seen from outside


def test_the_glb_posed_by_the_message_matches_the_desktop_skinning(model):
    """What three.js does with a pose message (node rotations + root position, bone lengths kept,
    LBS with the glTF's inverse bind matrices), in numpy, against the desktop viewer's LBS of the
    same frame: the same surface (the arms swing rigidly, so the bone lengths agree)."""
    from services.viewer.animate import Skinner
    g = read_glb(glb_bytes(model)[0])
    P = arm_pose(model, 0.3, 1.2)
    d = pose_message.decode(pose_message.encode({"position_m": P}, model.bind_rotation_xyzw, 1, 1))
    # nodes: bind local translations, the message's rotations, the root at the message's position
    bind_local = np.array([g["joint_world"][j][:3, 3] if PARENTS[j] < 0 else
                           (np.linalg.inv(g["joint_world"][PARENTS[j]]) @ g["joint_world"][j])[:3, 3]
                           for j in range(25)])
    W = np.zeros((25, 4, 4))
    L = quat_to_mat(d["local_xyzw"])
    for j in TOPO_ORDER:
        M = np.eye(4)
        M[:3, :3] = L[j]
        M[:3, 3] = d["root_m"] if PARENTS[j] < 0 else bind_local[j]
        W[j] = M if PARENTS[j] < 0 else W[PARENTS[j]] @ M
    S = W @ g["inverse_bind"]
    v = np.asarray(g["vertices"], np.float64)
    vh = np.c_[v, np.ones(len(v))]
    page = np.einsum("nk,nkab,nb->na", g["weights"], S[g["joints"].astype(int)], vh)[:, :3]
    desktop, _ = Skinner(model, "lbs").pose(P)
    err = np.linalg.norm(page - desktop, axis=1)
    assert err.max() < 0.004 and np.median(err) < 0.001  # metres
