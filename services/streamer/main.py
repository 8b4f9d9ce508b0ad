"""bodycast streamer: entry point (reads config, wires the bus, loops). Work lives in sibling modules.

Subscribes scan.body (latched) and sensor.bodies; publishes net.scan (latched, bodycast.scancodec)
and net.skeleton (bodycast.skelcodec), each on its own socket and TCP connection. With CURVE keys
configured every net.* publisher is a CURVE server that only allow-listed receivers can join
(refusals are logged); without keys it binds to loopback only unless BODYCAST_BIND says otherwise.
"""
from __future__ import annotations

import functools
import gc
import logging
import os
import time

import zmq

from bodycast import curve, scancodec
from bodycast.config import COMMON, Setting, add_flags, load, scoped
from bodycast.latest import LatestWins
from bodycast.log import event
from bodycast.service import Runtime

from .stream import SkeletonStream, encode_body_model

SETTINGS = [
    *COMMON,
    *scoped("streamer", [
        Setting("curve_secret", "", "streamer's CURVE key pair: a .key_secret file or a Z85 secret key; empty = no encryption"),
        Setting("curve_allow", "", "receivers allowed with CURVE: a folder of .key files or comma-separated Z85 public keys"),
        Setting("keyframe_interval", 30, "skeleton frames between keyframes (a receiver resyncs within this many)", int),
        Setting("position_error_mm", 1.73, "skeleton joint position error bound, mm (BCC lattice covering radius)", float),
        Setting("rotation_error_deg", 0.87, "skeleton orientation error bound, degrees (the twist about the bone; whole rotations where an orientation does not follow its bone)", float),
        Setting("texture_quality", scancodec.DEFAULT_QUALITY, "JPEG/WebP quality of the scan texture (lowered when the scan exceeds scan_max_bytes)", int),
        Setting("texture_format", "jpeg", "scan texture format on the wire: jpeg or webp", choices=("jpeg", "webp")),
        Setting("scan_max_bytes", scancodec.DEFAULT_MAX_BYTES, "largest net.scan payload, bytes", int),
        Setting("skeleton_two_paths", True, "also bind net.skeleton on its registry alt_port (5682): receivers that connect both get each frame over two TCP connections (a loss on one no longer stalls the stream)", bool),
        Setting("skeleton_hwm", 15, "net.skeleton queue per receiver, messages (0.5 s at 30 Hz): past it a receiver on a slow link loses frames instead of falling behind", int),
        Setting("skeleton_sndbuf", 2048, "TCP send buffer of the net.skeleton socket, bytes (the kernel doubles it, 4608 at least; -1 = the OS default): bounds the skeleton backlog on a link slower than the stream", int),
        Setting("hop_stamps", False, "add per-hop stamps (field hop_ns) to every net.skeleton message, for latency breakdowns (bodycast bench latency); ~40 bytes per message", bool),
        Setting("scan_sndbuf", 16384, "TCP send buffer of the net.scan socket, bytes: bounds how much scan data can queue ahead of skeleton frames on a slow link", int),
    ]),
]


def add_arguments(p):
    add_flags(p, SETTINGS)


def make_hook(cfg, ctx: zmq.Context):
    """(bus hook, Allow or None): CURVE server on publishers when keys are configured, and the
    net.scan send buffer. The hook applies socket options queued in ``hook.next_opts``."""
    curve_hook, allow = curve.from_config(cfg, ctx, "streamer", "server")

    def hook(sock, kind):
        if curve_hook:
            curve_hook(sock, kind)
        for opt, val in hook.next_opts.items():
            sock.setsockopt(opt, val)
        hook.next_opts = {}
    hook.next_opts = {}
    return hook, allow


