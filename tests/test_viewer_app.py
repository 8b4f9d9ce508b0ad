"""The viewer's message handling over real ZeroMQ sockets on loopback: net.scan + net.skeleton
(helper codecs), local scan.body + sensor.bodies, bad messages counted and skipped."""
import os
import time

import numpy as np
import pytest

from bodycast import scancodec, skelcodec
from bodycast.bus import Bus, receiver_hook
from services.viewer.animate import Skinner
from services.viewer.app import Viewer
from bodycast.demo_person import body_model as makehuman_model
from services.viewer.states import LIVE, PAUSED, WAITING_MODEL, WAITING_SKELETON

from helpers_bus import port_offset, wait_subscribers
from helpers_data import kinectron_bodies


@pytest.fixture(scope="module", autouse=True)
def _ports():
    old = os.environ.get("BODYCAST_PORT_OFFSET")
    os.environ["BODYCAST_PORT_OFFSET"] = str(port_offset())
    yield
    if old is None:
        os.environ.pop("BODYCAST_PORT_OFFSET", None)
    else:
        os.environ["BODYCAST_PORT_OFFSET"] = old


@pytest.fixture(scope="module")
def model():
    return makehuman_model()


@pytest.fixture(scope="module")
def frames(model):
    return kinectron_bodies(model, tracking_id=9)


def _pump(bus, viewer, seconds, until=None):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        now = time.monotonic()
        for m in bus.poll(5):
            viewer.handle(m, time.monotonic())
        viewer.step(time.monotonic(), render=False)
        if until is not None and until(now):
            return True
    return False


def test_net_scan_and_skeleton_over_the_bus(model, frames):
    tx, rx = Bus("streamer"), Bus("viewer", hook=receiver_hook())
    try:
        pscan, pskel = tx.publisher("net.scan"), tx.publisher("net.skeleton", two_paths=True)
        rx.subscribe("net.scan")
        rx.subscribe("net.skeleton", two_paths=True)
        asked = []
        viewer = Viewer(None, jitter_ms=20, request_keyframe=lambda: asked.append(time.monotonic()))
        wait_subscribers(tx, pscan)
        wait_subscribers(tx, pskel, 2)  # both TCP paths
        assert viewer.state.state(time.monotonic()) == WAITING_MODEL
        # a corrupt scan first: counted and skipped
        pscan.publish({"scan_id": 3, "codec": "draco-jpeg/1", "payload": b"\x00garbage" * 10, "raw_bytes": 80}, 0)
        assert _pump(rx, viewer, 5, lambda now: viewer.state.bad_total >= 1)
        assert viewer.state.state(time.monotonic()) == WAITING_MODEL
        name, payload = scancodec.encode(model)
        pscan.publish({"scan_id": 4, "codec": name, "payload": payload, "raw_bytes": 1}, 1)
        assert _pump(rx, viewer, 10, lambda now: viewer.state.model is not None)
        assert viewer.state.state(time.monotonic()) == WAITING_SKELETON and viewer.state.scan_id == 4
        enc = skelcodec.Encoder(keyframe_interval=10)
        t0 = time.time_ns()
        sent = []
        for k in range(40):
            stamp = t0 + k * 33_333_333
            body = frames[k]
            payload = enc.encode(body, stamp)
            if k in (25, 26, 27):  # lost on the way: the decoder waits for the keyframe at 30
                continue
            pskel.publish({"payload": payload}, k, stamp)
            sent.append(body)
            if k == 20:
                pskel.publish({"payload": b"\xc0\x00\x05\x00broken-crc"}, 999, stamp)  # corrupt frame (format 2 magic)
            _pump(rx, viewer, 0.033)
        _pump(rx, viewer, 0.3)
        now = time.monotonic()
        assert viewer.state.frames_applied >= 30  # ~40 (a slow poll may skip a few, never reorder)
        assert viewer.state.bad_counts[("net.skeleton", "bad_crc")] == 1
        # the gap at 25..27: the deltas 28, 29 asked for a keyframe, once (at most every 0.5 s)
        assert len(asked) == viewer.keyframe_requests == 1
        # frames 25..29 are never shown and counted lost; on a loaded machine a few more may be (late
        # past the jitter buffer, or passed over by a slow poll), but never more than were not applied
        assert 5 <= viewer.hud.lost <= 40 - viewer.state.frames_applied
        # the shown frame is the last one sent (decoded within the codec's 1.73 mm)
        last = viewer.state.frame
        assert np.abs(last.position_m - sent[-1]["position_m"]).max() < 2e-3
        assert viewer.hud.kbit_s(now) >= 0 and viewer.hud.latency_ms() is not None
        parts = viewer.hud.parts_ms()  # measured: the bus read -> out of the buffer (no renderer here)
        assert parts["network"] is not None and parts["buffer"] is not None and parts["render"] is None
        # messages read after waiting through a render do not count their wait as network time:
        # 20 of the last 30 stamped a second ago, the network part stays what the prompt ones say
        for k in range(20):
            old_stamp = t0 - 1_000_000_000 + k
            pskel.publish({"payload": enc.encode(frames[k], old_stamp)}, 40 + k, old_stamp)
        got, end = [], time.monotonic() + 3
        while len(got) < 20 and time.monotonic() < end:
            got += rx.poll(50)
        for m in got:
            viewer.handle(m, time.monotonic(), waited_s=0.1)
        assert len(got) == 20 and viewer.hud.parts_ms()["network"] < 500 <= max(ms for ms, _ in viewer.hud._lat)
        assert 0 <= viewer.jitter.status()["delay_ms"] <= 20.0  # within the ceiling (jitter_ms)
        # posed vertices follow the frame: same as skinning the decoded frame directly
        v, _ = viewer.posed(4, last)
        ref, _ = Skinner(viewer.state.model).pose(last.position_m, last.orientation_xyzw, True)
        assert np.abs(v - ref).max() < 1e-6
        _pump(rx, viewer, 0.7)
        assert viewer.state.state(time.monotonic()) == PAUSED
        assert "stream paused - last frame" in viewer.state.message(time.monotonic())
    finally:
        tx.close()
        rx.close()


