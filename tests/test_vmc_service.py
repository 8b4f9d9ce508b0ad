"""bodycast vmc as processes on real sockets: ``--send`` reads net.skeleton as a receiver does and
sends VMC over UDP; ``--receive`` turns a VMC performer's UDP datagrams into sensor.bodies. This
test's UDP socket stands in for the VMC apps (VSeeFace, EVMC4U...): it reads what the sender sends
with python-osc, checks it, and forwards it to the receiver, so a pose also goes Kinect -> VMC ->
Kinect through both processes. Bad datagrams and frames are counted, never a crash. ``--input
local`` (sensor.bodies, scan.body) is checked in-process on a real bus."""
from __future__ import annotations

import json
import socket
import time

import numpy as np
import pytest
import zmq

import helpers_bus as h
from bodycast import registry, skelcodec, vmc, vmc_osc
from bodycast.bus import Bus
from bodycast.rotations import rotation_error_deg
from services.vmc.send import Sender

OFFSET = h.port_offset()
RX_OFFSET = OFFSET + 150  # the receiver publishes sensor.bodies: its own ports
ORIGIN = "0,-1.0,2.5"


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _health(offset: int) -> dict:
    ctx = zmq.Context.instance()
    s = ctx.socket(zmq.REQ)
    s.setsockopt(zmq.LINGER, 0)
    s.connect(f"tcp://127.0.0.1:{int(registry.load().services['vmc']['health_port']) + offset}")
    s.send(b"health")
    try:
        assert s.poll(5000), "vmc did not answer its health endpoint"
        return json.loads(s.recv())
    finally:
        s.close()


def _poses(n: int) -> list[np.ndarray]:
    """A body waving its left arm and bending its right knee, camera space, metres."""
    rng = np.random.default_rng(1)
    out = []
    for k in range(n):
        t = k / 30
        bones = {"LeftUpperArm": (None, vmc_osc_q([0, 0, 1], 60 * np.sin(2 * t))),
                 "LeftLowerArm": (None, vmc_osc_q([0, 1, 0], 40 + 30 * np.sin(3 * t))),
                 "RightUpperLeg": (None, vmc_osc_q([1, 0, 0], -30 - 20 * np.sin(t))),
                 "RightLowerLeg": (None, vmc_osc_q([1, 0, 0], 50)),
                 "Spine": (None, vmc_osc_q(rng.normal(size=3), 5))}
        P, _ = vmc.vmc_to_kinect(vmc.VmcPose(np.array([0.1 * t, 0, 0]), vmc_osc_q([0, 1, 0], 20), bones),
                                 vmc.DEFAULT_REST, vmc.parse_origin(ORIGIN))
        out.append(P.astype(np.float32))
    return out


def vmc_osc_q(axis, deg) -> np.ndarray:
    from bodycast.rotations import axis_angle_to_mat, mat_to_quat
    a = np.asarray(axis, float)
    return mat_to_quat(axis_angle_to_mat(a / np.linalg.norm(a), np.radians(deg)))


def _body(P: np.ndarray, tracking_id: int = 7) -> dict:
    return {"tracking_id": tracking_id, "body_number": 2, "position_m": P,
            "orientation_xyzw": np.zeros((25, 4), np.float32), "tracking_state": np.full(25, 2, np.uint8),
            "has_orientation": False}


@pytest.fixture(scope="module")
def ends():
    """(app UDP socket, receiver's UDP port, sender process, receiver process)."""
    app = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    app.bind(("127.0.0.1", 0))
    app.settimeout(0.05)
    rx_port = _free_udp_port()
    # measured bone positions out, the performer's bone positions in: every VRM joint exact
    tx = h.start(["vmc", "--send", f"127.0.0.1:{app.getsockname()[1]}", "--skeleton", "default",
                  "--bone-positions", "measured", "--origin-m", ORIGIN], OFFSET)
    rx = h.start(["vmc", "--receive", str(rx_port), "--skeleton", "performer", "--origin-m", ORIGIN], RX_OFFSET)
    try:
        h.wait_healthy("vmc", OFFSET, timeout_s=60)
        h.wait_healthy("vmc", RX_OFFSET, timeout_s=60)
        yield app, rx_port, tx, rx
    finally:
        for p in (tx, rx):
            p.terminate()
        for p in (tx, rx):
            out, err = p.communicate(timeout=20)
            assert p.returncode == 0, err[-2000:]
        app.close()