def run(args) -> int:
    cfg = load(SETTINGS, args)
    explicit_bind = getattr(args, "bind", None) is not None or "BODYCAST_BIND" in os.environ
    if cfg.curve_secret and not explicit_bind:
        cfg.bind = "0.0.0.0"
    ctx = zmq.Context.instance()
    hook, allow = make_hook(cfg, ctx)
    stream = SkeletonStream(cfg.keyframe_interval, cfg.position_error_mm / 1000.0, cfg.rotation_error_deg)
    worker = LatestWins(functools.partial(encode_body_model, quality=cfg.texture_quality, texture_format=cfg.texture_format,
                                          max_bytes=cfg.scan_max_bytes), "scan-encode")

    def status():
        d = {**stream.status(), "scans_encoded": worker.done, "scan_encode_failures": worker.failed,
             "last_scan_encode_s": worker.last_s, "curve": bool(cfg.curve_secret)}
        if allow is not None:
            d["curve_refusals"] = sum(allow.refused.values())
        return d

    rt = Runtime("streamer", cfg, ctx=ctx, hook=hook, status=status)
    bus = rt.bus
    log = rt.log
    if cfg.curve_secret:
        event(log, logging.INFO, "CURVE encryption on: only allow-listed receivers get net.* topics",
              bind=cfg.bind, allowed_keys=len(allow.keys) if allow else 0)
        if allow is not None and not allow.keys:
            event(log, logging.WARNING, "CURVE allow-list is empty: every receiver will be refused")
    elif cfg.bind in ("127.0.0.1", "localhost", "::1"):
        event(log, logging.WARNING, "no CURVE keys: net.* topics are plaintext and bound to loopback only "
              "(set BODYCAST_STREAMER_CURVE_SECRET and BODYCAST_STREAMER_CURVE_ALLOW to stream to other hosts, "
              "or BODYCAST_BIND to bind elsewhere without encryption)", bind=cfg.bind)
    else:
        event(log, logging.WARNING, "no CURVE keys: net.* topics are plaintext on a non-loopback address",
              bind=cfg.bind)
    bus.subscribe("scan.body")
    bus.subscribe("sensor.bodies")
    hook.next_opts = {zmq.SNDBUF: cfg.scan_sndbuf}
    pub_scan = bus.publisher("net.scan")
    # skeleton frames: a short queue per receiver, so a link slower than the stream drops frames
    # at the sender and shows the newest ones, never a growing backlog
    hook.next_opts = {zmq.SNDBUF: cfg.skeleton_sndbuf}
    pub_skel = bus.publisher("net.skeleton", two_paths=cfg.skeleton_two_paths, hwm=cfg.skeleton_hwm)
    if cfg.skeleton_two_paths:
        event(log, logging.INFO, "net.skeleton on two paths", endpoints=pub_skel.endpoints)
    seq = 0
    watchers = 0  # net.skeleton subscriptions last seen
    gc.freeze()  # start-up objects (imports, codecs) out of the collector's way: shorter GC pauses per frame
    try:
        while rt.running:
            msgs = bus.poll(10 if worker.busy else 100)
            if pub_skel.subscribers > watchers:  # a receiver (re)joined: a keyframe now, not at the next interval
                stream.encoder.force_keyframe()
                stream.joins += 1
            watchers = pub_skel.subscribers
            for m in msgs:
                if m.topic == "sensor.bodies":
                    stamp = m.header["stamp_ns"]
                    t_loop = time.time_ns()
                    payloads = stream.payloads(m.fields, stamp)
                    extra = {}
                    if cfg.hop_stamps:  # see schemas/net_skeleton.json hop_ns; the receiver has the rest
                        extra["hop_ns"] = [max(0, m.transport["mono_ns"] - m.header["pub_mono_ns"]), m.transport["wall_ns"],
                                           m.recv_wall_ns, t_loop, time.time_ns()]
                    for p in payloads:
                        seq += 1
                        pub_skel.publish({"payload": p, **extra}, seq=seq, stamp_ns=stamp)
                elif m.topic == "scan.body":
                    worker.submit((m.fields, m.nbytes))
            for d in worker.ready():  # the newest scan only: a stale one is skipped
                if not d.ok:
                    event(log, logging.ERROR, "scan encoding failed", scan_id=d.item[0].get("scan_id"),
                          error=f"{type(d.error).__name__}: {d.error}")
                    continue
                f = d.result
                pub_scan.publish(f, seq=f["scan_id"])
                event(log, logging.INFO, "net.scan published", scan_id=f["scan_id"], bytes=len(f["payload"]))
    finally:
        worker.close()
        rt.close()
        curve.stop_authenticator(ctx)
    return 0
