"""bodycast.bus over real ZeroMQ sockets on 127.0.0.1: latching, gaps, latest-only, size limits."""
from __future__ import annotations

import time

import msgpack
import pytest
import zmq

import helpers_bus as h
from bodycast.bus import Bus

BASE = 20000 + h.port_offset() % 20000


def ep(k: int) -> str:
    return f"tcp://127.0.0.1:{BASE + k}"


@pytest.fixture
def buses():
    made = []

    def make(name):
        b = Bus(name, ctx=zmq.Context.instance())
        made.append(b)
        return b
    yield make
    for b in made:
        b.close()


def pump(buses_, until, timeout_s=5.0, collect=None):
    """Poll every bus until ``until()`` is true; messages go into ``collect`` (list)."""
    end = time.monotonic() + timeout_s
    while not until():
        assert time.monotonic() < end, "timed out"
        for b in buses_:
            got = b.poll(5)
            if collect is not None:
                collect.extend(got)


def test_latched_late_joiner_gets_last_value_and_old_subscriber_sees_duplicate(buses):
    pb, sa, sb = buses("sensor"), buses("a"), buses("b")
    pub = pb.publisher("sensor.calibration", endpoint=ep(1))
    for seq in range(3):
        pub.publish(h.sample("calibration"), seq=seq)
    early = []
    sa.subscribe("sensor.calibration", endpoint=ep(1))
    pump([pb, sa], lambda: early, collect=early)
    assert [m.header["seq"] for m in early] == [2]  # only the last value, though it was sent before we joined
    late = []
    sb.subscribe("sensor.calibration", endpoint=ep(1))
    pump([pb, sb], lambda: late, collect=late)
    assert late[0].header["seq"] == 2 and late[0].fields["source"] == "synthetic"
    # the re-send for the late joiner also reached the early subscriber: skipped as a duplicate
    pump([pb, sa], lambda: sa.stats["sensor.calibration"].duplicates >= 1, collect=early)
    assert len(early) == 1 and sa.drops.total() == 0


def test_sequence_gaps_counted(buses):
    pb, sb = buses("streamer"), buses("viewer")
    pub = pb.publisher("net.skeleton", endpoint=ep(2))
    sub = sb.subscribe("net.skeleton", endpoint=ep(2))
    h.wait_subscribers(pb, pub)
    got = []
    pub.publish(h.sample("net_skeleton"), seq=0)
    pub.tseq += 5  # five messages "lost" on the wire
    pub.publish(h.sample("net_skeleton"), seq=6)
    pub.publish(h.sample("net_skeleton"), seq=7)
    pump([pb, sb], lambda: len(got) == 3, collect=got)
    assert sub.stats.gaps == 5
    assert [m.transport["seq"] for m in got] == [1, 7, 8]


def test_latest_only_keeps_only_the_newest(buses):
    pb, sb = buses("streamer"), buses("viewer")
    pub = pb.publisher("net.skeleton", endpoint=ep(3))
    sub = sb.subscribe("net.skeleton", endpoint=ep(3), latest_only=True)
    h.wait_subscribers(pb, pub)
    for seq in range(10):
        pub.publish(h.sample("net_skeleton"), seq=seq)
    time.sleep(0.2)  # let them all queue up at the subscriber
    seen = []
    end = time.monotonic() + 5
    while not seen or seen[-1] != 9:
        assert time.monotonic() < end
        got = sb.poll(20)
        assert len(got) <= 1
        seen += [m.header["seq"] for m in got]
    assert sub.stats.superseded >= 1
    assert len(seen) + sub.stats.superseded == 10
    assert seen == sorted(seen)


def test_too_large_dropped_with_reason_and_maxmsgsize_set(buses):
    pb, sb = buses("streamer"), buses("viewer")
    pub = pb.publisher("net.skeleton", endpoint=ep(4))
    sub = sb.subscribe("net.skeleton", endpoint=ep(4))
    limit = sub.topic.max_bytes
    assert sub.sock.getsockopt(zmq.MAXMSGSIZE) == limit == 8000
    h.wait_subscribers(pb, pub)
    # every frame under the per-frame limit, the message over it: counted as too_large
    body = h.encoded("net.skeleton")[0]
    meta = msgpack.packb([100, time.monotonic_ns(), time.time_ns()])
    pub.sock.send_multipart([b"net.skeleton", meta, body, b"x" * 5000, b"y" * 5000])
    pump([pb, sb], lambda: sb.drops.total() > 0)
    assert sb.drops.counts[("net.skeleton", "too_large")] == 1
    # one frame over ZMQ_MAXMSGSIZE: libzmq cuts that connection for good; the bus counts it and
    # reconnects, so later messages arrive again
    pub.sock.send_multipart([b"net.skeleton", meta, b"z" * (limit + 1)])
    pump([pb, sb], lambda: sb.drops.counts[("net.skeleton", "too_large")] == 2)
    got = []
    end = time.monotonic() + 5
    while not got:
        assert time.monotonic() < end
        pub.publish(h.sample("net_skeleton"), seq=1)
        for _ in range(4):
            pb.poll(5)
            got += sb.poll(5)
    assert got[0].header["seq"] == 1 and len(got[0].parts[0]) < limit


