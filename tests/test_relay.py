"""`bodycast relay` processes chained: upstream -> relay A -> relay B -> receivers. The latched scan
reaches late joiners from the relay cache; skeleton frames pass both relays once per path."""
from __future__ import annotations

import os
import time

import pytest

import helpers_bus as h
import helpers_streamer as hs
from bodycast import registry, scancodec, service, skelcodec
from bodycast.bus import Bus, receiver_hook
from bodycast.skeleton_file import load_recording
from bodycast.demo_person import scan_like
from services.streamer.stream import net_scan_fields

UP = h.port_offset()
A, B = UP + 150 * 7, UP + 150 * 13


def ep(topic: str, offset: int) -> str:
    return f"tcp://127.0.0.1:{registry.load().topic(topic).port + offset}"


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    d = tmp_path_factory.mktemp("relay")
    up = Bus("streamer")
    scan_pub = up.publisher("net.scan", endpoint=ep("net.scan", UP))
    skel_pub = up.publisher("net.skeleton", endpoint=ep("net.skeleton", UP), two_paths=True)
    model = scan_like(scan_id=5)
    scan_pub.publish(net_scan_fields(model.to_msg(), 1), seq=5)  # before any relay exists
    procs = []
    try:
        for name, off, upoff in (("a", A, UP), ("b", B, A)):
            log = d / f"relay-{name}.err"
            p = hs.spawn_service(["bodycast.cli", "relay"], {"BODYCAST_PORT_OFFSET": str(off),
                                                             "BODYCAST_RELAY_UPSTREAM_PORT_OFFSET": str(upoff)}, log)
            procs.append((p, log, off))
        for p, log, off in procs:
            os.environ["BODYCAST_PORT_OFFSET"] = str(off)
            hs.wait_healthy("relay", p, log)
        yield up, scan_pub, skel_pub, model, procs
    finally:
        os.environ.pop("BODYCAST_PORT_OFFSET", None)
        for p, _, _ in procs:
            hs.stop(p)
        up.close()


def _pump(buses, until, timeout_s):
    end = time.monotonic() + timeout_s
    got = {id(b): [] for b in buses}
    while time.monotonic() < end and not until(got):
        for b in buses:
            got[id(b)].extend(b.poll(5))
    return got


def test_late_joiner_at_the_end_of_the_chain_gets_the_scan(chain):
    up, scan_pub, _, model, _ = chain
    rx = Bus("viewer")
    try:
        # the relays are warm: wait until relay B holds the scan, then join and time it
        end = time.monotonic() + 10
        while time.monotonic() < end:
            up.poll(20)
            os.environ["BODYCAST_PORT_OFFSET"] = str(B)
            hb = service.health_check("relay", timeout_s=0.5)
            if hb and hb["topics"]["net.scan"]["cached"]:
                break
        t0 = time.monotonic()
        rx.subscribe("net.scan", endpoint=ep("net.scan", B))
        # the relay's cache answers the subscription (the streamer sends nothing new meanwhile); the
        # bound is a busy machine's slack, the figure is printed
        got = _pump([up, rx], lambda g: g[id(rx)], 10.0)[id(rx)]
        assert got, "relay B never re-sent its cached net.scan"
        print(f"late joiner at the end of the chain: net.scan after {(time.monotonic() - t0) * 1e3:.0f} ms")
        m = got[0]
        assert m["scan_id"] == 5
        assert len(scancodec.decode(m["codec"], m["payload"]).vertices_m) == len(model.vertices_m)
        # a new scan id replaces the old one through the chain, for members and newcomers
        scan_pub.publish(net_scan_fields(scan_like(scan_id=6).to_msg(), 1), seq=6)
        got = _pump([up, rx], lambda g: any(x["scan_id"] == 6 for x in g[id(rx)]), 10)[id(rx)]
        assert any(x["scan_id"] == 6 for x in got)
        rx2 = Bus("viewer")
        rx2.subscribe("net.scan", endpoint=ep("net.scan", B))
        got2 = _pump([up, rx2], lambda g: g[id(rx2)], 2.0)[id(rx2)]
        rx2.close()
        assert got2 and got2[0]["scan_id"] == 6
    finally:
        rx.close()


def test_skeleton_frames_pass_both_relays_once(chain):
    up, _, skel_pub, _, procs = chain
    frames = load_recording(hs.recording())[:120]
    enc = skelcodec.Encoder(10)
    rx = Bus("viewer", hook=receiver_hook())
    rx.subscribe("net.skeleton", endpoint=ep("net.skeleton", B), two_paths=True)
    dec = skelcodec.Decoder()
    decoded, seqs = [], []
    try:
        # rx is connected once relay B counts its subscriptions (both paths); before that, frames are lost
        end = time.monotonic() + 20
        while True:
            up.poll(20)
            os.environ["BODYCAST_PORT_OFFSET"] = str(B)
            hb = service.health_check("relay", timeout_s=2)
            if hb and hb["topics"]["net.skeleton"]["subscribers"] >= 2:
                break
            assert time.monotonic() < end, hb
        for i, (s, bodies) in enumerate(frames):
            skel_pub.publish({"payload": enc.encode(bodies[0], s)}, seq=i, stamp_ns=time.time_ns())
            for b in (up, rx):
                for m in b.poll(3):
                    if b is rx:
                        seqs.append(m.header["seq"])
                        d = dec.decode(m["payload"])
                        if d is not None:
                            decoded.append(d)
        _pump([up, rx], lambda g: False, 0.5)
        for m in rx.poll(50):
            seqs.append(m.header["seq"])
        assert len(seqs) == len(set(seqs)), "a frame was delivered twice"
        assert len(decoded) >= 100
        os.environ["BODYCAST_PORT_OFFSET"] = str(A)
        ha = service.health_check("relay")
        assert ha["topics"]["net.skeleton"]["forwarded"] >= 100
        assert ha["topics"]["net.skeleton"]["duplicates_dropped"] >= 100  # two paths in, one copy out
    finally:
        rx.close()
