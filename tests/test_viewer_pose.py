"""The step's Pose (services/viewer/frame.py): a frame's bone matrices worked out once, and the
same ones skin the desktop model and make the web page's pose message."""
from types import SimpleNamespace

import numpy as np

from bodycast.demo_person import body_model
from services.viewer.animate import Skinner
from services.viewer.app import Viewer
from services.viewer.web import pose_message


def _msg(topic, fields, stamp_ns=0, seq=0):
    return SimpleNamespace(topic=topic, fields=fields, header={"stamp_ns": stamp_ns, "seq": seq}, nbytes=100,
                           recv_wall_ns=0)


def test_one_pose_per_frame_for_the_scene_and_the_page():
    model = body_model()
    rng = np.random.default_rng(5)
    P = (np.asarray(model.joints_m) + rng.normal(0, 0.02, (25, 3))).astype(np.float32)
    body = {"body_number": 0, "tracking_id": 1, "position_m": P, "orientation_xyzw": np.zeros((25, 4), np.float32),
            "has_orientation": False, "tracking_state": np.full(25, 2, np.uint8)}
    v = Viewer(None, jitter_ms=0)
    v.handle(_msg("scan.body", model.to_msg()), 0.0)
    v.handle(_msg("sensor.bodies", {"bodies": [body]}, 123_000, 1), 0.1)
    assert v.apply_due(0.1)
    pose, _ = v.pose(0.1)
    assert v.pose(0.12)[0] is pose  # worked out once while the frame is shown
    sk = Skinner(model)
    R = sk.bones(P)
    np.testing.assert_allclose(pose.bones[model.scan_id], R)
    np.testing.assert_allclose(pose.skin[model.scan_id], sk.matrices(P))
    # the page's message from these bones is the one made from the frame itself
    f = v.state.frame
    assert pose_message.encode_bones(pose.bones[model.scan_id], f.position_m[0], f.stamp_ns, 7, model.scan_id) == \
        pose_message.encode({"position_m": P, "stamp_ns": 123_000}, model.bind_rotation_xyzw, 7, model.scan_id)
    v.handle(_msg("sensor.bodies", {"bodies": [dict(body, position_m=P + np.float32(0.01))]}, 156_000, 2), 0.15)
    v.apply_due(0.15)
    assert v.pose(0.15)[0] is not pose
