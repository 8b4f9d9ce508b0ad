"""bodycast relay: fan the streamer's topics out to many receivers; chainable across hosts.

Per topic one XSUB socket connects upstream (the streamer, or another relay) and one XPUB socket
binds locally; messages are forwarded unchanged (frames ``[topic, transport, body, *buffers]``,
so receivers see the original transport stamps) and subscriptions flow upstream, as in
``zmq.proxy``. For latched topics (net.scan) the relay keeps the last message and re-sends it
whenever a receiver subscribes, so a late joiner gets the current model from the nearest relay
(receivers skip the duplicate by its transport sequence number). The relay subscribes upstream
from the start, so its cache is warm before the first receiver arrives.

Upstream: ``tcp://{BODYCAST_UPSTREAM}:{port + BODYCAST_UPSTREAM_PORT_OFFSET}``; local binds:
``tcp://{BODYCAST_BIND}:{port + BODYCAST_PORT_OFFSET}``. A chain: relay B's upstream is relay A.
CURVE: ``curve_secret`` (the relay's own pair) + ``curve_allow`` make the downstream side a CURVE
server; ``curve_server`` (the upstream's public key) makes the upstream side a CURVE client.
"""
from __future__ import annotations

import logging
import os

import msgpack
import zmq

from bodycast import keys, registry, skelcodec
from bodycast.bus import default_hwm
from bodycast.config import COMMON, Setting, add_flags, load
from bodycast.log import event
from bodycast.service import Runtime

SETTINGS = [
    *COMMON,
    Setting("upstream", "127.0.0.1", "host of the streamer (or relay) to relay from"),
    Setting("upstream_port_offset", 0, "port offset of the upstream's topics", int),
    Setting("topics", "net.scan,net.skeleton", "topics to relay, comma-separated"),
    Setting("curve_secret", "", "relay's CURVE key pair (.key_secret file or Z85 secret); empty = plaintext"),
    Setting("curve_allow", "", "receivers allowed downstream: folder of .key files or comma-separated Z85 keys"),
    Setting("curve_server", "", "upstream's CURVE public key (.key file or Z85); empty = plaintext upstream"),
    Setting("skeleton_two_paths", True, "net.skeleton over two TCP connections up and down (see the streamer)", bool),
    Setting("hwm", 0, "per-receiver send queue, messages (0 = the topic's default)", int),
]


def add_arguments(p):
    add_flags(p, SETTINGS)


