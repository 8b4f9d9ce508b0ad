"""A receiver that stops reading for a while must not abort inside libzmq (libzmq#3937, #3596).

With ZMTP heartbeats on a SUB socket (:func:`bodycast.bus.link_hook`) whose receive pipe is full
(RCVHWM reached while the application does not read), libzmq stops reading the TCP connection, so
it cannot see the peer's PONGs; the heartbeat timeout drops a healthy connection, libzmq reconnects,
and a stale "activate write" command restarts input on the new engine: ``Assertion failed:
_input_stopped (src/stream_engine_base.cpp:396)``, SIGABRT. Seen in the viewer under load.

The receiver runs in a child process (an abort must not take pytest down): a viewer's bus and
net.skeleton subscription (same hooks, same high-water mark), fed by a real publisher at 5x the
topic's rate with real-sized frames; it stalls longer than the heartbeat timeout several times
and must exit 0 having received after every stall. No timing is asserted: a busy machine only
makes the stalls relatively longer, which is the case under test.
"""
from __future__ import annotations

import json
import os
import select
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import zmq

import helpers_bus as h
from bodycast import registry
from bodycast.bus import Bus, default_hwm, heartbeat_hwm, link_hook, receiver_hook

BASE = 5720 + h.port_offset()  # past the topic ports' 5601..5709 + offset, below the ephemeral range
CYCLES = 6
STALL_S = 2.5  # > the heartbeat timeout (1 s) plus the time the pipe takes to fill

# The receiver: read for 0.5 s, stall (sleep without reading), repeat; one JSON line per cycle.
CHILD = r"""
import json, sys, time
from bodycast.bus import Bus, link_hook, receiver_hook
ep, cycles, stall_s = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
bus = Bus("viewer", hook=receiver_hook(link_hook(None, 1000)))
sub = bus.subscribe("net.skeleton", endpoint=ep)
print(json.dumps({"rcvhwm": sub.sock.rcvhwm}), flush=True)
end = time.monotonic() + 20
while not bus.stats["net.skeleton"].messages and time.monotonic() < end:
    bus.poll(50)
for cycle in range(cycles):
    got, end = 0, time.monotonic() + 0.5
    while time.monotonic() < end:
        got += len(bus.poll(20))
    print(json.dumps({"cycle": cycle, "got": got}), flush=True)
    time.sleep(stall_s)
got, end = 0, time.monotonic() + 3
while not got and time.monotonic() < end:  # after the last stall: still receiving
    got += len(bus.poll(20))
print(json.dumps({"cycle": cycles, "got": got, "drops": bus.drops.total()}), flush=True)
bus.close()
"""


