"""bodycast.bone_frames: bone frames from joints (+ Kinect orientations) and skinning matrices."""
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bodycast import bone_frames, rotations, skinning
from bodycast.skeleton import INDEX, LEAVES, N_JOINTS, PARENTS

from helpers_data import KINECTRON, shared_data

I = INDEX


def a_pose(z=2.5) -> np.ndarray:
    """(25, 3) float64 metres: a person facing the sensor (their left = -X), arms 45 degrees down."""
    p = {"SpineBase": (0, 0.95, 0), "SpineMid": (0, 1.2, 0), "SpineShoulder": (0, 1.45, 0), "Neck": (0, 1.52, 0),
         "Head": (0, 1.68, 0), "HipLeft": (-0.09, 0.92, 0), "HipRight": (0.09, 0.92, 0),
         "KneeLeft": (-0.1, 0.5, 0.01), "KneeRight": (0.1, 0.5, 0.01), "AnkleLeft": (-0.1, 0.08, 0),
         "AnkleRight": (0.1, 0.08, 0), "FootLeft": (-0.1, 0.02, -0.12), "FootRight": (0.1, 0.02, -0.12),
         "ShoulderLeft": (-0.18, 1.42, 0), "ShoulderRight": (0.18, 1.42, 0)}
    out = np.zeros((N_JOINTS, 3))
    for k, v in p.items():
        out[I[k]] = v
    d = np.array([np.sqrt(0.5), -np.sqrt(0.5), 0.0])
    for side, sx in (("Left", -1), ("Right", 1)):
        s = out[I["Shoulder" + side]]
        dd = d * [sx, 1, 1]
        out[I["Elbow" + side]] = s + 0.28 * dd
        out[I["Wrist" + side]] = s + 0.53 * dd
        out[I["Hand" + side]] = s + 0.60 * dd
        out[I["HandTip" + side]] = s + 0.68 * dd
        out[I["Thumb" + side]] = s + 0.58 * dd + [0, 0, -0.04]  # thumbs forward (towards the sensor)
    out[:, 2] += z
    return out


@pytest.fixture(scope="module")
def recording():
    d = json.load(open(shared_data(KINECTRON)))
    P = np.array([[[j["cameraX"], j["cameraY"], j["cameraZ"]] for j in f["joints"]] for f in d])
    Q = np.array([[[j["orientationX"], j["orientationY"], j["orientationZ"], j["orientationW"]] for j in f["joints"]]
                  for f in d])
    return P, Q


def test_frames_are_rotations_with_y_along_the_bone(recording):
    P, Q = recording
    R = bone_frames.bone_matrices(P[:50], Q[:50], True)
    assert R.shape == (50, 25, 3, 3)
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-9)
    for j in range(N_JOINTS):
        if bone_frames.CHILD[j] >= 0:
            d = P[:50, bone_frames.CHILD[j]] - P[:50, j]
            d /= np.linalg.norm(d, axis=-1, keepdims=True)
            np.testing.assert_allclose(R[:, j, :, 1], d, atol=1e-9)
        else:
            assert j in LEAVES
            np.testing.assert_array_equal(R[:, j], R[:, PARENTS[j]])


def test_batched_equals_per_frame_and_quats_unit(recording):
    P, Q = recording
    qb = bone_frames.bone_rotations(P[:20], Q[:20], True)
    for t in (0, 7, 19):
        np.testing.assert_allclose(bone_frames.bone_rotations(P[t], Q[t], True), qb[t], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(qb, axis=-1), 1.0, atol=1e-9)
    assert np.all(qb[..., 3] >= 0)


def test_torso_frame_axes_point_left_up_forward():
    R = bone_frames.bone_matrices(a_pose())
    # person faces the sensor: their left is -X, forward is -Z (towards the sensor)
    want = np.column_stack([[-1, 0, 0], [0, 1, 0], [0, 0, -1]])
    for j in (0, 1, 20):
        np.testing.assert_allclose(R[j], want, atol=1e-9)


@pytest.mark.parametrize("has_orientation", [False, True])
def test_identity_at_bind(recording, has_orientation):
    P, Q = recording
    for bind_p, bind_q in ((a_pose(), None), (P[100], Q[100])):
        rot = bone_frames.bone_rotations(bind_p, bind_q, has_orientation and bind_q is not None)
        M = bone_frames.skin_matrices(bind_p, rot, bind_p, rot)
        np.testing.assert_allclose(M, np.broadcast_to(np.eye(4), (25, 4, 4)), atol=1e-12)


