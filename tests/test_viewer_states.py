"""Viewer state machine, HUD figures and room navigation (plain functions); the jitter buffer
has tests/test_viewer_jitter.py."""
import math

import numpy as np
import pytest

from services.viewer.hud import HudStats
from services.viewer.room import Navigator, Room
from services.viewer.states import LIVE, PAUSED, WAITING_MODEL, WAITING_SKELETON, Rate, ViewerState


class M:  # the state machine only looks at scan_id
    def __init__(self, scan_id):
        self.scan_id = scan_id


def test_waiting_model_skeleton_live_paused_live():
    s = ViewerState(pause_after_s=0.5, swap_s=1.0)
    assert s.state(0.0) == WAITING_MODEL and s.message(0.0) == "waiting for body model"
    assert s.on_model(M(1), 1.0)
    assert s.state(1.0) == WAITING_SKELETON and s.message(1.0) == "waiting for skeleton"
    s.on_arrival(1.98)
    assert s.state(1.99) == WAITING_SKELETON  # arriving, the first frame still in the jitter buffer
    s.on_frame({"k": 1}, 2.0)
    assert s.state(2.2) == LIVE and s.message(2.2) == ""
    assert s.state(2.6) == PAUSED
    assert s.message(5.18) == "stream paused - last frame 3.2 s ago"
    assert s.frame == {"k": 1}  # the last pose is held
    s.on_arrival(6.0)
    s.on_frame({"k": 2}, 6.05)
    assert s.state(6.1) == LIVE


def test_frames_before_the_model_are_kept():
    s = ViewerState()
    s.on_arrival(0.0)
    s.on_frame({"k": 1}, 0.0)
    assert s.state(0.1) == WAITING_MODEL
    s.on_model(M(3), 0.2)
    assert s.state(0.3) == LIVE


def test_state_follows_the_stream_not_the_render_loop():
    """A starved host: frames arrive at 30 Hz, the render loop applies one pose a second. The
    stream is live (and says how fast it arrives); the render rate is its own figure."""
    s = ViewerState(pause_after_s=0.5)
    s.on_model(M(1), 0.0)
    for k in range(90):
        t = 1.0 + k / 30
        s.on_arrival(t)
        if k % 30 == 0:
            s.on_frame({"k": k}, t)
    now = 1.0 + 89 / 30 + 0.01  # the newest pose was applied 0.98 s ago, longer than pause_after_s
    assert s.state(now) == LIVE and s.message(now) == ""
    h = s.health(now)
    assert h["state"] == LIVE and h["stream_fps"] == pytest.approx(30, abs=1) and h["stream_age_s"] == pytest.approx(0.01)
    assert h["poses_per_s"] == pytest.approx(1.0, abs=0.5) and (h["frames_received"], h["frames_applied"]) == (90, 3)
    # arrivals stop: paused, however recently a pose was applied
    s.on_frame({"k": 99}, now + 0.6)
    assert s.state(now + 0.6) == PAUSED
    h = s.health(now + 3.0)
    assert h["state"] == PAUSED and h["stream_fps"] == 0 and h["stream_age_s"] == pytest.approx(3.01)


def test_health_before_any_frame():
    h = ViewerState().health(5.0)
    assert h["state"] == WAITING_MODEL and h["stream_age_s"] is None and h["stream_fps"] == 0 == h["poses_per_s"]


def test_rate_counts_events_in_its_window():
    r = Rate(window_s=2.0)
    assert r.per_s(0.0) == 0 and r.age_s(0.0) is None
    for k in range(10):
        r.add(k * 0.5)  # 2 per second from 0 to 4.5 s
    assert r.per_s(4.5) == pytest.approx(2.0)
    assert r.per_s(6.0) == pytest.approx(0.5)  # only 4.5 is in (4.0, 6.0]
    assert r.age_s(6.0) == pytest.approx(1.5) and r.total == 10 and r.newest == 4.5


def test_new_scan_id_swaps_smoothly_and_same_id_is_ignored():
    s = ViewerState(swap_s=1.0)
    a, b = M(1), M(2)
    s.on_model(a, 0.0)
    sw = s.swap(0.1)
    assert sw.old is None and sw.new is a and sw.alpha == 1.0
    assert not s.on_model(M(1), 0.5)  # latched re-send of the same scan
    assert s.model is a
    assert s.on_model(b, 10.0)
    alphas = [s.swap(10.0 + t).alpha for t in (0.0, 0.25, 0.5, 0.75)]
    assert alphas[0] == 0.0 and all(x < y for x, y in zip(alphas, alphas[1:])) and 0.4 < alphas[2] < 0.6
    assert s.swap(10.5).old is a and s.swap(10.5).new is b
    done = s.swap(11.01)
    assert done.old is None and done.new is b and done.alpha == 1.0
    assert s.scan_id == 2 and s.models_received == 2


