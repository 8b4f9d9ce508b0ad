"""The streamer process with CURVE keys: allow-listed receivers get the stream, unknown keys get
nothing and are logged, and traffic sniffed by a TCP proxy in the middle carries no plaintext."""
from __future__ import annotations

import os
import time

import pytest

import helpers_bus as h
import helpers_streamer as hs
from bodycast import curve, registry, skelcodec
from bodycast.bus import Bus
from bodycast.skeleton_file import load_recording

OFFSET = h.port_offset()


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    d = tmp_path_factory.mktemp("curve")
    for n in ("streamer", "viewer", "intruder"):
        curve.generate(d, n)
    (d / "allow").mkdir()
    (d / "allow" / "viewer.key").write_bytes((d / "viewer.key").read_bytes())
    old = os.environ.get("BODYCAST_PORT_OFFSET")
    os.environ["BODYCAST_PORT_OFFSET"] = str(OFFSET)
    log = d / "streamer.err"
    p = hs.spawn_service(["bodycast.cli", "streamer"], {
        "BODYCAST_PORT_OFFSET": str(OFFSET), "BODYCAST_BIND": "127.0.0.1",
        "BODYCAST_STREAMER_CURVE_SECRET": str(d / "streamer.key_secret"), "BODYCAST_STREAMER_CURVE_ALLOW": str(d / "allow")}, log)
    hs.wait_healthy("streamer", p, log)
    bus = Bus("sensor")
    pub = bus.publisher("sensor.bodies")
    yield d, log, bus, pub
    bus.close()
    hs.stop(p)
    if old is None:
        os.environ.pop("BODYCAST_PORT_OFFSET", None)
    else:
        os.environ["BODYCAST_PORT_OFFSET"] = old


def _client(d, name, server="streamer"):
    pub, sec = curve.load_pair(str(d / f"{name}.key_secret"))
    return Bus("viewer", hook=curve.client_hook(pub, sec, curve.load_public(str(d / f"{server}.key"))))


def _stream(bus, pub, receivers, frames, seconds):
    """Publish skeleton frames for a while; collect what each receiver bus gets."""
    got = {id(r): [] for r in receivers}
    end = time.monotonic() + seconds
    i = 0
    while time.monotonic() < end:
        _, bodies = frames[i % len(frames)]
        pub.publish({"bodies": bodies}, seq=i, stamp_ns=time.time_ns())
        i += 1
        t = time.monotonic() + 0.02
        while time.monotonic() < t:
            bus.poll(1)
            for r in receivers:
                got[id(r)].extend(r.poll(1))
    return [got[id(r)] for r in receivers]


def test_allowed_receiver_gets_encrypted_frames_unknown_key_gets_nothing(env):
    d, log, bus, pub = env
    frames = load_recording(hs.recording())[:60]
    port = registry.load().topic("net.skeleton").port + OFFSET
    proxy = hs.SniffProxy(port)
    good, bad = _client(d, "viewer"), _client(d, "intruder")
    plain = Bus("viewer")  # no keys at all
    try:
        good.subscribe("net.skeleton", endpoint=proxy.endpoint)
        bad.subscribe("net.skeleton")
        plain.subscribe("net.skeleton")
        g, b, p = _stream(bus, pub, [good, bad, plain], frames, 4.0)
        payloads = [m["payload"] for m in g]
        assert len(payloads) > 30
        dec = skelcodec.Decoder()
        assert sum(dec.decode(x) is not None for x in payloads) > 20
        assert b == [] and p == []
        text = log.read_text()
        assert "refused a receiver with an unknown CURVE key" in text
        assert curve.load_public(str(d / "intruder.key")).decode() in text
        # the sniffed bytes: lots of traffic, none of it readable
        assert len(proxy.down) > sum(map(len, payloads))
        for needle in (b"net.skeleton", b"net_skeleton", b"payload"):
            assert needle not in proxy.down
        for x in payloads[:20]:
            assert x[4:20] not in proxy.down  # codec bytes after the fixed header never appear
    finally:
        for r in (good, bad, plain):
            r.close()
        proxy.close()


def test_the_sniffer_does_see_plaintext_without_curve():
    """Control for the test above: the same proxy in front of a plaintext publisher."""
    ep = f"tcp://127.0.0.1:{5632 + OFFSET + 7}"
    tx, rx = Bus("streamer"), Bus("viewer")
    proxy = hs.SniffProxy(int(ep.rsplit(":", 1)[1]))
    try:
        pub = tx.publisher("net.skeleton", endpoint=ep)
        rx.subscribe("net.skeleton", endpoint=proxy.endpoint)
        payload = skelcodec.Encoder().encode(load_recording(hs.recording())[0][1][0], 0)
        got = []
        end = time.monotonic() + 4
        while not got and time.monotonic() < end:
            pub.publish({"payload": payload}, seq=1)
            tx.poll(5)
            got += rx.poll(20)
        assert got
        assert b"net.skeleton" in proxy.down and payload[4:20] in proxy.down
    finally:
        tx.close()
        rx.close()
        proxy.close()
