"""Skinning (bodycast.skinning and the viewer's precomputed Skinner) against the reference
skinning of a real glTF model (CesiumMan, © Cesium, CC-BY 4.0): node hierarchy, animation
sampling and inverse bind matrices computed here from the file with pygltflib."""
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from bodycast import bone_frames, skinning
from bodycast.model import BodyModel
from services.viewer.animate import Skinner

from helpers_data import CESIUMMAN, KINECTRON, shared_data

_NC = {5126: np.float32, 5123: np.uint16, 5121: np.uint8, 5125: np.uint32, 5122: np.int16, 5120: np.int8}
_NT = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def _accessor(g, blob, i):
    a = g.accessors[i]
    bv = g.bufferViews[a.bufferView]
    dt = np.dtype(_NC[a.componentType])
    n = _NT[a.type]
    start = (bv.byteOffset or 0) + (a.byteOffset or 0)
    stride = bv.byteStride or dt.itemsize * n
    raw = np.frombuffer(blob, np.uint8, count=stride * (a.count - 1) + dt.itemsize * n, offset=start)
    rows = np.lib.stride_tricks.as_strided(raw, (a.count, dt.itemsize * n), (stride, 1))
    return np.ascontiguousarray(rows).view(dt).reshape(a.count, n)


def _trs(t, r, s):
    M = np.eye(4)
    M[:3, :3] = Rotation.from_quat(r).as_matrix() * np.asarray(s)
    M[:3, 3] = t
    return M


@pytest.fixture(scope="module")
def cesium():
    import pygltflib
    g = pygltflib.GLTF2().load(str(shared_data(CESIUMMAN)))
    blob = g.binary_blob()
    prim = g.meshes[0].primitives[0]
    rest = _accessor(g, blob, prim.attributes.POSITION).astype(np.float64)
    joints = _accessor(g, blob, prim.attributes.JOINTS_0).astype(np.int64)
    weights = _accessor(g, blob, prim.attributes.WEIGHTS_0).astype(np.float64)
    weights /= weights.sum(1, keepdims=True)
    skin = g.skins[0]
    ibm = _accessor(g, blob, skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)  # column-major
    anim = g.animations[0]
    tracks = {}
    for ch in anim.channels:
        smp = anim.samplers[ch.sampler]
        tracks[(ch.target.node, ch.target.path)] = (_accessor(g, blob, smp.input)[:, 0].astype(np.float64),
                                                    _accessor(g, blob, smp.output).astype(np.float64))
    parent = {c: i for i, n in enumerate(g.nodes) for c in (n.children or [])}

    def local(i, t):
        n = g.nodes[i]
        if n.matrix is not None:
            return np.asarray(n.matrix, np.float64).reshape(4, 4).T
        vals = {"translation": n.translation or [0, 0, 0], "rotation": n.rotation or [0, 0, 0, 1],
                "scale": n.scale or [1, 1, 1]}
        for path in vals:
            if (i, path) in tracks:
                ts, out = tracks[(i, path)]
                tt = float(np.clip(t, ts[0], ts[-1]))
                if path == "rotation":
                    vals[path] = Slerp(ts, Rotation.from_quat(out))(tt).as_quat()
                else:
                    vals[path] = [np.interp(tt, ts, out[:, c]) for c in range(3)]
        return _trs(vals["translation"], vals["rotation"], vals["scale"])

    def mats(t):
        def glob(i):
            M = local(i, t)
            while i in parent:
                i = parent[i]
                M = local(i, t) @ M
            return M
        return np.stack([glob(j) @ ibm[k] for k, j in enumerate(skin.joints)])

    return rest, joints, weights, mats


def _reference(rest, joints, weights, M):
    """Apply each influence's matrix to the vertex, then blend (the glTF formula, float64)."""
    vh = np.concatenate([rest, np.ones((len(rest), 1))], 1)
    out = np.zeros((len(rest), 3))
    for k in range(joints.shape[1]):
        out += weights[:, k:k + 1] * np.einsum("nij,nj->ni", M[joints[:, k]], vh)[:, :3]
    return out


@pytest.mark.parametrize("t", [0.3, 1.1, 1.9])
def test_lbs_equals_gltf_reference(cesium, t):
    rest, joints, weights, mats = cesium
    M = mats(t)
    ref = _reference(rest, joints, weights, M)
    bind = _reference(rest, joints, weights, mats(0.0))
    assert np.abs(ref - bind).max() > 0.05  # the animation really moves the figure (> 5 cm)
    got = skinning.lbs(rest.astype(np.float32), joints, weights.astype(np.float32), M)
    assert np.abs(got - ref).max() < 1e-4  # 0.1 mm
    model = BodyModel(scan_id=1, method="skin", vertices_m=rest.astype(np.float32), faces=np.zeros((0, 3), np.int32),
                      uv=None, texture_jpeg=b"", joints_m=np.zeros((25, 3), np.float32),
                      bind_rotation_xyzw=np.tile([0, 0, 0, 1.0], (25, 1)).astype(np.float32),
                      skin_joints=joints.astype(np.uint8), skin_weights=weights.astype(np.float32),
                      normals=np.tile([0, 0, 1.0], (len(rest), 1)).astype(np.float32))
    M25 = np.tile(np.eye(4), (25, 1, 1))
    M25[:len(M)] = M
    v, _ = Skinner(model, "lbs").skin(M25)
    assert np.abs(v - ref).max() < 1e-4


