"""bodycast.vmc: Kinect 25 joints <-> VMC (VRM humanoid) bones, checked numerically both ways.

Known poses with the expected Unity rotations worked out by hand (left-handed, +X right, +Y up,
+Z forward; Unity's rotation about +Y by +90 degrees takes forward to right), the round trip on a
synthetic pose (no data needed) and on the real Kinect v2 recording (skipped without it), each
also through the OSC bytes (float32)."""
from __future__ import annotations

import numpy as np
import pytest

from bodycast import skelcodec, vmc, vmc_osc
from bodycast.bone_frames import bone_matrices, bone_rotations
from bodycast.rotations import axis_angle_to_mat, mat_to_quat, rotation_error_deg
from bodycast.skeleton import INDEX, JOINTS, N_JOINTS, PARENTS

from helpers_data import KINECTRON, shared_data

REST = vmc.DEFAULT_REST
ORIGIN = (0.1, -1.0, 2.5)
#: The Kinect joints that are VRM joints (the rest ride rigidly on the Head and Hand bones).
VRM_JOINTS = sorted(set(vmc.AT_JOINT.values()))
#: Bone frames whose bone ends at no VRM joint (Hand -> HandTip) or that are leaves.
HAND_TIP_FRAMES = [INDEX["HandLeft"], INDEX["HandRight"]]


def _q(axis, deg) -> np.ndarray:
    a = np.asarray(axis, float)
    return mat_to_quat(axis_angle_to_mat(a / np.linalg.norm(a), np.radians(deg)))


def _standing(offset=(0.0, -0.1, 2.4)) -> np.ndarray:
    """The rest T-pose placed in front of the camera, camera space."""
    return REST.joints_m + np.asarray(offset)


def _through_osc(pose: vmc.VmcPose) -> vmc.VmcPose:
    """The pose as a receiver reads it from one bundle datagram."""
    r = vmc_osc.Reader(lambda *a: pytest.fail(f"dropped {a}"))
    r.feed(vmc_osc.bundle(pose, 1.0))
    assert r.frame_ended and r.pending
    return r.take()


def _random_pose(rng, rest=REST) -> np.ndarray:
    """Kinect joints from random bone rotations (within a person's range) by the VMC side's own
    forward kinematics, then once through both conversions: a pose in the image of the conversion
    (twists as bodycast.bone_frames derives them from positions)."""
    bones = {b: (None, _q(rng.normal(size=3), rng.uniform(0, 50))) for b in vmc.BONES}
    root = np.array([rng.uniform(-0.5, 0.5), 0.0, rng.uniform(-0.5, 0.5)])
    P, _ = vmc.vmc_to_kinect(vmc.VmcPose(root, _q([0, 1, 0], rng.uniform(-60, 60)), bones), rest, ORIGIN)
    return vmc.vmc_to_kinect(vmc.kinect_to_vmc(P, rest, ORIGIN), rest, ORIGIN)[0]


def test_the_t_pose_is_every_bone_at_rest_standing_on_the_floor():
    pose = vmc.kinect_to_vmc(_standing(), REST, ORIGIN)
    assert list(pose.bones) == list(vmc.BONES)
    for b, (_, q) in pose.bones.items():
        assert rotation_error_deg(q, [0, 0, 0, 1]) < 1e-6, b
    hips = _standing()[INDEX["SpineBase"]]
    # Unity = diag(1, 1, -1) (camera - origin); the root on the floor under the hips
    np.testing.assert_allclose(pose.root_position, [hips[0] - 0.1, 0.0, -(hips[2] - 2.5)], atol=1e-12)
    np.testing.assert_allclose(pose.bones["Hips"][0], [0, hips[1] + 1.0, 0], atol=1e-12)
    # rest local positions: the left arm runs along Unity -X, the right along +X, the spine up
    assert pose.bones["LeftLowerArm"][0][0] < -0.2 and pose.bones["RightLowerArm"][0][0] > 0.2
    assert pose.bones["Spine"][0][1] > 0.3


