"""The streamer as its own process on loopback: skeleton stream, latched scan for late joiners,
new scan ids, bad input counted, loopback-only binding without keys, TCP_NODELAY."""
from __future__ import annotations

import os
import socket
import time

import numpy as np
import pytest
import zmq

import helpers_bus as h
import helpers_streamer as hs
from bodycast import registry, scancodec, service, skelcodec, skelmetrics
from bodycast.bus import Bus, receiver_hook
from bodycast.skeleton_file import load_recording
from bodycast.demo_person import scan_like
from services.streamer.stream import SkeletonStream, net_scan_fields

OFFSET = h.port_offset()


@pytest.fixture(scope="module", autouse=True)
def port_offset():
    old = os.environ.get("BODYCAST_PORT_OFFSET")
    os.environ["BODYCAST_PORT_OFFSET"] = str(OFFSET)
    yield OFFSET
    if old is None:
        os.environ.pop("BODYCAST_PORT_OFFSET", None)
    else:
        os.environ["BODYCAST_PORT_OFFSET"] = old


@pytest.fixture(scope="module")
def streamer(tmp_path_factory, port_offset):
    log = tmp_path_factory.mktemp("streamer") / "streamer.err"
    p = hs.spawn_service(["bodycast.cli", "streamer"], {"BODYCAST_PORT_OFFSET": str(port_offset)}, log)
    hs.wait_healthy("streamer", p, log)
    yield p, log
    hs.stop(p)


@pytest.fixture(scope="module")
def upstream():
    """This process plays sensor and rigger."""
    bus = Bus("sensor-and-rigger")
    pubs = {"bodies": bus.publisher("sensor.bodies"), "scan": bus.publisher("scan.body")}
    yield bus, pubs
    bus.close()


@pytest.fixture(scope="module")
def model():
    return scan_like(scan_id=1)


@pytest.fixture(scope="module")
def frames():
    return load_recording(hs.recording())[:90]


def _receiver(name="viewer"):
    bus = Bus(name, hook=receiver_hook())
    return bus


def _pump(buses, until, timeout_s, on_msg=None):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and not until():
        for b in buses:
            for m in b.poll(5):
                if on_msg:
                    on_msg(b, m)
    return until()


def test_skeleton_frames_stream_through_the_process(streamer, upstream, frames):
    bus, pubs = upstream
    rx = _receiver()
    rx.subscribe("net.skeleton", two_paths=True)
    try:
        dec = skelcodec.Decoder()
        got = []

        def on(b, m):
            if b is rx:
                d = dec.decode(m["payload"])
                if d is not None:
                    got.append((m.header["stamp_ns"], d, len(m["payload"])))
        # wait for the subscriptions to be up (publish until the receiver sees something)
        stamp0 = 1_700_000_000_000_000_000
        end = time.monotonic() + 10
        while not got and time.monotonic() < end:
            pubs["bodies"].publish({"bodies": frames[0][1]}, seq=0, stamp_ns=stamp0)
            _pump([bus, rx], lambda: bool(got), 0.2, on)
        assert got, "no skeleton frame came through"
        got.clear()
        dec = skelcodec.Decoder()
        sent = {}
        for i, (s, bodies) in enumerate(frames):
            stamp = stamp0 + (i + 1) * 33_333_000
            sent[stamp // 1000 * 1000] = bodies[0]
            pubs["bodies"].publish({"bodies": bodies}, seq=i + 1, stamp_ns=stamp)
            _pump([bus, rx], lambda: False, 0.004, on)
        _pump([bus, rx], lambda: len(got) >= len(frames) - 30, 5, on)
        # the stream was joined mid-way: from the first keyframe on, every frame decodes
        assert len(got) >= len(frames) - 30
        stamps = [g[0] for g in got]
        assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)  # two paths, one copy each
        for stamp, d, n in got:
            pe, re = skelmetrics.max_errors(sent[d["stamp_ns"]], d)
            assert pe <= 2.0 and re <= 1.0
        assert np.mean([g[2] for g in got]) <= 100
        assert rx.stats["net.skeleton"].duplicates > 0  # the second path really delivers
    finally:
        rx.close()