@pytest.mark.parametrize("has_orientation", [False, True])
def test_rigid_motion_gives_one_transform_for_every_bone(recording, has_orientation):
    P, Q = recording
    rng = np.random.default_rng(4)
    bind_p, bind_q = P[60], Q[60]
    bind_r = bone_frames.bone_rotations(bind_p, bind_q, has_orientation)
    for _ in range(5):
        G = Rotation.from_rotvec(rng.normal(size=3) * 0.8)
        t = rng.normal(size=3) * 0.5
        p2 = G.apply(bind_p) + t
        q2 = (G * Rotation.from_quat(np.where(np.linalg.norm(bind_q, axis=1, keepdims=True) > 0, bind_q,
                                              [0, 0, 0, 1.0]))).as_quat()
        q2[np.linalg.norm(bind_q, axis=1) == 0] = 0  # leaves stay zero, as the SDK gives them
        M = bone_frames.skin_matrices(bind_p, bind_r, p2, bone_frames.bone_rotations(p2, q2, has_orientation))
        want = np.eye(4)
        want[:3, :3], want[:3, 3] = G.as_matrix(), t
        np.testing.assert_allclose(M, np.broadcast_to(want, M.shape), atol=1e-9)
        # and a vertex skinned with any blend of bones moves rigidly
        v = rng.normal(size=(50, 3)) * 0.3 + bind_p[0]
        jt = rng.integers(0, 25, size=(50, 4))
        w = rng.dirichlet(np.ones(4), 50).astype(np.float32)
        for f in (skinning.lbs, skinning.dqs):
            np.testing.assert_allclose(f(v, jt, w, M), G.apply(v) + t, atol=2e-5)


def test_bent_elbow_rotates_the_forearm_frame_only():
    bind = a_pose()
    R0 = bone_frames.bone_matrices(bind)
    for side in ("Left", "Right"):
        sh, el = I["Shoulder" + side], I["Elbow" + side]
        axis = R0[sh][:, 0]
        moved = [I[n + side] for n in ("Wrist", "Hand", "HandTip", "Thumb")]
        for ang in (np.radians(70), np.radians(100)):
            G = Rotation.from_rotvec(axis * ang)
            p = bind.copy()
            p[moved] = G.apply(bind[moved] - bind[el]) + bind[el]
            assert p[I["Wrist" + side], 2] < bind[I["Wrist" + side], 2]  # flexed forward (towards the sensor)
            R = bone_frames.bone_matrices(p)
            forearm = [el, *moved]
            for j in range(N_JOINTS):
                if j in forearm:
                    np.testing.assert_allclose(R[j], G.as_matrix() @ R0[j], atol=1e-9, err_msg=f"joint {j}")
                else:
                    np.testing.assert_allclose(R[j], R0[j], atol=1e-9, err_msg=f"joint {j}")


def test_hinge_gives_upper_arm_roll():
    """A bent elbow whose plane is rolled about the upper arm rolls the upper arm with it."""
    bind = a_pose()
    R0 = bone_frames.bone_matrices(bind)
    sh, el = I["ShoulderLeft"], I["ElbowLeft"]
    below = [I[n] for n in ("WristLeft", "HandLeft", "HandTipLeft", "ThumbLeft")]
    p = bind.copy()
    p[below] = Rotation.from_rotvec(R0[sh][:, 0] * np.radians(90)).apply(bind[below] - bind[el]) + bind[el]
    roll = Rotation.from_rotvec(R0[sh][:, 1] * np.radians(40))
    p[below] = roll.apply(p[below] - bind[sh]) + bind[sh]
    R = bone_frames.bone_matrices(p)
    np.testing.assert_allclose(R[sh], roll.as_matrix() @ R0[sh], atol=1e-9)


@pytest.mark.parametrize("has_orientation", [False, True])
def test_no_twist_jumps_over_the_real_recording(recording, has_orientation):
    """Twist change per frame (about the bone, after carrying the previous frame along the swing)
    stays small wherever the bone direction itself moves smoothly."""
    P, Q = recording
    R = bone_frames.bone_matrices(P, Q, has_orientation)
    a, b = R[:-1], R[1:]
    carried = bone_frames._swing(a[..., 1], b[..., 1]) @ a
    twist = np.degrees(np.abs(bone_frames._twist_angle(b[..., 1], carried[..., 0], b[..., 0])))
    swing = np.degrees(np.arccos(np.clip(np.sum(a[..., 1] * b[..., 1], -1), -1, 1)))
    smooth = swing < 10.0
    anc_smooth = smooth.copy()  # the bone and every bone above it moved smoothly
    for j in range(N_JOINTS):
        k = j
        while PARENTS[k] >= 0:
            k = int(PARENTS[k])
            anc_smooth[:, j] &= smooth[:, k]
    smooth = anc_smooth
    for j in range(N_JOINTS):
        tw = twist[smooth[:, j], j]
        assert len(tw) > 60, j
        lim = 20.0 if j in (0, 1, 2, 3, 20) else 60.0
        assert tw.max() < lim, (j, tw.max())
        assert np.median(tw) < (5.0 if 4 <= j <= 11 or j >= 21 else 3.0), (j, np.median(tw))  # arms: SDK noise