@pytest.mark.parametrize("joint_dir, bone, expected", [
    # the left arm straight forward (camera -Z: towards the camera) = Unity rotation +90 deg about +Y
    (("Left", (0, 0, -1)), "LeftUpperArm", _q([0, 1, 0], 90)),
    # the left arm straight down = +90 deg about Unity +Z (-X turns to -Y)
    (("Left", (0, -1, 0)), "LeftUpperArm", _q([0, 0, 1], 90)),
    # the right arm straight down = -90 deg about +Z
    (("Right", (0, -1, 0)), "RightUpperArm", _q([0, 0, 1], -90)),
])
def test_a_known_arm_pose_gives_the_unity_rotation_worked_out_by_hand(joint_dir, bone, expected):
    side, d = joint_dir
    P = _standing()
    sh = INDEX["Shoulder" + side]
    for j, k in (("Elbow", 1), ("Wrist", 2), ("Hand", 3), ("HandTip", 4)):
        P[INDEX[j + side]] = P[sh] + np.asarray(d, float) * 0.2 * k
    P[INDEX["Thumb" + side]] = P[INDEX["Wrist" + side]] + np.asarray(d, float) * 0.05
    pose = vmc.kinect_to_vmc(P, REST, ORIGIN)
    assert rotation_error_deg(pose.bones[bone][1], expected) < 1.0
    assert rotation_error_deg(pose.bones[bone.replace("Upper", "Lower")][1], [0, 0, 0, 1]) < 1.0  # straight elbow


def test_a_person_turned_to_their_left_turns_the_hips_minus_90_about_unity_y():
    turn = axis_angle_to_mat(np.array([0.0, 1.0, 0.0]), np.radians(90))  # camera: forward -Z -> -X (their left)
    P = REST.joints_m @ turn.T + [0, -0.1, 2.4]
    pose = vmc.kinect_to_vmc(P, REST, ORIGIN)
    assert rotation_error_deg(pose.bones["Hips"][1], _q([0, 1, 0], -90)) < 1e-6
    for b in vmc.BONES[1:]:  # the rest follows the hips: local rotations stay at rest
        assert rotation_error_deg(pose.bones[b][1], [0, 0, 0, 1]) < 1e-6, b


def test_a_performer_lowering_the_left_arm_puts_the_elbow_below_the_shoulder():
    pose = vmc.kinect_to_vmc(_standing(), REST, ORIGIN)
    pose.bones["LeftUpperArm"] = (pose.bones["LeftUpperArm"][0], _q([0, 0, 1], 90))
    pose.bones["Head"] = (pose.bones["Head"][0], _q([1, 0, 0], 30))  # a nod: Unity +X tips +Y towards +Z (forward)
    P, _ = vmc.vmc_to_kinect(_through_osc(pose), REST, ORIGIN)
    up_arm = vmc.DEFAULT_LENGTHS_M[INDEX["ElbowLeft"]]
    np.testing.assert_allclose(P[INDEX["ElbowLeft"]] - P[INDEX["ShoulderLeft"]], [0, -up_arm, 0], atol=1e-6)
    assert P[INDEX["WristLeft"], 1] < P[INDEX["ElbowLeft"], 1] - 0.2
    head = P[INDEX["Head"]] - P[INDEX["Neck"]]  # forward is the camera's -Z
    assert head[2] == pytest.approx(-np.sin(np.radians(30)) * vmc.DEFAULT_LENGTHS_M[INDEX["Head"]], abs=1e-6)
    np.testing.assert_allclose(P[INDEX["ElbowRight"]], _standing()[INDEX["ElbowRight"]], atol=1e-6)