def test_late_joiner_gets_the_latched_scan_and_new_ids_replace_old(streamer, upstream, model):
    bus, pubs = upstream
    early = _receiver()
    early.subscribe("net.scan")
    got_early = []
    try:
        pubs["scan"].publish(model.to_msg(), seq=1)
        assert _pump([bus, early], lambda: bool(got_early), 10,
                     lambda b, m: b is early and got_early.append(m)), "streamer never published net.scan"
        assert got_early[0]["scan_id"] == 1 and got_early[0]["raw_bytes"] > len(got_early[0]["payload"])
        for joiner_round in (1, 2):
            late = _receiver()
            t0 = time.monotonic()
            late.subscribe("net.scan")
            got = []
            # the scan is published once: only the latched re-send on subscribe can bring it. The
            # bound is a busy machine's slack (the figure, tens of ms here, is printed)
            assert _pump([bus, late], lambda: bool(got), 10.0, lambda b, m: b is late and got.append(m))
            print(f"late joiner {joiner_round}: net.scan after {(time.monotonic() - t0) * 1e3:.0f} ms")
            m = got[0]
            assert m["scan_id"] == joiner_round
            dec = scancodec.decode(m["codec"], m["payload"], m["scan_id"])
            assert len(dec.vertices_m) == len(model.vertices_m) and dec.scan_id == joiner_round
            late.close()
            if joiner_round == 1:  # a new scan id replaces the old one for everybody
                m2 = scan_like(scan_id=2)
                got_early.clear()
                pubs["scan"].publish(m2.to_msg(), seq=2)
                assert _pump([bus, early], lambda: any(g["scan_id"] == 2 for g in got_early), 10,
                             lambda b, m: b is early and got_early.append(m))
    finally:
        early.close()


def test_bad_input_is_counted_and_the_stream_goes_on(streamer, upstream, frames):
    bus, pubs = upstream
    proc, log = streamer
    before = service.health_check("streamer")
    pubs["bodies"].sock.send_multipart([b"sensor.bodies", b"\xc1junk", b"junk"])  # bad transport
    far = dict(frames[0][1][0], position_m=np.full((25, 3), 1e6, np.float32))  # valid schema, out of range
    pubs["bodies"].publish({"bodies": [far]}, seq=99, stamp_ns=time.time_ns())
    rx = _receiver()
    rx.subscribe("net.skeleton", two_paths=True)
    got = []
    try:
        end = time.monotonic() + 8
        while time.monotonic() < end and not got:
            pubs["bodies"].publish({"bodies": frames[1][1]}, seq=100, stamp_ns=time.time_ns())
            _pump([bus, rx], lambda: bool(got), 0.1, lambda b, m: b is rx and got.append(m))
        assert got, "stream stopped after bad input"
        after = service.health_check("streamer")
        assert proc.poll() is None
        assert after["drops"]["sensor.bodies"]["bad_transport"] >= 1
        assert after["skeleton_encode_errors"] > (before or {}).get("skeleton_encode_errors", 0)
        assert "skeleton frame not encodable" in log.read_text()
    finally:
        rx.close()


def test_without_keys_it_binds_loopback_only_and_says_so(streamer):
    proc, log = streamer
    text = log.read_text()
    assert "bound to loopback only" in text
    ports = {registry.load().topic(t).port + OFFSET for t in ("net.scan", "net.skeleton")}
    ports.add(registry.load().topic("net.skeleton").alt_port + OFFSET)
    listening = {}
    for line in open("/proc/net/tcp").read().splitlines()[1:]:
        f = line.split()
        if f[3] == "0A":  # LISTEN
            ip_hex, port_hex = f[1].split(":")
            listening[int(port_hex, 16)] = socket.inet_ntoa(bytes.fromhex(ip_hex)[::-1])
    for p in ports:
        assert listening.get(p) == "127.0.0.1", (p, listening.get(p))