class TopicRelay:
    """One topic's XSUB -> XPUB forwarder with the latched last value."""

    def __init__(self, ctx: zmq.Context, topic: str, upstream: str, bind: str, hook=None, hwm: int = 0,
                 two_paths: bool = False):
        self.topic = registry.load().topic(topic)
        self.name = topic
        self.latched = self.topic.latched
        self.last: list | None = None
        self.forwarded = 0
        self.resent = 0
        self.subscribers = 0
        self.xpub = ctx.socket(zmq.XPUB)
        self.xpub.setsockopt(zmq.XPUB_VERBOSE, 1)
        self.xpub.setsockopt(zmq.SNDHWM, hwm or default_hwm(self.topic))
        self.xpub.setsockopt(zmq.LINGER, 500)
        self.xsub = ctx.socket(zmq.XSUB)
        self.xsub.setsockopt(zmq.RCVHWM, hwm or default_hwm(self.topic))
        self.xsub.setsockopt(zmq.MAXMSGSIZE, self.topic.max_bytes)
        self.xsub.setsockopt(zmq.LINGER, 0)
        if hook:
            hook(self.xpub, "pub")
            hook(self.xsub, "sub")
        self.xpub.bind(bind)
        self.xsub.connect(upstream)
        self.two_paths = two_paths
        if two_paths:  # net.skeleton: both upstream paths in, both downstream paths out, one copy forwarded
            self.xpub.bind(skelcodec.alt_endpoint(bind))
            self.xsub.connect(skelcodec.alt_endpoint(upstream))
        self._last = (-1, 0)  # (tseq, pub_wall_ns) of the newest forwarded message
        self.duplicates = 0
        self.xsub.send(b"\x01" + topic.encode())  # always subscribed: keeps the cache warm
        self.bind, self.upstream = bind, upstream

    def on_upstream(self):
        while True:
            try:
                frames = self.xsub.recv_multipart(zmq.NOBLOCK, copy=False)
            except zmq.Again:
                return
            if self.two_paths and not self._new(frames):
                self.duplicates += 1
                continue
            self.xpub.send_multipart(frames, copy=False)
            self.forwarded += 1
            if self.latched:
                self.last = frames

    def _new(self, frames) -> bool:
        """False for the late copy of a message already forwarded (same rule as the bus)."""
        try:
            tseq, _, wall = msgpack.unpackb(frames[1].bytes)
        except Exception:
            return True  # not ours to judge: receivers count it
        lt, lw = self._last
        if tseq == lt or (tseq < lt and wall <= lw):
            return False
        self._last = (tseq, wall)
        return True

    def on_downstream(self):
        while True:
            try:
                ev = self.xpub.recv(zmq.NOBLOCK)
            except zmq.Again:
                return
            if ev[:1] == b"\x01":
                self.subscribers += 1
                if self.last is not None and self.name.encode().startswith(ev[1:]):
                    self.xpub.send_multipart(self.last, copy=False)
                    self.resent += 1
            elif ev[:1] == b"\x00":
                self.subscribers = max(0, self.subscribers - 1)
                continue  # keep our own upstream subscription
            self.xsub.send(ev)

    def status(self) -> dict:
        return {"forwarded": self.forwarded, "latched_resent": self.resent, "subscribers": self.subscribers,
                "cached": self.last is not None,
                "duplicates_dropped": self.duplicates}

    def close(self):
        self.xpub.close()
        self.xsub.close()


def run(args) -> int:
    cfg = load(SETTINGS, args)
    ctx = zmq.Context.instance()
    server = client = None
    allow = None
    if cfg.curve_secret:
        pub, sec = keys.load_pair(cfg.curve_secret)
        allow = keys.Allow(keys.load_allow(cfg.curve_allow), "relay")
        server = (pub, sec, allow, ctx)
        if cfg.curve_server:
            client = (pub, sec, keys.load_public(cfg.curve_server))
    hook = keys.relay_hooks(server, client) if (server or client) else None
    relays: list[TopicRelay] = []
    rt = Runtime("relay", cfg, status=lambda: {"topics": {r.name: r.status() for r in relays},
                                                 "curve_refusals": sum(allow.refused.values()) if allow else 0})
    if not cfg.curve_secret and cfg.bind in ("127.0.0.1", "localhost", "::1"):
        event(rt.log, logging.WARNING, "no CURVE keys: relaying plaintext on loopback only", bind=cfg.bind)
    bind_host = os.environ.get("BODYCAST_BIND", cfg.bind)
    try:
        for t in [s.strip() for s in cfg.topics.split(",") if s.strip()]:
            top = registry.load().topic(t)
            up = f"tcp://{cfg.upstream}:{top.port + cfg.upstream_port_offset}"
            bind = f"tcp://{bind_host}:{top.port + registry.port_offset()}"
            r = TopicRelay(ctx, t, up, bind, hook, cfg.hwm, two_paths=(t == "net.skeleton" and cfg.skeleton_two_paths))
            relays.append(r)
            rt.bus.add_handler(r.xsub, r.on_upstream)
            rt.bus.add_handler(r.xpub, r.on_downstream)
            event(rt.log, logging.INFO, "relaying", topic=t, upstream=up, bind=bind, curve=bool(server))
        while rt.running:
            rt.bus.poll(100)
    finally:
        for r in relays:
            r.close()
        rt.close()
        keys.stop_authenticator(ctx)
    return 0
