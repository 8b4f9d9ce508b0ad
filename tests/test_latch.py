"""bodycast.latch: the repeat rule and the subscription bookkeeping of one XPUB socket (no sockets)."""
from __future__ import annotations

from bodycast.latch import Latch, is_repeat


class FakeSocket:
    def __init__(self, events=()):
        self.opts = {}
        self.events = list(events)

    def setsockopt(self, opt, value):
        self.opts[opt] = value

    def recv(self, flags=0):
        import zmq
        if not self.events:
            raise zmq.Again()
        return self.events.pop(0)


def test_repeat_rule():
    assert is_repeat(5, 100, 5, 100)  # a latched re-send: same tseq
    assert is_repeat(4, 90, 5, 100)  # the late copy over the slower path
    assert not is_repeat(6, 110, 5, 100)  # the next message
    assert not is_repeat(1, 200, 5, 100)  # a restarted publisher: counts from 1, stamps later
    assert not is_repeat(5, 200, 5, 100)  # ... even when it reaches the tseq seen last (bodycast.freshness)
    assert not is_repeat(0, 0, -1, 0)  # the first message


def test_latched_value_resent_to_each_new_subscriber_and_counts_exact():
    import zmq
    sock = FakeSocket()
    latch = Latch(sock, "net.scan", latched=True)
    assert sock.opts[zmq.XPUB_VERBOSE] == 1 and sock.opts[zmq.XPUB_VERBOSER] == 1
    assert latch.on_event(b"\x01net.scan") is None and latch.subscribers == 1  # nothing cached yet
    latch.keep(["frames"])
    assert latch.on_event(b"\x01net.scan") == ["frames"] and latch.resent == 1
    assert latch.on_event(b"\x01") == ["frames"]  # an empty prefix matches every topic
    assert latch.on_event(b"\x01other") is None and latch.subscribers == 3  # not this topic: not counted
    latch.on_event(b"\x00net.scan")
    latch.on_event(b"\x00")
    assert latch.subscribers == 1 and latch.has_subscribers
    latch.on_event(b"\x00net.scan")
    latch.on_event(b"\x00net.scan")  # never below zero
    assert latch.subscribers == 0 and not latch.has_subscribers


def test_unlatched_topic_keeps_nothing_and_service_forwards_subscribes():
    sock = FakeSocket([b"\x01net.skeleton", b"\x00net.skeleton", b"\x01net.skeleton"])
    latch = Latch(sock, "net.skeleton", latched=False)
    latch.keep(["frames"])
    sent, forwarded = [], []
    latch.service(sent.append, forwarded.append)
    assert latch.last is None and sent == []
    assert forwarded == [b"\x01net.skeleton", b"\x01net.skeleton"]  # unsubscribes stay here
    assert latch.subscribers == 1