@pytest.mark.parametrize("positions", ["rest", "measured"])
def test_a_synthetic_pose_comes_back_the_same_both_ways(positions):
    rng = np.random.default_rng(24)
    for _ in range(20):
        P = _random_pose(rng)
        pose = vmc.kinect_to_vmc(P, REST, ORIGIN, positions=positions)
        got = _through_osc(pose)
        Q, W = vmc.vmc_to_kinect(got, REST, ORIGIN, use_positions=positions == "measured")
        assert np.abs(Q - P).max() < 1e-5  # metres: float32 OSC values, all 25 joints
        again = vmc.kinect_to_vmc(Q, REST, ORIGIN, positions=positions)
        for b in vmc.BONES:  # VMC -> Kinect -> VMC
            assert rotation_error_deg(again.bones[b][1], pose.bones[b][1]) < 0.01, b
            np.testing.assert_allclose(again.bones[b][0], pose.bones[b][0], atol=1e-5)
        W0 = vmc.world_rotations(P, REST)
        assert max(rotation_error_deg(mat_to_quat(W0[b]), mat_to_quat(W[b])) for b in W0) < 0.01


def test_coincident_joints_are_refused_and_a_collapsed_bone_keeps_its_rest():
    with pytest.raises(ValueError, match="degenerate skeleton"):
        vmc.kinect_to_vmc(np.zeros((N_JOINTS, 3)))
    P = _standing()
    P[INDEX["FootLeft"]] = P[INDEX["AnkleLeft"]]  # Kinect puts a lost foot on the ankle
    pose = vmc.kinect_to_vmc(P, REST, ORIGIN)
    assert rotation_error_deg(pose.bones["LeftFoot"][1], [0, 0, 0, 1]) < 1e-6
    Q, _ = vmc.vmc_to_kinect(pose, REST, ORIGIN)
    np.testing.assert_allclose(Q[INDEX["FootLeft"]], _standing()[INDEX["FootLeft"]], atol=1e-9)


def test_the_model_gives_the_rest_skeleton_its_bone_lengths_left_and_right_averaged():
    P = _random_pose(np.random.default_rng(3))
    P[INDEX["ElbowLeft"]] += 0.04 * (P[INDEX["ElbowLeft"]] - P[INDEX["ShoulderLeft"]])  # an uneven arm
    P[INDEX["ThumbRight"]] = P[INDEX["WristRight"]]  # a degenerate bone: default length
    rest = vmc.rest_from_joints(P)
    L = np.linalg.norm(rest.joints_m[1:] - rest.joints_m[PARENTS[1:]], axis=1)
    up = [INDEX["ElbowLeft"] - 1, INDEX["ElbowRight"] - 1]
    assert L[up[0]] == pytest.approx(L[up[1]])
    assert L[INDEX["ThumbRight"] - 1] == pytest.approx(vmc.DEFAULT_LENGTHS_M[INDEX["ThumbRight"]])
    pose = vmc.kinect_to_vmc(P, rest, ORIGIN)
    Q, _ = vmc.vmc_to_kinect(pose, rest, ORIGIN)
    assert np.abs(Q - P)[VRM_JOINTS].max() < 0.01  # the model's proportions, the pose's directions


@pytest.fixture(scope="module")
def recording():
    from bodycast.skeleton_file import load_recording
    frames = [b[0] for _, b in load_recording(shared_data(KINECTRON)) if b]
    return (np.array([b["position_m"] for b in frames], np.float64),
            np.array([b["orientation_xyzw"] for b in frames], np.float64))