def test_skeleton_frames_go_out_as_vmc_and_come_back_in_as_bodies(ends):
    app, rx_port, tx, rx = ends
    streamer = Bus("test-streamer", net=registry.Network(port_offset=OFFSET))
    camera = Bus("test-viewer", net=registry.Network(port_offset=RX_OFFSET))
    try:
        skel = streamer.publisher("net.skeleton", two_paths=True)
        camera.subscribe("sensor.bodies")
        h.wait_subscribers(streamer, skel, 2, timeout_s=30)  # the sender on both paths
        enc, dec = skelcodec.Encoder(10), skelcodec.Decoder()
        poses, sent, got, bundles = _poses(60), [], [], 0
        time.sleep(0.5)  # the test's own sensor.bodies subscription settles
        for k, P in enumerate(poses):
            payload = enc.encode(_body(P), 1_000_000 + k * 33_333_000)
            sent.append(dec.decode(payload)["position_m"].astype(np.float64))  # what any receiver decodes
            skel.publish({"payload": payload}, seq=k + 1)
            if k == 20:  # a damaged frame: counted by the sender, the stream goes on
                skel.publish({"payload": payload[:5]}, seq=1000)
            end = time.monotonic() + 5
            while time.monotonic() < end:
                streamer.poll(1)
                try:
                    d = app.recv(65536)
                except socket.timeout:
                    continue
                r = vmc_osc.Reader(lambda *a: pytest.fail(f"the sender sent a bad bundle: {a}"))
                r.feed(d)
                if r.bones:
                    break
            else:
                pytest.fail(f"no VMC bundle for frame {k}")
            bundles += 1
            # one bundle per frame: every bone, the root, OK and T
            assert set(r.bones) == set(vmc.BONES) and r.frame_ended
            want = vmc.kinect_to_vmc(sent[-1], vmc.DEFAULT_REST, vmc.parse_origin(ORIGIN), positions="measured")
            for b in vmc.BONES:
                assert rotation_error_deg(r.bones[b][1], want.bones[b][1]) < 0.01, b
                np.testing.assert_allclose(r.bones[b][0], want.bones[b][0], atol=1e-6)
            app.sendto(d, ("127.0.0.1", rx_port))  # the app hands the frame to bodycast's VMC input
            if k % 10 == 5:
                app.sendto(b"\x00garbage", ("127.0.0.1", rx_port))
            for m in camera.poll(200):
                got += [(m.header["seq"], b["position_m"]) for b in m["bodies"]]
        end = time.monotonic() + 5
        while len(got) < 50 and time.monotonic() < end:
            got += [(m.header["seq"], b["position_m"]) for m in camera.poll(100) for b in m["bodies"]]
        assert bundles == 60
        assert len(got) >= 50, len(got)  # a few may precede the subscription
        # Kinect -> VMC -> Kinect through both processes: the joints any receiver decodes come back
        # within float32 precision where they are VRM joints; Head, hands, thumbs ride on their
        # bone at rest lengths: the original pose (made on the rest skeleton) within the skeleton
        # codec's error turned down the chain
        dec_poses, orig = np.array(sent), np.array(poses, np.float64)
        vrm = sorted(set(vmc.AT_JOINT.values()))
        worst = 0.0
        for _, P in got:
            k = int(np.argmin(np.abs(dec_poses - P)[:, vrm].max(axis=(1, 2))))
            assert np.abs(dec_poses[k] - P)[vrm].max() < 1e-4
            worst = max(worst, float(np.linalg.norm(orig[k] - P, axis=1).max()))
        assert worst < 0.01, worst
        tx_health, rx_health = _health(OFFSET), _health(RX_OFFSET)
        assert tx_health["vmc_frames_sent"] >= 60
        assert sum(tx_health["drops"]["net.skeleton"].values()) >= 1
        assert rx_health["drops"]["vmc.in"]["bad_packet"] >= 5
        assert rx_health["bodies_published"] >= 50
        assert tx.poll() is None and rx.poll() is None
    finally:
        streamer.close()
        camera.close()


