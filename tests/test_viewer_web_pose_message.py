"""The pose message the viewer sends the web page (services/viewer/web/pose_message.py): 172
bytes that carry the desktop skinning's bone rotations."""
import numpy as np
import pytest

from benchmarks.web import arm_pose
from bodycast import bone_frames, demo_person
from bodycast.rotations import quat_to_mat
from bodycast.skeleton import PARENTS, TOPO_ORDER
from services.viewer.web import pose_message


@pytest.fixture(scope="module")
def model():
    return demo_person.body_model()


def world_rotations(local_xyzw: np.ndarray) -> np.ndarray:
    """(25, 3, 3) world rotations from node-local ones (parents first: PARENTS[j] < j or root)."""
    L = quat_to_mat(local_xyzw)
    R = np.zeros_like(L)
    for j in TOPO_ORDER:
        R[j] = L[j] if PARENTS[j] < 0 else R[PARENTS[j]] @ L[j]
    return R


def test_a_pose_message_is_172_bytes_and_carries_the_bone_rotations(model):
    P = arm_pose(model, 0.4, 1.1)
    frame = {"position_m": P, "stamp_ns": 123456789}
    data = pose_message.encode(frame, model.bind_rotation_xyzw, 7, model.scan_id)
    assert len(data) == pose_message.POSE_BYTES == 172 <= 200
    d = pose_message.decode(data)
    assert (d["number"], d["stamp_ns"], d["scan_id"]) == (7, 123456789, model.scan_id)
    assert np.allclose(d["root_m"], P[0], atol=1e-6)
    # composed down the hierarchy, the local rotations give bodycast.bone_frames's bone frames (the
    # desktop viewer's skinning) to int16 precision
    want = bone_frames.bone_matrices(P, rest=model.bind_rotation_xyzw)
    got = world_rotations(d["local_xyzw"])
    ang = np.degrees(np.arccos(np.clip((np.einsum("jab,jab->j", got, want) - 1) / 2, -1, 1)))
    assert ang.max() < 0.02
    with pytest.raises(ValueError):
        pose_message.decode(data[:-1])
    with pytest.raises(ValueError):
        pose_message.decode(b"\x02" + data[1:])