def test_the_real_recording_round_trips_kinect_vmc_kinect(recording):
    """Measured positions: the 18 Kinect joints that are VRM joints come back within float32
    precision, every bone frame but the hands' (Hand -> HandTip rides on the hand) within a
    degree, the sent rotations exactly; the rest skeleton keeps its own bone lengths."""
    P, O = recording
    out, rest_err, rot_err = [], [], 0.0
    for p, o in zip(P, O):
        pose = vmc.kinect_to_vmc(p, REST, ORIGIN, o, True, positions="measured")
        Q, W = vmc.vmc_to_kinect(_through_osc(pose), REST, ORIGIN, use_positions=True)
        out.append(Q)
        W0 = vmc.world_rotations(p, REST, o, True)
        rot_err = max(rot_err, max(rotation_error_deg(mat_to_quat(W0[b]), mat_to_quat(W[b])) for b in W0))
        R, _ = vmc.vmc_to_kinect(_through_osc(vmc.kinect_to_vmc(p, REST, ORIGIN, o, True)), REST, ORIGIN)
        rest_err.append(np.linalg.norm(R - p, axis=1))
    out = np.array(out)
    err_mm = 1000 * np.linalg.norm(out - P, axis=-1)
    assert err_mm[:, VRM_JOINTS].max() < 0.05, dict(zip(JOINTS, err_mm.max(0).round(3)))
    assert rot_err < 0.05
    frames = rotation_error_deg(bone_rotations(P), bone_rotations(out))
    keep = [j for j in range(N_JOINTS) if j not in HAND_TIP_FRAMES + [INDEX["HandTipLeft"], INDEX["HandTipRight"]]]
    assert frames[:, keep].max() < 1.0, dict(zip(JOINTS, frames.max(0).round(2)))
    # the rest skeleton: directions kept, Kinect's frame-to-frame bone length noise not followed
    rest_err = np.array(rest_err)
    assert rest_err[:, INDEX["SpineBase"]].max() < 1e-5
    assert np.median(rest_err[:, VRM_JOINTS]) < 0.05


def test_the_performers_rolls_reach_bodycasts_bone_frames_through_kinect_orientations():
    """A chest turned 20 deg on the hips and a straight left arm rolled 30 deg about itself:
    positions alone give half the chest's turn and none of the roll; with the orientations
    kinect_orientations publishes (through the skeleton codec, as they travel) bodycast.bone_frames
    takes the chest's whole and half the upper arm's (its weight for Kinect roll there)."""
    down = axis_angle_to_mat(np.array([0, 0, 1.0]), np.radians(90))
    roll = axis_angle_to_mat(np.array([0, -1.0, 0]), np.radians(30))  # about the lowered arm (Unity -Y)
    pose = vmc.VmcPose(np.zeros(3), np.array([0, 0, 0, 1.0]),
                       {"LeftUpperArm": (None, mat_to_quat(roll @ down)), "Spine": (None, _q([0, 1, 0], 20))})
    P, W = vmc.vmc_to_kinect(pose, REST, ORIGIN)
    O = vmc.kinect_orientations(P, W, REST)
    assert np.all(O[[INDEX["Head"], INDEX["FootLeft"], INDEX["ThumbLeft"]]] == 0)  # leaves stay zero
    enc, dec = skelcodec.Encoder(), skelcodec.Decoder()
    got = dec.decode(enc.encode({"body_number": 0, "tracking_id": 1, "position_m": P.astype(np.float32),
                                 "orientation_xyzw": O, "has_orientation": True}, 1000))
    assert got["swing_from_bone"][[INDEX["SpineShoulder"], INDEX["ElbowLeft"]]].all()  # the codec's compact mode

    def off(R, j, b):  # degrees between bodycast's bone frame j and the performer's
        return float(rotation_error_deg(mat_to_quat(R[j]), mat_to_quat(W[b] @ REST.frames[j])))

    R0 = bone_matrices(got["position_m"])
    R1 = bone_matrices(got["position_m"], got["orientation_xyzw"], True)
    up, arm = INDEX["SpineMid"], INDEX["ShoulderLeft"]
    assert off(R0, up, "UpperChest") == pytest.approx(10, abs=1.5) and off(R1, up, "UpperChest") < 1.5
    assert off(R0, arm, "LeftUpperArm") == pytest.approx(30, abs=1.5)
    assert off(R1, arm, "LeftUpperArm") == pytest.approx(15, abs=1.5)
