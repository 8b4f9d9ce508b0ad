"""Camera paths (--camera front / follow / orbit) on the room navigator, with a fake clock; and
the headless viewer following one on the video's clock."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from services.viewer.app import Viewer
from services.viewer.camera_path import CameraPath, for_video, resolve
from services.viewer.controls import key_action
from services.viewer.room import Navigator, Room


def _nav():
    room = Room(0.0, 2.1, -0.9)
    return Navigator(room, target=(0.0, 0.0, 2.1))


def _azimuth(nav):
    d = nav.eye - nav.target
    return math.degrees(math.atan2(d[0], d[2])) % 360


def _same_angle(a_deg, b_deg, tol=1e-6):
    return abs((a_deg - b_deg + 180) % 360 - 180) < tol


def _looks_at_target(nav):
    to_t = (nav.target - nav.eye)[[0, 2]]
    f = nav.forward[[0, 2]]
    return np.dot(f, to_t) / np.linalg.norm(f) / np.linalg.norm(to_t) > 0.9999


def test_auto_is_orbit_for_videos_and_front_otherwise():
    assert resolve("auto", headless_video=True) == "orbit"
    assert resolve("auto", headless_video=False) == "front"
    assert resolve("follow", headless_video=True) == "follow"
    with pytest.raises(ValueError):
        resolve("spin", False)


def test_orbit_goes_front_left_back_right_then_settles_in_front():
    nav = _nav()
    path = for_video("orbit", 20.0)  # front 0-2 s, orbit 2-16 s, front 16-20 s
    start = nav.eye.copy()
    for t in (0.0, 1.9):
        path.update(nav, t)
        np.testing.assert_allclose(nav.eye, start, atol=1e-9)
    seen = []
    for name, deg in (("left", 90), ("back", 180), ("right", 270)):
        t = path.time_of_angle(math.radians(deg))
        assert 2.0 < t < 16.0
        path.update(nav, t)
        assert _same_angle(_azimuth(nav), 180 + deg)  # 180: in front (-Z side)
        assert np.linalg.norm((nav.eye - nav.target)[[0, 2]]) == pytest.approx(2.6)
        assert _looks_at_target(nav)
        seen.append((name, nav.eye.copy()))
    # the person faces the sensor (-Z), so their left side is camera space -X
    assert seen[0][1][0] < -2.5 and seen[1][1][2] > nav.target[2] + 2.5 and seen[2][1][0] > 2.5
    assert path.time_of_angle(math.radians(90)) < path.time_of_angle(math.radians(180)) < 9.0 + 3.5
    for t in (16.0, 19.9):
        path.update(nav, t)
        np.testing.assert_allclose(nav.eye, start, atol=1e-6)
    # the orbit turns about the person where they are now
    nav.target = nav.target + [0.4, 0.0, -0.2]
    path.update(nav, path.time_of_angle(math.pi))
    assert nav.eye[2] == pytest.approx(nav.target[2] + 2.6) and nav.eye[0] == pytest.approx(nav.target[0])


def test_a_move_by_hand_ends_the_orbit():
    v = Viewer(None, camera=CameraPath("orbit", hold_s=0.0, orbit_s=10.0))
    v.camera_path.update(v.nav, 2.5)
    key_action(v, "w")
    assert v.camera_path.mode == "front"
    eye = v.nav.eye.copy()
    v.camera_path.update(v.nav, 5.0)
    np.testing.assert_allclose(v.nav.eye, eye)


def test_follow_rides_along_and_front_stays():
    for mode in ("follow", "front"):
        nav = _nav()
        path = CameraPath(mode)
        path.update(nav, 0.0)
        eye, yaw = nav.eye.copy(), nav.yaw
        nav.target = nav.target + [0.5, 0.02, 0.3]  # the person walks (and bobs)
        path.update(nav, 0.1)
        want = eye + [0.5, 0.0, 0.3] if mode == "follow" else eye
        np.testing.assert_allclose(nav.eye, want, atol=1e-9)
        assert nav.yaw == yaw


def _msg(topic, fields, stamp_ns=0, seq=0):
    return SimpleNamespace(topic=topic, fields=fields, header={"stamp_ns": stamp_ns, "seq": seq}, nbytes=100,
                           recv_wall_ns=0)


def test_viewer_moves_the_camera_on_the_path_clock():
    from bodycast.demo_person import body_model
    from services.viewer.render import Renderer
    model = body_model()
    r = Renderer((320, 180), hud=False)
    try:
        v = Viewer(r, camera=for_video("orbit", 10.0))
        v.handle(_msg("scan.body", model.to_msg()), 0.0)
        v.step(0.1, camera_t=v.camera_path.time_of_angle(math.pi))  # the video loop gives the video's time
        assert _same_angle(_azimuth(v.nav), 0.0)  # behind the person
        st = v.view_status()
        assert st["camera_mode"] == "orbit" and st["representation"] == ["surface"]
        np.testing.assert_allclose(st["camera"]["position"], v.nav.eye, atol=1e-3)  # as rendered
    finally:
        r.close()
