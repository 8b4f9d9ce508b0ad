"""Foxglove: the converter's MCAP read back with the mcap library and Foxglove's protobuf schemas,
and ``bodycast tap --foxglove PORT`` served to a real WebSocket client (foxglove.websocket.v1).

Foxglove's app cannot run here; what it would read is checked instead: every channel carries a
Foxglove schema (protobuf ``foxglove.*``; the per-topic JSON channels a JSON Schema), message
counts match the input, images decode to their size, skeletons have 25 joints coloured by
tracking state, meshes have the model's vertices, frames chain up to ``world``.
"""
from __future__ import annotations

import base64
import json
import os
import signal
import socket
import struct
import threading
import time
from collections import Counter

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader
from websockets.sync.client import connect

import helpers_bus as h
import helpers_taps as ht
from bodycast import camera, convert, demo_person, registry, scancodec
from bodycast.bus import Bus

OFFSET = h.port_offset()


@pytest.fixture(scope="module")
def converted(tmp_path_factory):
    d = tmp_path_factory.mktemp("fox")
    counts = ht.write_recording(str(d / "in.mcap"))
    convert.convert(str(d / "in.mcap"), "foxglove", str(d / "out.mcap"), mesh_hz=0)
    msgs: dict[str, list] = {}
    with open(d / "out.mcap", "rb") as f:
        r = make_reader(f)
        summ = r.get_summary()
        for sch, ch, m in r.iter_messages():
            if sch.encoding == "protobuf":
                msg = ht.proto_decoder(sch.name, sch.data).FromString(m.data)
            else:
                msg = json.loads(m.data)
            msgs.setdefault(ch.topic, []).append(msg)
    return counts, summ, msgs


def test_every_channel_has_a_foxglove_schema(converted):
    _, summ, _ = converted
    for c in summ.channels.values():
        s = summ.schemas[c.schema_id]
        if c.topic.startswith("/meta/"):
            assert (c.message_encoding, s.encoding, s.name) == ("json", "jsonschema", "bodycast.Meta")
            assert json.loads(s.data)["type"] == "object"
        else:
            assert c.message_encoding == "protobuf" and s.encoding == "protobuf" and s.name.startswith("foxglove."), c.topic


def test_message_counts_match_the_input(converted):
    counts, _, msgs = converted
    for topic, n in counts.items():
        assert len(msgs[f"/meta/{topic}"]) == n  # one header + counters message per input message
        assert msgs[f"/meta/{topic}"][-1]["counters"]["messages"] == n
    assert len(msgs["/sensor/depth"]) == len(msgs["/sensor/depth/calibration"]) == counts["sensor.depth"]
    assert len(msgs["/sensor/body_index"]) == counts["sensor.body_index"]
    assert len(msgs["/sensor/color"]) + len(msgs["/sensor/color/raw"]) == counts["sensor.color"]
    assert len(msgs["/sensor/bodies"]) == counts["sensor.bodies"]
    assert len(msgs["/net/skeleton"]) == counts["net.skeleton"]  # the first frame is a keyframe: all decode
    assert len(msgs["/scan/view"]) == counts["scan.view"]
    assert len(msgs["/scan/body"]) == len(msgs["/net/scan"]) == 1


def test_images_decode_to_their_size(converted):
    _, _, msgs = converted
    d = msgs["/sensor/depth"][0]
    assert (d.width, d.height, d.encoding, d.step, len(d.data)) == (512, 424, "16UC1", 1024, 512 * 424 * 2)
    assert np.frombuffer(d.data, "<u2").min() >= 500 and d.frame_id == "kinect_depth_optical"
    bi = msgs["/sensor/body_index"][0]
    assert (bi.width, bi.height, bi.encoding, len(bi.data)) == (512, 424, "mono8", 512 * 424)
    jpg = msgs["/sensor/color"][0]
    assert jpg.format == "jpeg" and cv2.imdecode(np.frombuffer(jpg.data, np.uint8), cv2.IMREAD_COLOR).shape == (1080, 1920, 3)
    raw = msgs["/sensor/color/raw"][0]
    assert (raw.width, raw.height, raw.encoding, len(raw.data)) == (960, 540, "bgr8", 960 * 540 * 3)
    assert jpg.timestamp.seconds * 10**9 + jpg.timestamp.nanos == ht.T0_NS + 33_333_333


def test_calibration_and_frames(converted):
    _, _, msgs = converted
    k = camera.kinect2()
    c = msgs["/sensor/depth/calibration"][0]
    assert (c.width, c.height, c.frame_id) == (512, 424, "kinect_depth_optical")
    assert list(c.K) == pytest.approx([k.depth.fx_px, 0, k.depth.cx_px, 0, k.depth.fy_px, k.depth.cy_px, 0, 0, 1])
    cc = msgs["/sensor/color/calibration"][-1]
    assert (cc.width, cc.height, cc.frame_id) == (1920, 1080, "kinect_color_optical")
    tf = {(t.parent_frame_id, t.child_frame_id): t for t in msgs["/tf"][0].transforms}
    assert set(tf) == {("world", "kinect"), ("kinect", "kinect_depth_optical"), ("kinect", "kinect_color"),
                       ("kinect_color", "kinect_color_optical")}
    # the colour camera sits at -t in depth space (p_color = R p_depth + t, R = I)
    t = tf[("kinect", "kinect_color")].translation
    assert (t.x, t.y, t.z) == pytest.approx(tuple(-np.asarray(k.t_m)))
    q = tf[("kinect", "kinect_depth_optical")].rotation  # optical = (X, -Y, Z): half turn about X
    assert (q.x, q.y, q.z, q.w) == (1, 0, 0, 0)


