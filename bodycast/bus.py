"""Publisher/subscriber helpers over pyzmq, one endpoint per topic (see schemas/topics.toml).

Frames of every message: ``[topic, transport, body, *buffers]`` where ``transport`` is msgpack
``[tseq, pub_mono_ns, pub_wall_ns]`` stamped by the process that sent it on this socket, and
``body, *buffers`` is :mod:`bodycast.codec` output (byte-identical through record and replay).

* High-water marks are explicit (``hwm``; default from the topic's rate) and every SUB socket has
  ``ZMQ_MAXMSGSIZE`` = the topic's ``max_bytes`` (a larger frame closes that peer's connection).
* Latched topics use a last-value cache in the publisher: it binds an XPUB socket and, whenever
  a subscription arrives, re-sends its last message with the same ``tseq``
  (:class:`bodycast.latch.Latch`). Subscribers that already had it see a repeated ``tseq`` and
  skip it (:func:`bodycast.latch.is_repeat`; counted as ``duplicates``, not a drop). The same
  subscription messages give every publisher an exact subscriber count
  (:attr:`Publisher.subscribers`, :attr:`Publisher.has_subscribers`: is anyone listening?). The
  publisher must be serviced: :meth:`Bus.poll` does that.
* Consumers and watchers: a subscription made with ``watch=True`` (the taps, ``bodycast topic
  hz|bw|list``) subscribes to the empty prefix: it receives the same messages (one topic per
  endpoint) but does not ask for the topic, so a producer that builds a topic only on demand
  (registry ``on_demand``: the segmenter's scan.view) is not kept working by someone only
  looking (:attr:`Publisher.consumers` counts the others, :attr:`Publisher.watchers` these).
* Sequence gaps are counted per topic from ``tseq`` (a lower ``tseq`` = publisher restart).
* ``latest_only`` subscriptions drain the socket on each poll and keep only the newest message
  (older ones counted as ``superseded``), for consumers slower than the topic's rate.
* A subscription with ZMTP heartbeats (:func:`link_hook`) gets a receive queue of
  ``HEARTBEAT_PIPE_BYTES`` (:func:`heartbeat_hwm`): heartbeats over a full pipe drop a healthy
  connection and can abort libzmq 4.3.5 (libzmq#3937).
* Invalid input is dropped with a counted, rate-limited logged reason (:mod:`bodycast.drops`).
* A frame over ``ZMQ_MAXMSGSIZE`` makes libzmq close that connection for good (a protocol error
  is never retried). Each SUB socket has a monitor: a disconnect not followed by libzmq's own
  reconnect attempt within ``RECONNECT_GRACE_S`` is counted as a ``too_large`` drop and the bus
  connects again (an explicit disconnect only once the session is gone: safe for libzmq).
  Failed handshakes (e.g. CURVE keys refused) are logged once, not counted as drops.
* Two paths (``two_paths=True``, topics with an ``alt_port`` in the registry): the publisher's
  socket is bound on both ports and a subscriber connects both, so every message arrives twice
  over two TCP connections; the first copy wins and the late one is a duplicate by ``tseq`` (the
  rule above). A loss on one connection (its retransmit stalls it for ~an RTT plus the
  reordering window) no longer delays the messages behind it.
"""
from __future__ import annotations

import logging
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Callable

import msgpack
import zmq
import zmq.utils.monitor

from . import codec, registry
from .drops import DropCounter
from .latch import Latch, is_repeat
from .schema import Invalid

log = logging.getLogger("bodycast.bus")
_HANDSHAKE_FAILED = (zmq.EVENT_HANDSHAKE_FAILED_NO_DETAIL | zmq.EVENT_HANDSHAKE_FAILED_PROTOCOL
                     | zmq.EVENT_HANDSHAKE_FAILED_AUTH)
RECONNECT_GRACE_S = 0.5  # libzmq reports its own reconnect attempt within microseconds of a disconnect
SocketHook = Callable[[zmq.Socket, str], None]  # (socket, "pub" | "sub") -> None, e.g. CURVE set-up


