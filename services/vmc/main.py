"""bodycast vmc: entry point (reads config, wires the bus and a UDP socket, loops). The work is in
send.py, receive.py and the floor's bodycast.vmc (conversions) and bodycast.vmc_osc (messages).

``--send HOST:PORT``: subscribes what a receiver gets (``input=net``: net.skeleton decoded with
bodycast.skelcodec, net.scan for the bind pose) or the sender host's own topics (``input=local``:
sensor.bodies, scan.body) and sends one VMC bundle per skeleton frame over UDP.
``--receive PORT``: listens for a VMC performer and publishes sensor.bodies in the sensor's place
(same topic, port and schema).
"""
from __future__ import annotations

import logging
import time

import zmq

from bodycast import curve, vmc
from bodycast.config import COMMON, Setting, add_flags, load, scoped
from bodycast.bus import receiver_hook
from bodycast.log import event
from bodycast.service import Runtime

from .receive import Receiver, udp_listener
from .send import Sender, parse_target, udp_socket

SETTINGS = [
    *COMMON,
    *scoped("vmc", [
        Setting("send", "", "send VMC to this HOST:PORT (a VMC receiver: VSeeFace, EVMC4U in Unity...; commonly port 39539)"),
        Setting("receive", 0, "listen for a VMC performer on this UDP port (commonly 39539) and publish sensor.bodies", int),
        Setting("receive_bind", "127.0.0.1", "address the UDP port is bound on (0.0.0.0: a phone or another host on the LAN)"),
        Setting("input", "net", "what --send reads: net (net.skeleton and net.scan, on a receiver host) or local (sensor.bodies and scan.body, on the sender host)", choices=("net", "local")),
        Setting("origin_m", "0,-1.0,2.5", "camera-space point (x,y,z metres) that is the VMC world's origin: the floor spot in front of the camera"),
        Setting("skeleton", "model", "bone lengths of the T-pose rest skeleton: model (the body model's, once one arrives; the default body until then), default, or performer (--receive: the performer's bone positions)", choices=("model", "default", "performer")),
        Setting("bone_positions", "rest", "--send: local bone positions sent: rest (the rest skeleton's, what avatar apps expect) or measured (the joints as seen)", choices=("rest", "measured")),
        Setting("rate_hz", 30.0, "--receive: a performer that never sends /VMC/Ext/T gets a frame published this often; empty bodies at this rate while none is sending", float),
        Setting("orientations", True, "--receive: publish Kinect-convention joint orientations from the performer's rotations (its rolls reach the avatar where bodycast trusts Kinect's), else positions only", bool),
        Setting("lost_s", 1.0, "--receive: a performer silent this long is gone (empty bodies; the next one gets a new tracking id), seconds", float),
        *curve.client_settings("the vmc sender (input=net)"),
    ]),
]


def add_arguments(p):
    add_flags(p, SETTINGS)


def _check(cfg):
    if bool(cfg.send) == bool(cfg.receive):
        raise SystemExit("bodycast vmc: give one of --send HOST:PORT or --receive PORT")
    if cfg.receive and not 0 < cfg.receive < 65536:
        raise SystemExit(f"bodycast vmc: --receive {cfg.receive}: not a UDP port")
    if cfg.skeleton == "performer" and cfg.send:
        raise SystemExit("bodycast vmc: --skeleton performer is for --receive")
    if cfg.rate_hz <= 0 or cfg.lost_s <= 0:
        raise SystemExit("bodycast vmc: --rate-hz and --lost-s must be positive")


def run(args) -> int:
    cfg = load(SETTINGS, args)
    _check(cfg)
    origin = vmc.parse_origin(cfg.origin_m)
    target = parse_target(cfg.send) if cfg.send else None
    ctx = zmq.Context.instance()
    net = bool(target) and cfg.input == "net"
    hook, _ = curve.from_config(cfg, ctx, "vmc", "client") if net else (None, None)
    rt = None  # drops go to the runtime bus's counter, made next
    drops = (lambda topic, reason, detail="": rt.bus.drops.drop(topic, reason, detail))
    work = (Sender(drops, origin, cfg.bone_positions, cfg.skeleton) if target else
            Receiver(drops, origin, cfg.skeleton, cfg.rate_hz, cfg.lost_s, cfg.orientations))
    rt = Runtime("vmc", cfg, ctx=ctx, hook=receiver_hook(hook) if net else None, status=work.status)
    try:
        return _send(rt, work, net, target) if target else _receive(rt, work, cfg)
    finally:
        rt.close()


def _send(rt, sender: Sender, net: bool, target) -> int:
    sock, addr = udp_socket(*target)
    rt.bus.subscribe("net.scan" if net else "scan.body")
    if net:
        rt.bus.subscribe("net.skeleton", two_paths=True)
    else:
        rt.bus.subscribe("sensor.bodies")
    event(rt.log, logging.INFO, "sending VMC", to=f"{target[0]}:{target[1]}", input="net" if net else "local")
    try:
        _send_loop(rt, sender, sock, addr)
    finally:
        sock.close()
    return 0


def _send_loop(rt, sender: Sender, sock, addr) -> None:
    while rt.running:
        for m in rt.bus.poll(100):
            dgram = sender.on_message(m, time.monotonic())
            if dgram is None:
                continue
            try:
                sock.sendto(dgram, addr)
            except OSError as e:  # no route, a full buffer, an ICMP refusal: the next frame tries again
                rt.bus.drops.drop("vmc.out", "send_failed", f"{type(e).__name__}: {e}")


def _receive(rt, recv: Receiver, cfg) -> int:
    bus = rt.bus
    try:
        pub = bus.publisher("sensor.bodies")
    except zmq.ZMQError as e:
        if e.errno == zmq.EADDRINUSE:
            raise SystemExit("bodycast vmc: sensor.bodies is already published on this host (a sensor with bodies, "
                             "or pose, runs: the VMC performer stands in for them)") from None
        raise
    if cfg.skeleton == "model":
        bus.subscribe("scan.body")
    sock = udp_listener(cfg.receive_bind, cfg.receive)
    bus.add_handler(sock, lambda: recv.read(sock, time.monotonic()))
    event(rt.log, logging.INFO, "receiving VMC", bind=cfg.receive_bind, port=cfg.receive)
    seq, next_empty = 0, 0.0
    while rt.running:
        for m in bus.poll(1000 * recv.period_s):  # wakes at once for a datagram, else once a period
            recv.on_model(m)
        now = time.monotonic()
        if recv.due(now):
            body = recv.body()
            if body is None:
                continue
            seq += 1
            pub.publish({"bodies": [body]}, seq, time.time_ns(), "kinect_camera")
        elif recv.idle_for(now) > cfg.lost_s and now >= next_empty:  # nobody performs: the sensor's empty frames
            seq += 1
            pub.publish({"bodies": []}, seq, time.time_ns(), "kinect_camera")
            next_empty = now + recv.period_s
    return 0