def test_publish_validates_and_subscriber_rejects_wrong_topic_frame(buses):
    from bodycast.schema import Invalid
    pb, sb = buses("streamer"), buses("viewer")
    pub = pb.publisher("net.skeleton", endpoint=ep(5))
    with pytest.raises(Invalid):
        pub.publish({"payload": 3}, seq=0)
    sb.subscribe("net.skeleton", endpoint=ep(5))
    h.wait_subscribers(pb, pub)
    meta = msgpack.packb([1, 0, 0])
    pub.sock.send_multipart([b"net.skeleton", meta])  # too few frames
    pub.sock.send_multipart([b"net.skeleton", b"\xc1", *h.encoded("net.skeleton")])  # bad transport frame
    pump([pb, sb], lambda: sb.drops.total() >= 2)
    assert sb.drops.by_reason()["net.skeleton"] == {"bad_frames": 1, "bad_transport": 1}


def test_publisher_restart_is_not_a_drop(buses):
    pb, sb = buses("streamer"), buses("viewer")
    pub = pb.publisher("net.skeleton", endpoint=ep(6))
    sub = sb.subscribe("net.skeleton", endpoint=ep(6))
    h.wait_subscribers(pb, pub)
    pub.close()
    del pb.pubs["net.skeleton"]
    end = time.monotonic() + 0.4  # longer than RECONNECT_GRACE_S: libzmq itself is reconnecting
    while time.monotonic() < end:
        sb.poll(10)
    pub2 = pb.publisher("net.skeleton", endpoint=ep(6))
    got = []
    end = time.monotonic() + 5
    while not got:
        assert time.monotonic() < end
        pub2.publish(h.sample("net_skeleton"), seq=3)
        for _ in range(4):
            pb.poll(5)
            got += sb.poll(5)
    assert sb.drops.total() == 0 and sub.lost_at == 0.0


def test_a_restarted_publisher_at_the_last_seen_tseq_is_delivered(buses):
    """The duplicate rule (bodycast.freshness): a message at the newest tseq seen but stamped later
    is a restart, not a repeat (the old rule dropped it: a publisher that sent one message,
    restarted and sent one again lost that message as a "duplicate")."""
    pb, sb = buses("streamer"), buses("viewer")
    pub = pb.publisher("net.skeleton", endpoint=ep(8))
    sub = sb.subscribe("net.skeleton", endpoint=ep(8))
    h.wait_subscribers(pb, pub)
    got = []
    pub.publish(h.sample("net_skeleton"), seq=0)
    pump([pb, sb], lambda: got, collect=got)
    pub.close()
    del pb.pubs["net.skeleton"]
    pub2 = h.publisher(pb, "net.skeleton", ep(8))
    end = time.monotonic() + 10
    while len(got) < 2:
        assert time.monotonic() < end, "the restarted publisher's message never came through"
        pub2.tseq = 0  # every try is the restarted publisher's first message: tseq 1 again
        pub2.publish(h.sample("net_skeleton"), seq=0)
        for _ in range(4):
            pb.poll(5)
            got += sb.poll(5)
    assert [m.transport["seq"] for m in got[:2]] == [1, 1] and sub.stats.duplicates == 0


def test_publisher_counts_its_subscribers_exactly(buses):
    """has_subscribers says whether anyone listens (the segmenter meshes scan.view only then): every
    subscribe and every unsubscribe, a closed connection's included, is counted."""
    pb, sa, sb = buses("segmenter"), buses("a"), buses("b")
    pub = pb.publisher("scan.view", endpoint=ep(7))
    assert not pub.has_subscribers and pub.subscribers == 0
    sa.subscribe("scan.view", endpoint=ep(7))
    sb.subscribe("scan.view", endpoint=ep(7))
    h.wait_subscribers(pb, pub, 2)
    sa.close()
    pump([pb], lambda: pub.subscribers == 1)
    assert pub.has_subscribers
    sb.close()
    pump([pb], lambda: not pub.has_subscribers)
    assert pub.subscribers == 0


def test_two_paths_deliver_each_message_once_and_count_the_late_copy(buses):
    """A topic with an alt_port on two paths: the publisher binds both endpoints, the subscriber
    connects both and keeps the first copy of every message; the second is a duplicate."""
    from bodycast import registry
    t = registry.load().topic("net.skeleton")
    pb, sa = buses("streamer"), buses("viewer")
    pub = pb.publisher("net.skeleton", endpoint=ep(20), two_paths=True)
    sub = sa.subscribe("net.skeleton", endpoint=ep(20), two_paths=True)
    assert pub.endpoints == sub.endpoints == [ep(20), ep(20 + t.alt_port - t.port)]
    h.wait_subscribers(pb, pub, 2)  # one subscription per path
    got = []
    for i in range(20):
        pub.publish({"payload": bytes([i]) * 70}, seq=i)
    pump([pb, sa], lambda: len(got) == 20 and sa.stats["net.skeleton"].duplicates == 20, collect=got)
    assert [m["payload"][0] for m in got] == list(range(20))
    assert sa.stats["net.skeleton"].gaps == 0 and sa.drops.total() == 0


def test_two_paths_need_an_alt_port(buses):
    with pytest.raises(ValueError, match="no alt_port"):
        buses("sensor").publisher("sensor.bodies", endpoint=ep(21), two_paths=True)