def test_bad_messages_counted():
    s = ViewerState()
    s.bad("net.scan", "bad_payload")
    s.bad("net.scan", "bad_payload")
    s.bad("net.skeleton", "crc")
    assert s.bad_total == 3 and s.bad_counts[("net.scan", "bad_payload")] == 2


def test_hud_figures():
    h = HudStats()
    for k in range(30):
        h.on_render(10 + k / 30)
        h.on_skeleton(60, 3.0 + (k % 3), 10 + k / 30)
    now = 10 + 29 / 30
    assert h.fps(now) == pytest.approx(30, abs=1)
    assert h.kbit_s(now) == pytest.approx(30 * 60 * 8 / 1000, rel=0.05)
    assert h.latency_ms() == pytest.approx(4.0)
    h.on_scan(7, 14000, 28000, 812_000)
    lines = h.lines(now)
    assert any("scan 7: 14000 vertices" in x for x in lines) and any("frames lost 0" in x for x in lines)
    assert "skeleton latency 4.0 ms network" in lines[1] and "buffer" not in lines[1]  # nothing applied yet


def test_hud_latency_in_measured_parts():
    h = HudStats()
    assert h.parts_ms() == {"network": None, "buffer": None, "render": None}
    assert h.lines(0.0)[1] == "skeleton latency -"
    for k in range(30):
        h.on_skeleton(60, 2.0, k / 30)
        h.on_applied(5.0 + (k % 2))  # arrival -> out of the jitter buffer
        h.on_shown(14.0)  # applied -> render returned
    assert h.parts_ms() == {"network": 2.0, "buffer": 5.5, "render": 14.0}
    assert h.lines(1.0)[1] == "skeleton latency 2.0 ms network + 5.5 ms buffer + 14.0 ms render"


def test_hud_network_part_leaves_out_messages_that_waited_through_a_render():
    h = HudStats()
    for k in range(10):
        h.on_skeleton(60, 30.0, k / 30, prompt=False)  # read after a render: all there is
    assert h.parts_ms()["network"] == 30.0
    for k in range(10, 20):
        h.on_skeleton(60, 2.0 if k % 2 else 31.0, k / 30, prompt=k % 2 == 1)
    assert h.parts_ms()["network"] == 2.0 and h.latency_ms() == 2.0


def test_navigation_is_bounded_by_the_walls():
    room = Room(0.0, 2.0, -0.9, 6.0, 6.0, 2.8)
    nav = Navigator(room, target=(0.0, 0.0, 2.0))
    x0, x1, y0, y1, z0, z1 = room.bounds
    assert nav.inside()
    e0 = nav.eye.copy()
    for _ in range(200):  # walk forward through the person and on into the far wall
        nav.walk(0.15)
    assert nav.eye[2] <= z1 - nav.margin_m + 1e-9 and nav.inside()
    for _ in range(200):
        nav.walk(0, 0.2)
    assert nav.inside() and min(abs(nav.eye[0] - x0), abs(nav.eye[0] - x1)) == pytest.approx(nav.margin_m)
    nav.turn(math.pi / 2)
    for _ in range(100):
        nav.walk(0.3, up_m=0.5)
    assert nav.inside() and nav.eye[1] <= y1 - nav.margin_m + 1e-9
    nav.reset()
    np.testing.assert_allclose(nav.eye, e0)


def test_orbit_keeps_distance_and_looks_at_the_person():
    room = Room(0.0, 2.0, -0.9, 8.0, 8.0, 2.8)
    nav = Navigator(room, target=(0.0, 0.0, 2.0))
    t = nav.target
    d0 = np.linalg.norm((nav.eye - t)[[0, 2]])
    for _ in range(9):
        nav.orbit(math.radians(20))
        assert np.linalg.norm((nav.eye - t)[[0, 2]]) == pytest.approx(d0)
        f = nav.forward
        to_t = (t - nav.eye)[[0, 2]]
        assert np.dot(f[[0, 2]], to_t) / np.linalg.norm(f[[0, 2]]) / np.linalg.norm(to_t) > 0.999
    pos, focal, up = nav.camera()
    assert up == (0.0, 1.0, 0.0) and np.linalg.norm(np.subtract(focal, pos)) == pytest.approx(1.0)


def test_keys_drive_the_navigator_and_toggles():
    from services.viewer.app import Viewer
    from services.viewer.controls import Gamepad, key_action
    v = Viewer(None)
    e0 = v.nav.eye.copy()
    assert key_action(v, "w") == "w" and v.nav.eye[2] > e0[2]  # towards the person (+Z)
    key_action(v, "d")
    key_action(v, "Left")
    key_action(v, "q")
    assert v.nav.inside()
    key_action(v, "r")
    np.testing.assert_allclose(v.nav.eye, e0)
    assert v.hud_visible and key_action(v, "h") == "h" and not v.hud_visible
    assert v.method == "dqs" and key_action(v, "l") == "l" and v.method == "lbs"
    assert key_action(v, "F12") is None
    pad = Gamepad("/nonexistent/js9")
    assert not pad.present
    pad.apply(v, 0.1)  # absent: harmless