def test_skeletons_have_25_joints_tracked_and_inferred_apart(converted):
    _, _, msgs = converted
    for ch in ("/sensor/bodies", "/net/skeleton"):
        e = msgs[ch][0].entities[0]
        assert e.frame_id == "kinect" and e.id == "body-0"
        assert len(e.spheres) == 25  # 22 tracked + 3 inferred, all drawn
        colours = Counter((round(s.color.r, 2), round(s.color.g, 2)) for s in e.spheres)
        assert sorted(colours.values()) == [3, 22]
        assert len(e.lines[0].points) == 2 * 24  # every bone, as a line list
    d = msgs["/sensor/bodies"][0].deletions  # a sensor.bodies message holds every body: it replaces them all
    assert len(d) == 1 and d[0].type == 1


def test_meshes_and_the_animated_body(converted):
    _, _, msgs = converted
    model = demo_person.body_model()
    net = scancodec.decode(*scancodec.encode(model), scan_id=model.scan_id)
    tri = msgs["/scan/body"][0].entities[0].triangles[0]
    assert len(tri.points) == len(model.vertices_m) and len(tri.indices) == 3 * len(model.faces)
    assert len(tri.colors) == len(tri.points)  # coloured from the texture
    assert np.mean([c.r for c in tri.colors]) > 0.2
    anim = msgs["/body/animated"][-1].entities[0].triangles[0]  # posed by the net.skeleton stream, the net.scan model
    V = np.array([[p.x, p.y, p.z] for p in anim.points])
    assert V.shape == net.vertices_m.shape
    # the recording's skeleton is the bind skeleton plus 1 cm noise: the posed body stays near the bind pose
    assert np.median(np.linalg.norm(V - net.vertices_m, axis=1)) < 0.05
    view = msgs["/scan/view"][0].entities[0].triangles[0]
    assert len(view.indices) % 3 == 0 and len(view.points) == 800


# ---------------------------------------------------------------- the live tap


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Sender(threading.Thread):
    """sensor.calibration (latched), sensor.depth and sensor.bodies at 30 Hz from this process."""

    def __init__(self):
        super().__init__(daemon=True)
        self.stop = threading.Event()
        self.ready = threading.Event()
        self.sent = 0
        self.slowest_s = 0.0
        self.paused_send = threading.Event()

    def run(self):
        bus = Bus("sensor")
        pubs = {t: bus.publisher(t, endpoint=f"tcp://127.0.0.1:{registry.load().topic(t).port + OFFSET}")
                for t in ("sensor.calibration", "sensor.depth", "sensor.bodies")}
        rng = np.random.default_rng(1)
        pubs["sensor.calibration"].publish(camera.kinect2().to_msg(), seq=0)
        self.ready.set()
        t0 = time.monotonic()
        i = 0
        try:
            while not self.stop.is_set():
                h.sleep_until(t0 + i / 30, bus)
                s = time.monotonic()
                pubs["sensor.depth"].publish(h.sample("depth_image", rng), seq=i)
                pubs["sensor.bodies"].publish({"bodies": [ht._tracked_body(rng)]}, seq=i)
                self.slowest_s = max(self.slowest_s, time.monotonic() - s)
                self.sent += 1
                i += 1
        finally:
            bus.close()


def recv_json(ws, op: str, timeout: float = 20.0) -> list[dict]:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = ws.recv(timeout=max(0.1, end - time.monotonic()))
        if isinstance(m, str) and json.loads(m).get("op") == op:
            return [json.loads(m)]
    raise TimeoutError(op)


@pytest.fixture(scope="module")
def live():
    port = free_port()
    sender = Sender()
    sender.start()
    sender.ready.wait(10)
    proc = h.start(["tap", "--foxglove", str(port), "--topics", "sensor.calibration", "sensor.depth", "sensor.bodies"],
                   OFFSET)
    yield proc, port, sender
    sender.stop.set()
    sender.join(10)
    if proc.poll() is None:
        proc.kill()
    proc.communicate(timeout=10)


def channels_until(ws, want: set, timeout: float = 20.0) -> dict:
    """topic -> channel of every advertised channel, until all of ``want`` were advertised."""
    chans: dict = {}
    end = time.monotonic() + timeout
    while not want <= set(chans):
        assert time.monotonic() < end, f"advertised {sorted(chans)}"
        m = ws.recv(timeout=max(0.1, end - time.monotonic()))
        if isinstance(m, str) and (d := json.loads(m)).get("op") == "advertise":
            chans.update({c["topic"]: c for c in d["channels"]})
    return chans