def test_local_input_swap_and_bad_bodies(model, frames):
    from dataclasses import replace
    tx, rx = Bus("rigger"), Bus("viewer")
    try:
        pbody, pbodies = tx.publisher("scan.body"), tx.publisher("sensor.bodies")
        rx.subscribe("scan.body")
        rx.subscribe("sensor.bodies")
        viewer = Viewer(None, jitter_ms=0, swap_s=0.3)
        wait_subscribers(tx, pbody)
        wait_subscribers(tx, pbodies)
        pbody.publish(model.to_msg(), 0)
        assert _pump(rx, viewer, 10, lambda now: viewer.state.model is not None)
        for k in range(5):
            pbodies.publish({"bodies": [frames[k]]}, k)
        assert _pump(rx, viewer, 5, lambda now: viewer.state.state(now) == LIVE)
        _pump(rx, viewer, 0.5)  # let the rest of the burst play out of the jitter buffer first
        # non-finite joints are rejected by the schema at the bus (counted there); a valid message
        # the viewer cannot use (all joints in one spot) is counted here and skipped
        applied = viewer.state.frames_applied
        bad = dict(frames[5], position_m=np.zeros((25, 3), np.float32))
        pbodies.publish({"bodies": [bad]}, 5)
        assert _pump(rx, viewer, 5, lambda now: viewer.state.bad_total == 1)
        assert viewer.state.bad_counts[("sensor.bodies", "degenerate_skeleton")] == 1
        assert viewer.state.frames_applied == applied
        # a new scan id swaps smoothly; the same id again changes nothing
        pbody.publish(model.to_msg(), 1)  # a latched re-send: same scan id
        _pump(rx, viewer, 0.2)
        assert viewer.state.models_received == 1
        m2 = replace(model, scan_id=model.scan_id + 1)
        pbody.publish(m2.to_msg(), 2)
        assert _pump(rx, viewer, 10, lambda now: viewer.state.scan_id == m2.scan_id)
        sw = viewer.state.swap(time.monotonic())
        assert sw.new.scan_id == m2.scan_id
        _pump(rx, viewer, 0.4)
        assert viewer.state.swap(time.monotonic()).old is None
    finally:
        tx.close()
        rx.close()


def test_undecodable_fields_never_crash():
    from types import SimpleNamespace
    viewer = Viewer(None)
    bad = [("net.scan", {"scan_id": 1, "codec": "nope/9", "payload": b"x", "raw_bytes": 1}),
           ("net.skeleton", {"payload": b""}), ("net.skeleton", {"payload": b"\xb1" * 40}),
           ("scan.body", {"scan_id": 1, "method": "skin"}), ("sensor.bodies", {"bodies": [{"position_m": 1}]}),
           ("other.topic", {})]
    for topic, fields in bad:
        viewer.handle(SimpleNamespace(topic=topic, fields=fields, header={"stamp_ns": 0, "seq": 0}, nbytes=10,
                                      recv_wall_ns=0))
    assert viewer.state.bad_total == len(bad)
    assert viewer.state.state(0.0) == WAITING_MODEL
    assert {t for t, _ in viewer.state.bad_counts} == {t for t, _ in bad}