def test_libzmq_sets_tcp_nodelay_on_every_connection():
    """Nagle is off: find this process's TCP sockets of a PUB/SUB pair and read TCP_NODELAY."""
    ctx = zmq.Context()
    pub, sub = ctx.socket(zmq.XPUB), ctx.socket(zmq.SUB)
    port = pub.bind_to_random_port("tcp://127.0.0.1")
    sub.setsockopt(zmq.SUBSCRIBE, b"")
    sub.connect(f"tcp://127.0.0.1:{port}")
    pub.recv()  # the subscription: the connection is up
    found = []
    for fd in os.listdir("/proc/self/fd"):
        try:
            s = socket.socket(fileno=os.dup(int(fd)))
        except OSError:
            continue
        try:
            if s.family == socket.AF_INET and s.type == socket.SOCK_STREAM:
                try:
                    ends = {s.getsockname()[1], s.getpeername()[1]}
                except OSError:
                    continue
                if port in ends:
                    found.append(s.getsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY))
        finally:
            s.close()
    pub.close()
    sub.close()
    ctx.term()
    assert len(found) == 2 and all(found), found


def test_work_functions_without_sockets(model, frames):
    f = net_scan_fields(model.to_msg(), raw_bytes=123)
    assert f["scan_id"] == 1 and f["codec"] == "draco-jpeg/1" and f["raw_bytes"] == 123
    st = SkeletonStream(keyframe_interval=5)
    dec = skelcodec.Decoder()
    for s, b in frames[:10]:
        (p,) = st.payloads({"bodies": b}, s)
        assert dec.decode(p)["body_id"] == b[0]["body_number"]
    (gone,) = st.payloads({"bodies": []}, frames[10][0])  # the body left
    assert dec.decode(gone)["gone"]
    assert st.payloads({"bodies": []}, frames[11][0]) == []
    assert st.status()["skeleton_payloads"] == 11


def test_receiver_process_counts_corrupt_and_truncated_packets(tmp_path, frames):
    """A receiver process fed damaged net.skeleton / net.scan messages keeps going and counts
    each drop by reason (this process plays the streamer on a spare port offset)."""
    off = OFFSET + 150
    env = {"BODYCAST_PORT_OFFSET": str(off)}
    tx = Bus("streamer")
    skel = tx.publisher("net.skeleton", endpoint=f"tcp://127.0.0.1:{5632 + off}", two_paths=True)
    scan = tx.publisher("net.scan", endpoint=f"tcp://127.0.0.1:{5631 + off}")
    out = tmp_path / "recv.json"
    log = tmp_path / "recv.err"
    p = hs.spawn_service(["benchmarks.lib.probe", "receiver", "--duration-s", "4", "--out", str(out)], env, log)
    try:
        enc = skelcodec.Encoder(10)
        good = [enc.encode(b[0], s) for s, b in frames[:40]]
        # the receiver is up once it subscribes (both skeleton paths and the scan): a cold start on a
        # busy machine takes seconds, and what is sent before is lost (PUB/SUB)
        end = time.monotonic() + 30
        while skel.subscribers < 2 or scan.subscribers < 1:
            assert time.monotonic() < end and p.poll() is None, log.read_text()[-2000:]
            tx.poll(20)
        scan.publish({"scan_id": 3, "codec": "draco-jpeg/1", "payload": b"\x93not a scan", "raw_bytes": 10}, seq=3)
        for i, g in enumerate(good):
            bad = bytearray(g)
            bad[len(bad) // 2] ^= 0x10
            skel.publish({"payload": bytes(bad)}, seq=3 * i)  # corrupt (CRC)
            skel.publish({"payload": g[: len(g) // 3]}, seq=3 * i + 1)  # truncated
            skel.publish({"payload": g}, seq=3 * i + 2)
            skel.sock.send_multipart([b"net.skeleton", b"\x93\x01"])  # truncated envelope
            tx.poll(10)
        p.wait(timeout=20)
        import json
        rep = json.loads(out.read_text())
        assert p.returncode == 0
        assert rep["decoded"] >= 30
        drops = rep["drops"]
        assert drops["net.skeleton"]["bad_crc"] >= 1
        assert drops["net.skeleton"].get("truncated", 0) + drops["net.skeleton"]["bad_crc"] >= 40
        assert drops["net.skeleton"]["bad_frames"] >= 1
        assert drops["net.scan"]["not_msgpack"] + drops["net.scan"].get("bad_payload", 0) >= 1
    finally:
        hs.stop(p)
        tx.close()