def test_flipped_kinect_orientation_is_ignored(recording):
    P, Q = recording
    t = 120
    base = bone_frames.bone_matrices(P[t], Q[t], True)
    q = Q[t].copy()
    flip = Rotation.from_rotvec([0, np.pi, 0])  # 180 degrees about the bone's own +Y: a pure roll flip
    for c in (1, 20, 5, 9, 13, 17):
        q[c] = (Rotation.from_quat(q[c]) * flip).as_quat()
    R = bone_frames.bone_matrices(P[t], q, True)
    noq = bone_frames.bone_matrices(P[t])
    for j in (0, 1, 4, 8, 12, 16):
        # the flipped bone falls back to the neighbour-derived roll
        np.testing.assert_allclose(R[j], noq[j], atol=1e-6, err_msg=str(j))
    assert not np.allclose(base[[0, 1]], noq[[0, 1]], atol=1e-3)  # and unflipped, the SDK roll is used


def test_degenerate_bone_keeps_bind_rotation_relative_to_parent():
    bind = a_pose()
    rest = bone_frames.bone_rotations(bind)
    p = bind.copy()
    p[I["HandLeft"]] = p[I["WristLeft"]]  # zero-length wrist->hand bone
    R = bone_frames.bone_matrices(p, rest=rest)
    Rr = rotations.quat_to_mat(rest)
    wr, el = I["WristLeft"], I["ElbowLeft"]
    np.testing.assert_allclose(R[wr], R[el] @ Rr[el].T @ Rr[wr], atol=1e-9)
    assert np.all(np.isfinite(R))


def test_skin_matrices_map_bind_joints_to_pose_joints(recording):
    P, Q = recording
    rb = bone_frames.bone_rotations(P[10], Q[10], True)
    rp = bone_frames.bone_rotations(P[200], Q[200], True)
    M = bone_frames.skin_matrices(P[10], rb, P[200], rp)
    assert M.shape == (25, 4, 4) and M.dtype == np.float64
    hom = np.concatenate([P[10], np.ones((25, 1))], 1)
    np.testing.assert_allclose(np.einsum("jab,jb->ja", M, hom)[:, :3], P[200], atol=1e-12)
    # a point one bone-length along bone j lands on the posed child joint
    for j in range(N_JOINTS):
        c = bone_frames.CHILD[j]
        if c >= 0:
            L = np.linalg.norm(P[10, c] - P[10, j])
            x = M[j] @ np.r_[P[10, j] + L * rotations.quat_to_mat(rb[j])[:, 1], 1]
            d = P[200, c] - P[200, j]
            np.testing.assert_allclose(x[:3], P[200, j] + L * d / np.linalg.norm(d), atol=1e-9)


def test_knee_hinge_gives_thigh_roll():
    """Same for the legs: the knee flexes backwards (the hinge sign differs from the elbow's)."""
    bind = a_pose()
    hip, knee = I["HipLeft"], I["KneeLeft"]
    bind[knee] = (bind[hip] + bind[I["AnkleLeft"]]) / 2  # a straight leg
    R0 = bone_frames.bone_matrices(bind)
    below = [I["AnkleLeft"], I["FootLeft"]]
    for ang in (np.radians(70), -np.radians(70)):
        p = bind.copy()
        p[below] = Rotation.from_rotvec(R0[hip][:, 0] * ang).apply(bind[below] - bind[knee]) + bind[knee]
        if p[I["AnkleLeft"], 2] > bind[I["AnkleLeft"], 2]:  # flexed backwards (away from the sensor)
            break
    else:
        raise AssertionError("no backward flexion found")
    np.testing.assert_allclose(bone_frames.bone_matrices(p)[hip], R0[hip], atol=1e-9)  # plain flexion: no roll
    roll = Rotation.from_rotvec(R0[hip][:, 1] * np.radians(40))
    p[below] = roll.apply(p[below] - bind[hip]) + bind[hip]
    np.testing.assert_allclose(bone_frames.bone_matrices(p)[hip], roll.as_matrix() @ R0[hip], atol=1e-9)
