"""Latched topics and repeated messages: the two rules a publisher (:mod:`bodycast.bus`) and a relay
(``services/relay``) share.

* :class:`Latch` answers one XPUB socket's subscription messages (``b"\\x01" + prefix`` subscribe,
  ``b"\\x00" + prefix`` unsubscribe). It counts the live subscriptions that match its topic
  (the socket is set to ``XPUB_VERBOSER``, so every unsubscribe is reported, a closed
  connection's included; plain ``XPUB_VERBOSE`` reports only the last one per prefix) and
  re-sends a latched topic's last message to each new subscriber, unchanged (same transport
  ``tseq``), so subscribers that already had it skip it. It tells *consumers* from *watchers*:
  a subscription to exactly the topic's name wants the topic; one to a shorter prefix (the
  empty one: "whatever this endpoint carries", ``bodycast.bus`` ``watch=True``, what taps use)
  only looks at what flows. Both receive the same messages (one topic per endpoint); a producer
  that builds a topic on demand (registry ``on_demand``) builds it for consumers only.
* :func:`is_repeat` is that skip, by the one duplicate rule (:mod:`bodycast.freshness`, seq = the
  transport ``tseq``, stamp = the publisher's wall clock): a message is a repeat when its
  ``tseq`` is the newest one seen or older while stamped no later (a latched re-send; the late
  copy of a message that also came over a faster path). A restarted publisher counts from 1
  again but stamps later: not a repeat, even at the very ``tseq`` seen last.
"""
from __future__ import annotations

from typing import Callable

import zmq

from . import freshness

Frames = list  # [topic, transport, body, *buffers]: what crossed the socket


def is_repeat(tseq: int, wall_ns: int, last_tseq: int, last_wall_ns: int) -> bool:
    """True when (tseq, pub_wall_ns) was already seen, given the newest (tseq, pub_wall_ns) seen
    (``last_tseq`` < 0: nothing seen yet)."""
    if last_tseq < 0:
        return False
    return freshness.judge(tseq, wall_ns, last_tseq, last_wall_ns).kind == freshness.REPEAT


class Latch:
    """Subscriptions and last value of one XPUB socket for one topic."""

    def __init__(self, sock: zmq.Socket, topic: str, latched: bool):
        sock.setsockopt(zmq.XPUB_VERBOSE, 1)  # every subscribe, also to a prefix already known
        sock.setsockopt(zmq.XPUB_VERBOSER, 1)  # every unsubscribe: exact subscriber counts
        self.sock = sock
        self.topic = topic.encode()
        self.latched = latched
        self.last: Frames | None = None
        self.subscribers = 0  # live subscriptions whose prefix matches the topic
        self.watchers = 0  # of those, the ones to a shorter prefix than the topic (taps)
        self.resent = 0

    @property
    def has_subscribers(self) -> bool:
        return self.subscribers > 0

    @property
    def consumers(self) -> int:
        """Live subscriptions to exactly the topic: the ones that want it built."""
        return self.subscribers - self.watchers

    def keep(self, frames: Frames) -> None:
        """Remember a sent message (latched topics only)."""
        if self.latched:
            self.last = frames

    def on_event(self, ev: bytes) -> Frames | None:
        """Count one subscription message; the frames to re-send now, or None."""
        if not self.topic.startswith(ev[1:]):
            return None
        watch = ev[1:] != self.topic
        if ev[:1] == b"\x01":
            self.subscribers += 1
            self.watchers += watch
            if self.last is not None:
                self.resent += 1
                return self.last
        elif ev[:1] == b"\x00":
            self.subscribers = max(0, self.subscribers - 1)
            self.watchers = max(0, self.watchers - watch)
        return None

    def service(self, send: Callable[[Frames], None], on_subscribe: Callable[[bytes], None] | None = None) -> None:
        """Read every waiting subscription message (non-blocking); re-send with ``send(frames)``;
        ``on_subscribe(ev)`` sees each subscribe message (a relay forwards them upstream)."""
        while True:
            try:
                ev = self.sock.recv(zmq.NOBLOCK)
            except zmq.Again:
                return
            frames = self.on_event(ev)
            if frames is not None:
                send(frames)
            if on_subscribe is not None and ev[:1] == b"\x01":
                on_subscribe(ev)