@pytest.mark.parametrize("t", [0.5, 1.5])
def test_dqs_equals_lbs_for_rigid_single_influence_vertices(cesium, t):
    rest, joints, weights, mats = cesium
    M = mats(t)
    single = weights.max(1) > 0.9999
    assert single.sum() > 300
    ref = _reference(rest, joints, weights, M)
    got = skinning.dqs(rest.astype(np.float32), joints, weights.astype(np.float32), M)
    assert np.abs(got[single] - ref[single]).max() < 1e-4
    # blended vertices differ (DQS keeps volume) but stay close to LBS
    assert np.abs(got - ref).max() < 0.05


@pytest.fixture(scope="module")
def demo():
    from bodycast.demo_person import body_model as makehuman_model, rigid_copy
    d = json.load(open(shared_data(KINECTRON)))
    P = np.array([[[j["cameraX"], j["cameraY"], j["cameraZ"]] for j in f["joints"]] for f in d])
    Q = np.array([[[j["orientationX"], j["orientationY"], j["orientationZ"], j["orientationW"]] for j in f["joints"]]
                  for f in d])
    m = makehuman_model()
    return m, rigid_copy(m), P - P[0, 0] + m.joints_m[0], Q


@pytest.mark.parametrize("frame", [40, 150, 260])
def test_viewer_skinner_equals_general_skinning(demo, frame):
    m, _, P, Q = demo
    sk = Skinner(m)
    M = sk.matrices(P[frame], Q[frame], True)
    np.testing.assert_allclose(M, bone_frames.skin_matrices(m.joints_m, m.bind_rotation_xyzw, P[frame],
                                                     bone_frames.bone_rotations(P[frame], Q[frame], True, m.bind_rotation_xyzw)),
                               atol=1e-5)
    j, w = m.skin_joints.astype(np.int64), m.skin_weights
    for method, ref in (("lbs", skinning.lbs), ("dqs", skinning.dqs)):
        v, n = sk.skin(M, method)
        assert v.dtype == np.float32 and v.shape == m.vertices_m.shape
        assert np.abs(v - ref(m.vertices_m, j, w, M)).max() < 1e-5
        np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-5)


def test_bind_pose_is_identity_and_cages_are_rigid(demo):
    m, cages, P, Q = demo
    sk = Skinner(m)
    v, _ = sk.pose(m.joints_m)
    assert np.abs(v - m.vertices_m).max() < 1e-5
    skc = Skinner(cages, "dqs")
    assert skc.method == "lbs"  # the cages method: LBS on rigid weights
    M = skc.matrices(P[100], Q[100], True)
    v, _ = skc.skin(M)
    part = cages.skin_joints[:, 0].astype(np.int64)
    vh = np.concatenate([cages.vertices_m, np.ones((len(v), 1))], 1)
    np.testing.assert_allclose(v, np.einsum("nij,nj->ni", M[part], vh)[:, :3], atol=1e-5)


def test_dqs_keeps_a_twisted_forearm_thicker_than_lbs(demo):
    """The reason DQS is the default: a 150-degree forearm roll collapses the LBS wrist
    (candy-wrapper) much more than DQS."""
    m, _, _, _ = demo
    sk = Skinner(m)
    M = np.tile(np.eye(4), (25, 1, 1))
    el, wr = 5, 6
    axis = m.joints_m[wr] - m.joints_m[el]
    axis = axis / np.linalg.norm(axis)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(axis * np.radians(150)).as_matrix()
    T[:3, 3] = m.joints_m[wr] - T[:3, :3] @ m.joints_m[wr]
    for j in (6, 7, 21, 22):
        M[j] = T
    blend = (m.skin_weights[:, :2].min(1) > 0.3) & np.isin(m.skin_joints[:, :2], [5, 6]).all(1)
    assert blend.sum() > 20

    def radius(v):
        d = v[blend] - m.joints_m[wr]
        return np.linalg.norm(d - np.outer(d @ axis, axis), axis=1).mean()

    r0 = radius(m.vertices_m)
    r_lbs, r_dqs = radius(sk.skin(M, "lbs")[0]), radius(sk.skin(M, "dqs")[0])
    assert r_dqs > 0.9 * r0 > r_lbs
