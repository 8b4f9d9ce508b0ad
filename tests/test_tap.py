"""``bodycast tap --prometheus PORT``: scrape /metrics over HTTP; counters match what was sent; the
tap only watches (the producer sees a watcher, not a consumer) unless ``--demand`` names the topic."""
from __future__ import annotations

import json
import time

import msgpack
import pytest

import helpers_bus as h
from helpers_metrics import scrape, start_tap, stop, val
from bodycast import registry
from bodycast.bus import Bus

OFFSET = h.port_offset()
OFFSET_2 = next(o for o in iter(h.port_offset, None) if o != OFFSET)  # taps beside the module's one


@pytest.fixture(scope="module")
def tap():
    proc, port = start_tap(["--topics", "net.skeleton", "sensor.bodies"], OFFSET)
    yield proc, port
    stop(proc)


def test_counters_match_what_was_sent(tap):
    proc, port = tap
    m0 = scrape(port)
    assert val(m0, "bodycast_topic_messages_total", topic="net.skeleton") == 0
    bus = Bus("streamer")
    ep = f"tcp://127.0.0.1:{registry.load().topic('net.skeleton').port + OFFSET}"
    pub = bus.publisher("net.skeleton", endpoint=ep)
    try:
        h.wait_subscribers(bus, pub)
        sent_bytes = 0
        t0 = time.monotonic()
        for i in range(100):
            h.sleep_until(t0 + i / 200, bus)
            if i == 50:
                pub.tseq += 3  # three messages "lost on the wire"
            sent_bytes += pub.publish(h.sample("net_skeleton"), seq=i, stamp_ns=time.time_ns() - 5_000_000)
        for _ in range(4):  # four messages that are not msgpack: counted, dropped
            pub.tseq += 1
            frames = [b"net.skeleton", msgpack.packb([pub.tseq, time.monotonic_ns(), time.time_ns()]), b"\xc1junk"]
            pub.sock.send_multipart(frames)
            sent_bytes += sum(len(f) for f in frames)
        end = time.monotonic() + 10
        while val(m := scrape(port), "bodycast_topic_messages_total", topic="net.skeleton") < 104:
            assert time.monotonic() < end, m
            time.sleep(0.1)
    finally:
        bus.close()
    assert val(m, "bodycast_topic_messages_total", topic="net.skeleton") == 104
    assert val(m, "bodycast_topic_bytes_total", topic="net.skeleton") == sent_bytes
    assert val(m, "bodycast_topic_sequence_gaps_total", topic="net.skeleton") == 3
    assert val(m, "bodycast_topic_dropped_total", topic="net.skeleton", reason="not_msgpack") == 4
    # latency from header stamps (5 ms old at publish), one observation per valid message
    assert val(m, "bodycast_topic_latency_seconds_count", topic="net.skeleton") == 100
    assert val(m, "bodycast_topic_latency_seconds_bucket", topic="net.skeleton", le="0.002") == 0
    total = val(m, "bodycast_topic_latency_seconds_sum", topic="net.skeleton")
    assert 0.005 <= total / 100 < 2.0  # the upper bound only says "not stuck": a busy machine's slack
    assert val(m, "bodycast_topic_transport_latency_seconds_count", topic="net.skeleton") == 100
    assert val(m, "bodycast_topic_transport_latency_seconds_sum", topic="net.skeleton") / 100 < 2.0
    assert val(m, "bodycast_topic_messages_total", topic="sensor.bodies") == 0  # untouched topic is present at 0


def test_tap_answers_health(tap):
    r = h.run(["health", "tap", "--json"], OFFSET)
    assert r.returncode == 0 and '"service": "tap"' in r.stdout


def _wait(bus, pred, what: str, timeout_s: float = 20.0) -> None:
    end = time.monotonic() + timeout_s
    while not pred():
        assert time.monotonic() < end, what
        bus.poll(20)


def test_the_tap_only_watches_unless_it_demands():
    """A tap subscribes to the empty prefix: the publisher (its XPUB's subscription messages,
    bodycast.latch) counts a watcher, no consumer, so an on-demand topic is not built for it, and
    the tap still counts every message that flows; ``--demand scan.view`` makes it a consumer."""
    bus = Bus("segmenter")
    ep = f"tcp://127.0.0.1:{registry.load().topic('scan.view').port + OFFSET_2}"
    pub = bus.publisher("scan.view", endpoint=ep)
    try:
        proc, port = start_tap(["--topics", "scan.view"], OFFSET_2)
        try:
            _wait(bus, lambda: pub.subscribers == 1, "the tap never subscribed")
            assert (pub.consumers, pub.watchers) == (0, 1)
            for i in range(5):  # one at a time: a burst of 16 MB-class views may meet the queue's bound
                pub.publish(h.sample("scan_view"), seq=i)
                end = time.monotonic() + 20
                while val(m := scrape(port), "bodycast_topic_messages_total", topic="scan.view") < i + 1:
                    assert time.monotonic() < end, m
                    bus.poll(50)
        finally:
            err = stop(proc)
        assert "scan.view only watched" in err
        _wait(bus, lambda: pub.subscribers == 0, "the tap's unsubscribe never came")
        assert (pub.consumers, pub.watchers) == (0, 0)

        proc, port = start_tap(["--topics", "sensor.bodies", "--demand", "scan.view"], OFFSET_2)
        try:
            _wait(bus, lambda: pub.subscribers == 1, "the demanding tap never subscribed")
            assert (pub.consumers, pub.watchers) == (1, 0)
            r = h.run(["health", "tap", "--json"], OFFSET_2)
            assert r.returncode == 0 and json.loads(r.stdout)["demand"] == ["scan.view"], r.stdout
        finally:
            stop(proc)
        _wait(bus, lambda: pub.subscribers == 0, "the demanding tap's unsubscribe never came")
        assert pub.consumers == 0
    finally:
        bus.close()