def test_a_performer_that_sends_bones_without_time_is_published_at_the_rate(ends):
    _, rx_port, _, rx = ends
    camera = Bus("test-viewer2", net=registry.Network(port_offset=RX_OFFSET))
    perf = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        camera.subscribe("sensor.bodies")
        time.sleep(0.5)
        pose = vmc.kinect_to_vmc(vmc.DEFAULT_REST.joints_m + [0, -0.1, 2.4], origin_m=vmc.parse_origin(ORIGIN))
        pose.bones["LeftUpperArm"] = (pose.bones["LeftUpperArm"][0], vmc_osc_q([0, 0, 1], 90))
        want, _ = vmc.vmc_to_kinect(pose, origin_m=vmc.parse_origin(ORIGIN))
        from pythonosc.osc_message_builder import OscMessageBuilder
        found = None
        end = time.monotonic() + 10
        while found is None and time.monotonic() < end:
            for name, (p, q) in [("root", (pose.root_position, pose.root_rotation)), *pose.bones.items()]:
                b = OscMessageBuilder("/VMC/Ext/Root/Pos" if name == "root" else "/VMC/Ext/Bone/Pos")
                b.add_arg(name)
                for v in (*p, *q):
                    b.add_arg(float(v), "f")
                perf.sendto(b.build().dgram, ("127.0.0.1", rx_port))  # one message a datagram, no /VMC/Ext/T
            for m in camera.poll(100):
                for body in m["bodies"]:
                    if np.abs(body["position_m"] - want).max() < 1e-4:
                        found = body
        assert found is not None, "no body with the performer's pose"
        assert found["has_orientation"] is True and found["tracking_state"].min() == 2
        # Kinect convention: the upper arm's frame at the elbow, +Y along the arm (down); leaves zero
        from bodycast.rotations import quat_to_mat
        from bodycast.skeleton import INDEX
        y = quat_to_mat(found["orientation_xyzw"][INDEX["ElbowLeft"]])[:, 1]
        np.testing.assert_allclose(y, [0, -1, 0], atol=1e-5)
        assert not found["orientation_xyzw"][INDEX["HandTipLeft"]].any()
        assert rx.poll() is None
    finally:
        perf.close()
        camera.close()


def test_local_input_follows_one_body_and_says_when_none_is_tracked():
    """--input local on a real bus: sensor.bodies in, one datagram per frame out, for the first
    body seen while it stays; an empty frame gives OK with tracking 0."""
    off = OFFSET + 300
    pub_bus = Bus("test-sensor", net=registry.Network(port_offset=off))
    sub_bus = Bus("test-vmc", net=registry.Network(port_offset=off))
    drops = []
    sender = Sender(lambda *a: drops.append(a), vmc.parse_origin(ORIGIN))
    try:
        pub = pub_bus.publisher("sensor.bodies")
        sub_bus.subscribe("sensor.bodies")
        h.wait_subscribers(pub_bus, pub, timeout_s=10)
        P = _poses(2)
        frames = [[_body(P[0], 7), _body(P[1], 9)], [_body(P[1], 9), _body(P[0], 7)], [], [_body(P[1], 9)]]
        out = []
        for k, bodies in enumerate(frames):
            pub.publish({"bodies": bodies}, seq=k + 1)
            m = sub_bus.recv("sensor.bodies", 5)
            assert m is not None
            out.append(sender.on_message(m, time.monotonic()))
        r0, r1, r2 = (vmc_osc.Reader(lambda *a: pytest.fail(str(a))) for _ in range(3))
        r0.feed(out[0])
        r1.feed(out[1])
        want = vmc.kinect_to_vmc(P[0], origin_m=vmc.parse_origin(ORIGIN))
        for r in (r0, r1):  # body 7 both times, wherever it is in the list
            assert rotation_error_deg(r.bones["LeftUpperArm"][1], want.bones["LeftUpperArm"][1]) < 0.01
        r2.feed(out[2])
        assert not r2.bones and r2.frame_ended  # nobody: OK (tracking 0) and T only
        r3 = vmc_osc.Reader(lambda *a: pytest.fail(str(a)))
        r3.feed(out[3])  # body 7 left: body 9 is followed now
        want = vmc.kinect_to_vmc(P[1], origin_m=vmc.parse_origin(ORIGIN))
        assert rotation_error_deg(r3.bones["LeftUpperArm"][1], want.bones["LeftUpperArm"][1]) < 0.01
        assert drops == []
        flat = _body(np.zeros((25, 3), np.float32), 9)  # every joint on one point: no bone frames
        far = _body(P[0] + np.float32(5000), 9)  # 5 km away: a broken source
        res = []
        for k, bodies in enumerate([[flat], [far]]):
            pub.publish({"bodies": bodies}, seq=10 + k)
            res.append(sender.on_message(sub_bus.recv("sensor.bodies", 5), time.monotonic()))
        assert res[0] is None  # nothing to send for that frame
        r4 = vmc_osc.Reader(lambda *a: pytest.fail(str(a)))
        r4.feed(res[1])  # the far body refused: no body tracked, OK with tracking 0
        assert not r4.bones and r4.frame_ended
        assert [d[:2] for d in drops] == [("vmc.out", "bad_joints"), ("sensor.bodies", "bad_joints")]
    finally:
        pub_bus.close()
        sub_bus.close()