@dataclass
class TopicStats:
    messages: int = 0
    bytes: int = 0  # serialized bytes that crossed the socket, all frames
    gaps: int = 0
    duplicates: int = 0
    superseded: int = 0
    last_recv_mono: float = 0.0
    latency_ms: deque = field(default_factory=lambda: deque(maxlen=2048))  # recv wall - pub wall (last hop)
    source_latency_ms: deque = field(default_factory=lambda: deque(maxlen=2048))  # recv wall - header stamp
    _last_tseq: int = -1
    _last_wall: int = 0  # pub_wall_ns of the message with _last_tseq


def default_hwm(topic: registry.Topic) -> int:
    # Large frames: a few in flight is plenty (latency beats completeness); small: ~3 s of queue.
    if topic.max_bytes >= 1_000_000 and not topic.latched:
        return 4
    return max(16, int(topic.rate_hz * 3))


#: Receive queue of a subscription with ZMTP heartbeats (:func:`link_hook`), bytes of frames at the
#: topic's ``max_bytes``, per connection (two_paths: two). See :func:`heartbeat_hwm`.
HEARTBEAT_PIPE_BYTES = 32 * 1024 * 1024


def heartbeat_hwm(topic: registry.Topic, hwm: int) -> int:
    """RCVHWM (messages) for a SUB socket with heartbeats that would otherwise have ``hwm``.

    A full receive pipe and heartbeats must not meet: libzmq stops reading the connection while
    the pipe is full, so it cannot see the peer's PONGs, the heartbeat timeout drops the healthy
    connection, and the reconnect can abort the process (``Assertion failed: _input_stopped``,
    libzmq#3937, unfixed in 4.3.5). So the pipe holds ``HEARTBEAT_PIPE_BYTES // max_bytes``
    messages: net.skeleton 4194, 140 s of a stalled reader at 30 Hz; memory a connection: at most
    32 MiB of frames plus libzmq's ~2 KB a message, ~8 MB measured (RSS) with real 168-byte frames.
    A reader that stalls longer (or a burst past the queue) still meets the bug;
    topics whose frames are large get no more than they had (net.scan 16, scan.view 2)."""
    return max(hwm, HEARTBEAT_PIPE_BYTES // max(1, topic.max_bytes))


class Publisher:
    def __init__(self, bus: "Bus", topic: str, endpoint: str | None = None, hwm: int | None = None,
                 two_paths: bool = False):
        self.bus = bus
        self.topic = registry.load().topic(topic)
        self.name = topic
        self._tname = topic.encode()
        self.sock = bus.ctx.socket(zmq.XPUB)
        self.sock.setsockopt(zmq.SNDHWM, hwm or default_hwm(self.topic))
        self.sock.setsockopt(zmq.LINGER, 500)
        self.latch = Latch(self.sock, topic, self.topic.latched)
        if bus.hook:
            bus.hook(self.sock, "pub")
        self.endpoint = endpoint or registry.bind_endpoint(self.topic, bus.net)
        self.sock.bind(self.endpoint)
        self.endpoints = [self.endpoint]  # + the second path's (two_paths), same socket, same frames
        if two_paths:
            self.endpoints.append(registry.alt_endpoint(self.topic, self.endpoint))
            self.sock.bind(self.endpoints[1])
        self.tseq = 0
        self.sent = 0
        self.sent_bytes = 0

    @property
    def subscribers(self) -> int:
        """Live subscriptions to this topic (a receiver on two TCP paths counts twice)."""
        return self.latch.subscribers

    @property
    def has_subscribers(self) -> bool:
        return self.latch.has_subscribers

    @property
    def consumers(self) -> int:
        """Live subscriptions that want the topic (not ``watch=True``): an on-demand topic is built for them."""
        return max(0, self.latch.consumers)

    @property
    def watchers(self) -> int:
        """Live ``watch=True`` subscriptions: they see what flows and ask for nothing."""
        return self.latch.watchers

    def publish(self, fields: dict, seq: int, stamp_ns: int | None = None, frame_id: str = "") -> int:
        """Encode, validate and send one message; returns its serialized size in bytes."""
        hdr = codec.make_header(self.topic.schema, seq, time.time_ns() if stamp_ns is None else stamp_ns, frame_id)
        return self.send_parts(codec.encode(hdr, fields))

    def send_parts(self, parts: list) -> int:
        """Send already-encoded ``[body, *buffers]`` unchanged (replay, relays)."""
        self.tseq += 1
        meta = msgpack.packb([self.tseq, time.monotonic_ns(), time.time_ns()])
        frames = [self._tname, meta, *parts]
        self._send(frames)
        self.latch.keep(frames)
        n = sum(len(memoryview(f).cast("B")) for f in frames)
        self.sent += 1
        self.sent_bytes += n
        return n

    def _send(self, frames):
        try:
            self.sock.send_multipart(frames, copy=False, flags=zmq.NOBLOCK)
        except zmq.Again:  # XPUB only raises with XPUB_NODROP; kept for safety
            self.bus.drops.drop(self.name, "send_hwm")

    def service(self) -> None:
        """Answer subscription events: count them, re-send the latched value to a new subscriber."""
        self.latch.service(self._send)

    def close(self):
        self.sock.close()


class Subscription:
    def __init__(self, bus: "Bus", topic: str, endpoint: str | None = None, latest_only: bool = False,
                 hwm: int | None = None, validate: bool = True, two_paths: bool = False, watch: bool = False):
        self.bus = bus
        self.topic = registry.load().topic(topic)
        self.name = topic
        self.latest_only = latest_only
        self.validate = validate
        self.sock = bus.ctx.socket(zmq.SUB)
        self.sock.setsockopt(zmq.RCVHWM, hwm or (2 if latest_only else default_hwm(self.topic)))
        self.sock.setsockopt(zmq.MAXMSGSIZE, self.topic.max_bytes)
        self.sock.setsockopt(zmq.LINGER, 0)
        if bus.hook:
            bus.hook(self.sock, "sub")
        if self.sock.getsockopt(zmq.HEARTBEAT_IVL) > 0:  # a hook asked for heartbeats (link_hook)
            self.sock.setsockopt(zmq.RCVHWM, heartbeat_hwm(self.topic, self.sock.getsockopt(zmq.RCVHWM)))
        # watch: the empty prefix (this endpoint carries one topic), which the publisher's Latch
        # counts as a watcher, not a consumer
        self.watch = watch
        self.sock.setsockopt(zmq.SUBSCRIBE, b"" if watch else topic.encode())
        self.endpoint = endpoint or registry.connect_endpoint(self.topic, bus.net)
        self.sock.connect(self.endpoint)
        self.monitor = self.sock.get_monitor_socket(  # see check_connection
            zmq.EVENT_DISCONNECTED | zmq.EVENT_CONNECT_RETRIED | zmq.EVENT_HANDSHAKE_SUCCEEDED | _HANDSHAKE_FAILED)
        self.endpoints = [self.endpoint]  # + the second path's (two_paths): the first copy of a message wins
        if two_paths:
            self.endpoints.append(registry.alt_endpoint(self.topic, self.endpoint))
            self.sock.connect(self.endpoints[1])
        self.lost_at = 0.0
        self.handshake_failed = False
        self.stats = bus.stats.setdefault(topic, TopicStats())

    def check_connection(self) -> None:
        """Read monitor events. A disconnect that libzmq does not follow with a reconnect attempt
        was a protocol error (a frame over ZMQ_MAXMSGSIZE): the session is gone for good."""
        while True:
            try:
                ev = zmq.utils.monitor.parse_monitor_message(self.monitor.recv_multipart(zmq.NOBLOCK))
            except zmq.Again:
                break
            if ev["event"] & _HANDSHAKE_FAILED:  # e.g. CURVE keys refused: libzmq decides about retrying
                if not self.handshake_failed:  # logged once until a handshake succeeds
                    log.warning("%s: handshake with %s failed (%s)", self.name, self.endpoint,
                                zmq.Event(ev["event"]).name)
                self.handshake_failed = True
            elif ev["event"] == zmq.EVENT_HANDSHAKE_SUCCEEDED:
                self.handshake_failed = False
            elif ev["event"] == zmq.EVENT_DISCONNECTED and not self.handshake_failed:
                self.lost_at = time.monotonic()
            elif ev["event"] == zmq.EVENT_CONNECT_RETRIED:
                self.lost_at = 0.0  # an ordinary disconnect: libzmq reconnects by itself

    def reconnect_if_dead(self, now: float) -> None:
        if self.lost_at and now - self.lost_at >= RECONNECT_GRACE_S:
            self.lost_at = 0.0
            self.bus.drops.drop(self.name, "too_large", "a frame over ZMQ_MAXMSGSIZE (or another protocol error) "
                                "closed the connection; reconnected")
            for ep in self.endpoints:  # an oversized frame closes both paths (both carry it)
                self.sock.disconnect(ep)
                self.sock.connect(ep)

    def read(self) -> list[codec.Message]:
        """Non-blocking: everything waiting on the socket, decoded and validated."""
        raw = []
        while True:
            try:
                raw.append(self.sock.recv_multipart(zmq.NOBLOCK, copy=False))
            except zmq.Again:
                break
        out = []
        for frames in raw:
            m = self._accept(frames)
            if m is not None:
                out.append(m)
        if self.latest_only and len(out) > 1:
            self.stats.superseded += len(out) - 1
            out = out[-1:]
        return out

    def _accept(self, frames) -> codec.Message | None:
        now_wall = time.time_ns()
        st = self.stats
        nbytes = sum(len(f.buffer) for f in frames)
        st.messages += 1
        st.bytes += nbytes
        st.last_recv_mono = time.monotonic()
        try:
            if len(frames) < 3 or frames[0].bytes != self.name.encode():
                raise Invalid("bad_frames", f"{len(frames)} frames")
            if nbytes > self.topic.max_bytes:
                raise Invalid("too_large", f"{nbytes} bytes > {self.topic.max_bytes}")
            try:
                tseq, mono, wall = msgpack.unpackb(frames[1].bytes)
                tseq, mono, wall = int(tseq), int(mono), int(wall)
            except Exception as e:
                raise Invalid("bad_transport", str(e)) from None
            if is_repeat(tseq, wall, st._last_tseq, st._last_wall):
                # a latched re-send we already have, or the late copy of a message that also came
                # over a faster path (redundant connections)
                st.duplicates += 1
                st.messages -= 1
                st.bytes -= nbytes
                return None
            if st._last_tseq >= 0 and tseq > st._last_tseq + 1:
                st.gaps += tseq - st._last_tseq - 1
            st._last_tseq = tseq
            st._last_wall = wall
            msg = codec.decode([f.buffer for f in frames[2:]], topic=self.name, validate=self.validate)
            if msg.header["schema"] != self.topic.schema:
                raise Invalid("wrong_schema", f"{msg.header['schema']} on a {self.topic.schema} topic")
        except Invalid as e:
            self.bus.drops.drop(self.name, e.reason, e.detail)
            return None
        msg.nbytes = nbytes
        msg.recv_wall_ns = now_wall
        msg.transport = {"seq": tseq, "mono_ns": mono, "wall_ns": wall}
        st.latency_ms.append((now_wall - wall) / 1e6)
        st.source_latency_ms.append((now_wall - msg.header["stamp_ns"]) / 1e6)
        return msg

    def close(self):
        self.sock.disable_monitor()
        self.monitor.close()
        self.sock.close()


class Bus:
    """One process's sockets. Not thread-safe: use it from the thread that made it."""

    def __init__(self, service: str, ctx: zmq.Context | None = None, hook: SocketHook | None = None,
                 net: registry.Network | None = None):
        self.service = service
        # endpoints: the service's own Network (its settings), else the environment's
        self.net = net if net is not None else registry.Network.from_env()
        self.ctx = ctx or zmq.Context.instance()
        self.hook = hook
        self.drops = DropCounter()
        self.stats: dict[str, TopicStats] = {}
        self.pubs: dict[str, Publisher] = {}
        self.subs: dict[str, Subscription] = {}
        self._poller = zmq.Poller()
        self._handlers: dict = {}

    def add_handler(self, sock, fn: Callable[[], None]) -> None:
        """Call ``fn()`` from :meth:`poll` whenever ``sock`` is readable (health, control sockets;
        a plain socket too, e.g. UDP: anything with ``fileno()`` and ``close()``)."""
        self._handlers[sock] = fn
        self._poller.register(sock, zmq.POLLIN)

    def publisher(self, topic: str, **kw) -> Publisher:
        p = Publisher(self, topic, **kw)
        self.pubs[topic] = p
        self._poller.register(p.sock, zmq.POLLIN)
        return p

    def subscribe(self, topic: str, **kw) -> Subscription:
        s = Subscription(self, topic, **kw)
        self.subs[topic] = s
        self._poller.register(s.sock, zmq.POLLIN)
        self._poller.register(s.monitor, zmq.POLLIN)
        return s

    def poll(self, timeout_ms: float = 100) -> list[codec.Message]:
        """Wait up to ``timeout_ms`` for input; service latched publishers; return messages."""
        out: list[codec.Message] = []
        if any(s.lost_at for s in self.subs.values()):
            timeout_ms = min(timeout_ms, RECONNECT_GRACE_S * 1000)
        ready = dict(self._poller.poll(timeout_ms))
        for p in self.pubs.values():
            if p.sock in ready:
                p.service()
        for s in self.subs.values():
            if s.monitor in ready:
                s.check_connection()
            if s.sock in ready:
                out.extend(s.read())
            if s.lost_at:  # after reading what is left: never disconnect under unread messages
                s.reconnect_if_dead(time.monotonic())
        for sock, fn in self._handlers.items():
            if sock in ready or (not isinstance(sock, zmq.Socket) and sock.fileno() in ready):  # zmq gives fds back
                fn()
        return out

    def recv(self, topic: str, timeout_s: float = 5.0) -> codec.Message | None:
        """Wait for the next valid message on one topic (others received meanwhile are discarded)."""
        end = time.monotonic() + timeout_s
        while (left := end - time.monotonic()) > 0:
            for m in self.poll(min(left, 0.1) * 1000):
                if m.topic == topic:
                    return m
        return None

    def close(self):
        for s in [*self.pubs.values(), *self.subs.values()]:
            s.close()
        for sock in self._handlers:
            sock.close()
        self.pubs.clear()
        self.subs.clear()
        self._handlers.clear()


#: Receive buffer for a receiver's sockets (bytes; the kernel doubles it). It bounds the TCP
#: window of the net.scan connection, so at most ~this much scan data is ever in flight and the
#: bottleneck queue that skeleton frames wait behind stays short (6.38 Mbit/s, 40 ms RTT: the
#: window ~ the path's bandwidth-delay product, so the scan still moves at ~link rate).
RECEIVER_RCVBUF = 16384


def request_keyframe(sub) -> None:
    """Ask the streamer for a keyframe now: one more subscription message for the topic (libzmq
    passes duplicates on, relays forward them upstream, and the unchanged subscription filter
    costs nothing). The streamer sends a keyframe whenever its subscriber count rises."""
    sub.sock.setsockopt(zmq.SUBSCRIBE, sub.name.encode())


def link_hook(inner=None, reconnect_ms: int = 1000):
    """Bus hook for a subscriber that must notice a dead link: ZMTP heartbeats (a peer silent for
    ``reconnect_ms`` is dropped), connection attempts given up after half that and retried every
    100 ms without back-off, so after a cut the connection is back within about half of
    ``reconnect_ms`` of the link (TCP's own retransmission back-off would take seconds). Then
    ``inner``. The subscription then gets a long receive queue (:func:`heartbeat_hwm`), so a
    receiver that stops reading for a while (minutes for net.skeleton) does not fill it and the
    heartbeat never drops a healthy connection (libzmq cannot see PONGs behind a full pipe)."""
    def hook(sock, kind):
        if kind == "sub":
            sock.setsockopt(zmq.HEARTBEAT_IVL, max(1, reconnect_ms // 3))
            sock.setsockopt(zmq.HEARTBEAT_TIMEOUT, reconnect_ms)
            sock.setsockopt(zmq.CONNECT_TIMEOUT, max(1, reconnect_ms // 2))
            sock.setsockopt(zmq.RECONNECT_IVL, 100)
            sock.setsockopt(zmq.RECONNECT_IVL_MAX, 0)
        if inner is not None:
            inner(sock, kind)
    return hook


def receiver_hook(inner: SocketHook | None = None, rcvbuf: int = RECEIVER_RCVBUF) -> SocketHook:
    """Bus hook for receivers of net.*: small receive buffers on subscriber sockets, then
    ``inner`` (e.g. :func:`bodycast.curve.client_hook`)."""
    def hook(sock, kind):
        if kind == "sub" and rcvbuf > 0:
            sock.setsockopt(zmq.RCVBUF, int(rcvbuf))
        if inner is not None:
            inner(sock, kind)
    return hook