def test_a_websocket_client_subscribes_and_gets_foxglove_messages(live):
    proc, port, sender = live
    end = time.monotonic() + 20
    while True:  # the server is up when it accepts the connection
        try:
            ws = connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"], open_timeout=2)
            break
        except OSError:
            assert time.monotonic() < end and proc.poll() is None, proc.stderr.read() if proc.poll() is not None else ""
            time.sleep(0.2)
    with ws:
        assert ws.subprotocol == "foxglove.sdk.v1"  # foxglove-sdk 0.30 speaks the protocol under this name
        info = recv_json(ws, "serverInfo")[0]
        assert info["name"] == "bodycast"
        chans = channels_until(ws, {"/sensor/depth", "/sensor/bodies", "/tf"})
        subs = {1: chans["/sensor/depth"], 2: chans["/sensor/bodies"], 3: chans["/tf"]}
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": k, "channelId": c["id"]} for k, c in subs.items()]}))
        got: dict[int, object] = {}
        end = time.monotonic() + 60  # generous: a loaded CI machine; nothing here measures time
        while len(got) < 3:
            assert time.monotonic() < end, f"got {sorted(got)}"
            m = ws.recv(timeout=5)
            if isinstance(m, bytes) and m[0] == 0x01:  # message data: opcode, subscription id, log time, payload
                sid, _log_time = struct.unpack_from("<IQ", m, 1)
                if sid in got:
                    continue
                c = subs[sid]
                assert c["encoding"] == "protobuf" and c["schemaEncoding"] == "protobuf"
                got[sid] = ht.proto_decoder(c["schemaName"], base64.b64decode(c["schema"])).FromString(m[13:])
                # one message per subscription is all this test reads: stop the 13 MB/s of depth images
                # from crowding the small skeleton messages out of a slow client's queue
                ws.send(json.dumps({"op": "unsubscribe", "subscriptionIds": [sid]}))
        assert (got[1].width, got[1].height, got[1].encoding, len(got[1].data)) == (512, 424, "16UC1", 512 * 424 * 2)
        assert len(got[2].entities[0].spheres) == 25
        assert {t.child_frame_id for t in got[3].transforms} >= {"kinect", "kinect_depth_optical"}
        assert subs[1]["schemaName"] == "foxglove.RawImage" and subs[2]["schemaName"] == "foxglove.SceneUpdate"
    p = h.run(["health", "tap", "--json"], OFFSET)
    assert p.returncode == 0, p.stdout + p.stderr
    st = json.loads(p.stdout)
    assert st["foxglove"]["channels"]["/sensor/depth"] > 0 and "skipped" in st["foxglove"]
    assert st["subscribed"]["sensor.depth"]["messages"] > 0 and "superseded" in st


def test_a_stalled_then_killed_tap_leaves_the_publishers_alone(live):
    """The tap stops reading (SIGSTOP), then dies (SIGKILL): the sender keeps its 30 Hz, never blocks."""
    proc, port, sender = live
    n0 = sender.sent
    os.kill(proc.pid, signal.SIGSTOP)
    time.sleep(2.0)
    n1 = sender.sent
    proc.kill()
    proc.wait(10)
    time.sleep(1.0)
    n2 = sender.sent
    # ~60 and ~30 frames at 30 Hz (it catches up on its own schedule); a sender blocked by the
    # stalled tap would send none, so half is the slack a busy machine needs
    assert n1 - n0 >= 30 and n2 - n1 >= 15, (n1 - n0, n2 - n1)
    # a publish that waited for the tap would wait for good; 1 s covers a busy machine's scheduling
    assert sender.slowest_s < 1.0 and sender.is_alive(), sender.slowest_s


def test_the_committed_layout_names_channels_the_mapping_makes(converted):
    _, summ, _ = converted
    made = {c.topic for c in summ.channels.values()} | {"/sensor/truth", "/scan/capture/front", "/scan/capture/back"}
    layout = json.loads((h.ROOT / "docs" / "foxglove-layout.json").read_text())
    named = set()
    for cfg in layout["configById"].values():
        named |= set(cfg.get("topics", {}))
        named |= {v for k, v in cfg.get("imageMode", {}).items() if k.endswith("Topic")}
        named |= {cfg["topicPath"]} if "topicPath" in cfg else set()
    assert named and named <= made, sorted(named - made)


def test_tap_refusals_are_one_line_and_exit_2():
    p = h.run(["tap"], OFFSET)
    assert p.returncode == 2 and "--foxglove PORT" in p.stderr and len(p.stderr.strip().splitlines()) == 1
    with socket.socket() as s:  # the Foxglove port is taken
        s.bind(("127.0.0.1", 0))
        s.listen()
        p = h.run(["tap", "--foxglove", str(s.getsockname()[1]), "--topics", "sensor.bodies"], OFFSET + 50)
    assert p.returncode == 2 and "Foxglove server" in p.stderr and "Traceback" not in p.stderr, p.stderr