def test_bad_settings_get_one_line_and_exit_2():
    for args in (["vmc"], ["vmc", "--send", "nohost"], ["vmc", "--receive", "99999"],
                 ["vmc", "--send", "127.0.0.1:39539", "--receive", "39539"],
                 ["vmc", "--receive", "39539", "--origin-m", "1,2"]):
        r = h.run(args, OFFSET + 450)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, (args, r.stderr)
    sensor = Bus("test-sensor", net=registry.Network(port_offset=OFFSET + 450))
    try:  # a sensor with bodies already publishes them: the VMC input says so
        sensor.publisher("sensor.bodies")
        r = h.run(["vmc", "--receive", str(_free_udp_port())], OFFSET + 450)
        assert r.returncode == 2 and "sensor.bodies is already published" in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    finally:
        sensor.close()


def test_the_rest_skeleton_takes_the_body_models_bone_lengths():
    """net.scan (decoded as every receiver does) on the send side and scan.body on the receive
    side give the rest skeleton the model's bone lengths; a damaged net.scan is counted."""
    from bodycast import scancodec
    from bodycast.demo_person import scan_like
    from services.vmc.receive import Receiver

    model = scan_like(scan_id=4, texture_px=256)
    name, payload = scancodec.encode(model)
    off = OFFSET + 600
    pub_bus = Bus("test-streamer", net=registry.Network(port_offset=off))
    sub_bus = Bus("test-vmc", net=registry.Network(port_offset=off))
    drops = []
    sender = Sender(lambda *a: drops.append(a), vmc.parse_origin(ORIGIN))
    receiver = Receiver(lambda *a: drops.append(a), vmc.parse_origin(ORIGIN))
    try:
        scan, body = pub_bus.publisher("net.scan"), pub_bus.publisher("scan.body")
        sub_bus.subscribe("net.scan")
        sub_bus.subscribe("scan.body")
        h.wait_subscribers(pub_bus, scan, timeout_s=10)
        h.wait_subscribers(pub_bus, body, timeout_s=10)
        scan.publish({"scan_id": 5, "codec": name, "payload": payload[:100], "raw_bytes": 10}, seq=5)
        assert sender.on_message(sub_bus.recv("net.scan", 5), 0.0) is None
        assert drops and drops[0][0] == "net.scan" and sender.rest_from == "default"
        scan.publish({"scan_id": 4, "codec": name, "payload": payload, "raw_bytes": 10}, seq=4)
        assert sender.on_message(sub_bus.recv("net.scan", 5), 0.0) is None
        body.publish(model.to_msg(), seq=4)
        receiver.on_model(sub_bus.recv("scan.body", 10))
        assert sender.rest_from == receiver.rest_from == "scan 4" and len(drops) == 1
        want = vmc.rest_from_joints(model.joints_m)
        for rest in (sender.rest, receiver.rest):
            np.testing.assert_allclose(rest.joints_m, want.joints_m, atol=1e-3)  # the scan's 1 mm joints
        assert abs(want.hip_height_m - vmc.DEFAULT_REST.hip_height_m) > 0.005  # not the default body
    finally:
        pub_bus.close()
        sub_bus.close()