def test_a_receiver_that_stalls_past_the_heartbeat_timeout_keeps_receiving():
    ep = f"tcp://127.0.0.1:{BASE}"
    tx = Bus("streamer")
    pub = tx.publisher("net.skeleton", endpoint=ep)
    rng = np.random.default_rng(1)
    child = subprocess.Popen([sys.executable, "-c", CHILD, ep, str(CYCLES), str(STALL_S)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=os.environ.copy())
    seq = 0
    try:
        # 5x the stream's 30 Hz, realistic frames (the skeleton codec's ~70-byte payload)
        while child.poll() is None:
            seq += 1
            pub.send_parts(h.encoded("net.skeleton", seq, rng))
            tx.poll(6.6)
        out, err = child.communicate(timeout=30)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
        tx.close()
    lines = [json.loads(x) for x in out.splitlines() if x.startswith("{")]
    assert child.returncode == 0, f"receiver exited {child.returncode} (-6: libzmq abort) after {lines}: {err[-2000:]}"
    cycles = [x for x in lines if "cycle" in x]
    assert len(cycles) == CYCLES + 1
    assert all(c["got"] > 0 for c in cycles), cycles  # messages after every stall


class FreezeProxy:
    """A TCP forwarder on 127.0.0.1; :meth:`freeze` stops the connections it carries now (kept open,
    no byte passes: a link gone silent), new connections are forwarded."""

    def __init__(self, target_port: int):
        self.target = ("127.0.0.1", target_port)
        self.lsock = socket.create_server(("127.0.0.1", 0))
        self.port = self.lsock.getsockname()[1]
        self.pairs: dict = {}
        self.frozen: list = []
        self._lock = threading.Lock()
        self._stop = False
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def freeze(self) -> None:
        with self._lock:
            self.frozen += list(self.pairs)
            self.pairs.clear()

    def _run(self):
        while not self._stop:
            with self._lock:
                live = list(self.pairs)
            r, _, _ = select.select([self.lsock, *live], [], [], 0.05)
            with self._lock:
                for s in r:
                    if s is self.lsock:
                        c, _ = s.accept()
                        try:
                            u = socket.create_connection(self.target, timeout=1)
                        except OSError:
                            c.close()
                            continue
                        self.pairs[c], self.pairs[u] = u, c
                    elif s in self.pairs:
                        other = self.pairs[s]
                        try:
                            data = s.recv(65536)
                            if data:
                                other.sendall(data)
                        except OSError:
                            data = b""
                        if not data:
                            for x in (s, other):
                                self.pairs.pop(x, None)
                                x.close()

    @property
    def endpoint(self) -> str:
        return f"tcp://127.0.0.1:{self.port}"

    def close(self):
        self._stop = True
        self._t.join(2)
        for s in [*self.pairs, *self.frozen, self.lsock]:
            s.close()


def _flow(tx, pub, rx, topic, until, timeout_s, seq=0):
    """Publish ``topic`` at ~100 Hz and poll ``rx`` until ``until(messages)``; returns (seq, messages)."""
    got, end = [], time.monotonic() + timeout_s
    while not until(got):
        assert time.monotonic() < end, f"{topic}: {len(got)} messages"
        seq += 1
        pub.send_parts(h.encoded(topic, seq))
        tx.poll(5)
        got += rx.poll(5)
    return seq, got


def test_heartbeat_subscriptions_get_a_queue_bounded_in_bytes():
    reg = registry.load()
    rx = Bus("viewer", hook=receiver_hook(link_hook()))
    plain = Bus("viewer")
    try:
        for topic, kw in [("net.skeleton", {}), ("net.scan", {}), ("scan.view", {"latest_only": True})]:
            t = reg.topic(topic)
            ep = f"tcp://127.0.0.1:{BASE + 1}"
            s, p = rx.subscribe(topic, endpoint=ep, **kw), plain.subscribe(topic, endpoint=ep, **kw)
            assert p.sock.rcvhwm == (2 if kw else default_hwm(t))  # no heartbeats: as before
            assert s.sock.rcvhwm == heartbeat_hwm(t, p.sock.rcvhwm) >= p.sock.rcvhwm
            assert s.sock.rcvhwm * t.max_bytes <= max(32 << 20, p.sock.rcvhwm * t.max_bytes)
        assert rx.subs["net.skeleton"].sock.rcvhwm >= 100 * 30  # minutes of a stalled 30 Hz reader
    finally:
        rx.close()
        plain.close()


def test_a_heartbeat_subscription_drops_a_silent_link_and_comes_back():
    """What link_hook is for, with the long queue: the link goes silent (no byte passes, the TCP
    connection stays open) and the subscriber reconnects by itself; so does a restarted publisher."""
    port = BASE + 2
    proxy = FreezeProxy(port)
    tx = Bus("streamer")
    pub = tx.publisher("net.skeleton", endpoint=f"tcp://127.0.0.1:{port}")
    rx = Bus("viewer", hook=receiver_hook(link_hook(None, 300)))
    try:
        rx.subscribe("net.skeleton", endpoint=proxy.endpoint)
        seq, _ = _flow(tx, pub, rx, "net.skeleton", lambda g: len(g) >= 5, 20)
        proxy.freeze()  # without heartbeats nothing would ever arrive again
        seq, _ = _flow(tx, pub, rx, "net.skeleton", lambda g: len(g) >= 5, 20, seq)
        tx.close()  # the streamer restarts (same endpoint, once the old socket has let go of it)
        tx, end = Bus("streamer"), time.monotonic() + 10
        while True:
            try:
                pub = tx.publisher("net.skeleton", endpoint=f"tcp://127.0.0.1:{port}")
                break
            except zmq.ZMQError:
                assert time.monotonic() < end, "the port stayed in use"
                rx.poll(50)
        _flow(tx, pub, rx, "net.skeleton", lambda g: len(g) >= 5, 20)
    finally:
        rx.close()
        tx.close()
        proxy.close()


def test_a_latest_only_heartbeat_subscription_still_hands_over_only_the_newest():
    ep = f"tcp://127.0.0.1:{BASE + 3}"
    tx = Bus("streamer")
    pub = tx.publisher("net.skeleton", endpoint=ep)
    rx = Bus("viewer", hook=receiver_hook(link_hook()))
    try:
        sub = rx.subscribe("net.skeleton", endpoint=ep, latest_only=True)
        seq, first = _flow(tx, pub, rx, "net.skeleton", lambda g: len(g) >= 1, 20)
        n0, s0 = sub.stats.messages, sub.stats.superseded
        burst = 60  # more than the old RCVHWM of 2, fewer than the publisher's SNDHWM: none lost
        for _ in range(burst):
            seq += 1
            pub.send_parts(h.encoded("net.skeleton", seq))
        got, end = [], time.monotonic() + 20
        while not got or got[-1].transport["seq"] < seq:
            assert time.monotonic() < end, f"{sub.stats.messages - n0} of {burst}"
            time.sleep(0.2)  # a slow reader: a burst waits between polls
            new = rx.poll(0)
            assert len(new) <= 1  # never a backlog handed over
            got += new
        assert sub.stats.messages - n0 == burst and sub.stats.gaps == 0  # the queue kept them all
        assert sub.stats.superseded - s0 == burst - len(got) > 2
    finally:
        rx.close()
        tx.close()
