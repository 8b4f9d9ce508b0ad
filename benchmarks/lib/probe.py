"""Stand-in ends of the streamer for tests and benchmarks, run as separate processes.

``python -m benchmarks.lib.probe ROLE [options]``:

* ``sensor``: publish ``sensor.bodies`` from a skeleton file (the sensor's skeleton-file reader)
  at its recorded rate, looping, each message stamped with the wall clock at publish.
* ``rigger``: publish a body model on ``scan.body`` (latched): the MakeHuman demo person skinned
  to the 25 Kinect joints with a scan-sized texture (:func:`bodycast.demo_person.scan_like`).
* ``fanout``: ``--count`` light receivers of net.skeleton in one process, raw frames checked by
  transport sequence and the codec's CRC, nothing decoded in Python (bench fanout).
* ``receiver``: subscribe ``net.scan`` and ``net.skeleton``, decode both (bodycast.scancodec,
  bodycast.skelcodec) and write a JSON report: when the scan decoded, when the first pose was
  animated after it, and per skeleton frame the latency from the sensor's stamp to the decoded
  pose (same clock: one host, or network namespaces of one host), with the per-hop breakdown when
  the streamer sends ``hop_ns`` (``--pose``: the viewer's pose step too). Over bad links its
  net.skeleton connections reconnect when the link goes silent (:func:`bodycast.bus.link_hook`) and a gap asks
  the streamer for a keyframe at once (:func:`bodycast.bus.request_keyframe`), as a viewer should.

CURVE for the receiver: ``--curve-secret`` (its pair) and ``--curve-server`` (streamer's key).
"""
from __future__ import annotations

import argparse
import gc
import json
import sys
import time
from types import SimpleNamespace

from concurrent.futures import ThreadPoolExecutor

import zmq

from bodycast import curve, demo_person, scancodec, skelcodec
from bodycast.bus import RECEIVER_RCVBUF, Bus, link_hook, receiver_hook, request_keyframe
from bodycast.drops import DropCounter
from bodycast.skeleton_file import load_recording


def _sensor(a) -> int:
    frames = load_recording(a.input)
    bus = Bus("sensor")
    pub = bus.publisher("sensor.bodies")
    time.sleep(a.warmup_s)
    period = 1.0 / a.rate_hz
    n, t_next = 0, time.perf_counter()
    end = time.monotonic() + a.duration_s if a.duration_s > 0 else float("inf")
    while (a.frames <= 0 or n < a.frames) and time.monotonic() < end:
        _, bodies = frames[n % len(frames)]
        pub.publish({"bodies": bodies}, seq=n, stamp_ns=time.time_ns())
        n += 1
        bus.poll(0)
        t_next += period
        while (left := t_next - time.perf_counter()) > 0:
            bus.poll(min(left, 0.005) * 1000)
    time.sleep(0.3)
    bus.close()
    print(json.dumps({"sent": n}))
    return 0


def _rigger(a) -> int:
    model = demo_person.scan_like(a.scan_id, a.texture_px)
    bus = Bus("rigger")
    pub = bus.publisher("scan.body")
    time.sleep(a.warmup_s)
    t0 = time.time_ns()
    n = pub.publish(model.to_msg(), seq=a.scan_id, stamp_ns=t0)
    print(json.dumps({"published_wall_ns": t0, "scan_id": a.scan_id, "bytes": n}), flush=True)
    end = time.monotonic() + a.duration_s
    while time.monotonic() < end:
        bus.poll(50)
    bus.close()
    return 0


#: The hops of a skeleton frame from the sensor's stamp to the receiver's pose, in order (the
#: streamer's hop_ns stamps, the net.skeleton message's own, and the receiver's clock).
HOPS = ("sensor_wait", "sensor_serialize", "socket_sensor_streamer", "streamer_bus_decode", "streamer_encode",
        "streamer_publish", "socket_streamer_receiver", "receiver_bus_decode", "receiver_skelcodec_decode", "pose")


def _hops(hops: dict, m, hop: list, t_loop: int, t_decoded: int) -> None:
    """One frame's hop durations (ms) from the streamer's ``hop_ns`` = [sensor serialize (ns),
    sensor send wall, streamer receive wall, streamer loop wall, streamer encoded wall]."""
    ser, s_send, st_recv, st_loop, st_enc = hop[:5]
    net = m.transport["wall_ns"]
    for k, v in (("sensor_wait", s_send - m.header["stamp_ns"] - ser), ("sensor_serialize", ser),
                 ("socket_sensor_streamer", st_recv - s_send), ("streamer_bus_decode", st_loop - st_recv),
                 ("streamer_encode", st_enc - st_loop), ("streamer_publish", net - st_enc),
                 ("socket_streamer_receiver", m.recv_wall_ns - net), ("receiver_bus_decode", t_loop - m.recv_wall_ns),
                 ("receiver_skelcodec_decode", t_decoded - t_loop)):
        hops[k].append(v / 1e6)


def _receiver(a) -> int:
    hook = None
    if a.curve_secret:
        hook, _ = curve.from_config(SimpleNamespace(curve_secret=a.curve_secret, curve_server=a.curve_server),
                                   zmq.Context.instance(), "receiver", "client")
    bus = Bus("viewer", hook=receiver_hook(hook, a.rcvbuf))
    bus.subscribe("net.scan")
    # net.skeleton on a bus of its own: its connections notice a dead link and reconnect (the
    # scan's do not, so a cut never makes the latched scan come again)
    sbus = Bus("viewer", hook=receiver_hook(link_hook(hook, a.reconnect_ms), a.rcvbuf)) if a.reconnect_ms > 0 else bus
    sbus.subscribe("net.skeleton", two_paths=not a.one_path)
    dec = skelcodec.Decoder()
    drops = DropCounter()
    rep = {"scan_decoded_wall_ns": None, "scan_id": None, "scan_bytes": None, "first_pose_wall_ns": None,
           "latency_ms": [], "hop_ms": [], "upstream_ms": [], "decode_ms": [], "stamp_ns": [], "decoded": 0, "payload_bytes": 0,
           "seqs": []}
    end = time.monotonic() + a.duration_s
    model = None
    pool = ThreadPoolExecutor(1)  # the scan decodes off the loop (DracoPy releases the GIL)
    job = None

    def decode_scan(codec_name, payload, scan_id):
        mdl = scancodec.decode(codec_name, payload, scan_id)
        return mdl, time.time_ns(), len(payload)

    posing = None
    waited, asked = 0, 0.0
    rep["keyframe_requests"] = 0
    hops: dict = {k: [] for k in HOPS}
    rep["latency_posed_ms"] = []
    if a.pose:
        from bodycast import bone_frames
        posing = bone_frames.bone_matrices
    gc.freeze()  # start-up objects out of the collector's way (shorter GC pauses per frame)
    while time.monotonic() < end and (a.frames <= 0 or rep["decoded"] < a.frames):
        if job is not None and job.done():
            try:
                model, t_done, nbytes = job.result()
                rep["scan_decoded_wall_ns"], rep["scan_id"], rep["scan_bytes"] = t_done, model.scan_id, nbytes
                rep["first_pose_wall_ns"] = None
            except scancodec.ScanCodecError as e:
                drops.drop("net.scan", e.reason, e.detail)
            job = None
        msgs = sbus.poll(5 if job is not None else 20)
        if sbus is not bus:
            msgs += bus.poll(0)
        t_loop = time.time_ns()  # the bus has read, checked and unpacked them
        for m in msgs:
            if m.topic == "net.scan":
                job = pool.submit(decode_scan, m["codec"], m["payload"], m["scan_id"])
            else:
                try:
                    d = dec.decode(m["payload"])
                except skelcodec.CorruptFrame as e:
                    drops.drop("net.skeleton", e.reason, e.detail)
                    continue
                if d is None:  # a gap: ask for a keyframe now rather than wait for the next one
                    lost = dec.waiting["gap"] + dec.waiting["no_keyframe"]
                    if a.keyframe_requests and lost > waited and time.monotonic() - asked >= 0.25:
                        request_keyframe(sbus.subs["net.skeleton"])
                        asked = time.monotonic()
                        rep["keyframe_requests"] += 1
                    waited = lost
                    continue
                if d.get("gone"):
                    continue
                now = time.time_ns()
                if posing is not None:  # the viewer's pose step
                    posing(d["position_m"], d["orientation_xyzw"], d["has_orientation"])
                    t_posed = time.time_ns()
                    rep["latency_posed_ms"].append((t_posed - m.header["stamp_ns"]) / 1e6)
                    hops["pose"].append((t_posed - now) / 1e6)
                hop = m.fields.get("hop_ns")
                if hop and len(hop) >= 5:
                    _hops(hops, m, hop, t_loop, now)
                rep["decoded"] += 1
                rep["payload_bytes"] += len(m["payload"])
                rep["latency_ms"].append((now - m.header["stamp_ns"]) / 1e6)
                rep["hop_ms"].append((m.recv_wall_ns - m.transport["wall_ns"]) / 1e6)
                rep["upstream_ms"].append((m.transport["wall_ns"] - m.header["stamp_ns"]) / 1e6)
                rep["decode_ms"].append((now - m.recv_wall_ns) / 1e6)
                rep["stamp_ns"].append(m.header["stamp_ns"])
                rep["seqs"].append(m.header["seq"])
                if model is not None and rep["first_pose_wall_ns"] is None:
                    rep["first_pose_wall_ns"] = now
    pool.shutdown(wait=False)
    rep["hops_ms"] = {k: v for k, v in hops.items() if v}
    rep["waiting"] = dict(dec.waiting)
    rep["drops"] = {}
    buses = [bus] if sbus is bus else [bus, sbus]
    for src in [b.drops.by_reason() for b in buses] + [drops.by_reason()]:  # bus (envelope) and codec reasons
        for topic, reasons in src.items():
            rep["drops"].setdefault(topic, {}).update(reasons)
    rep["gaps"] = {k: st.gaps for b in buses for k, st in b.stats.items()}
    sc = bus.stats.get("net.scan")
    rep["scan_messages"] = (sc.messages + sc.duplicates) if sc else 0  # every copy that crossed the link
    for b in buses:
        b.close()
    txt = json.dumps(rep)
    if a.out:
        with open(a.out, "w") as f:
            f.write(txt)
    else:
        print(txt)
    return 0


def _fanout(a) -> int:
    """``count`` light receivers of net.skeleton in one process: one SUB socket each (connected to
    the ``--endpoints`` round-robin, one or two paths), raw frames only. Per message: the transport
    frame's sequence (duplicates of the second path dropped by the bus's rule, gaps counted), the
    codec frame's framing and CRC (:func:`bodycast.skelcodec.peek`: ``zlib.crc32``, no decoding)
    and the latency from the sensor stamp and from the streamer's send. Everything per message is
    C-speed (libzmq, msgpack, zlib) but the loop and a header check, so 1000 of them on a small
    machine measure the relays, not themselves. Counts frames whose transport sequence is in
    ``[first, last]``; stops when every socket has the last or at the deadline."""
    import msgpack

    from bodycast import registry
    from bodycast.latch import is_repeat
    from bodycast.schema import header_fields

    topic = registry.load().topic("net.skeleton")
    stamp_at = header_fields().index("stamp_ns")
    ctx = zmq.Context(1)
    ctx.setsockopt(zmq.MAX_SOCKETS, 2 * a.count + 64)
    eps = [e for e in a.endpoints.split(",") if e]
    socks = []
    poller = zmq.Poller()
    for i in range(a.count):
        s = ctx.socket(zmq.SUB)
        s.setsockopt(zmq.RCVHWM, 10_000)
        s.setsockopt(zmq.LINGER, 0)
        s.setsockopt(zmq.SUBSCRIBE, b"net.skeleton")
        s.connect(eps[i % len(eps)])
        if not a.one_path:
            s.connect(registry.alt_endpoint(topic, eps[i % len(eps)]))
        socks.append(s)
        poller.register(s, zmq.POLLIN)
    index = {s: i for i, s in enumerate(socks)}
    print("ready", flush=True)
    last = [(-1, 0)] * a.count  # per receiver: newest (tseq, pub_wall_ns)
    got = [0] * a.count  # frames in [first, last] received
    done = [False] * a.count
    gaps = dups = bad = 0
    lat: list[float] = []
    tree: list[float] = []
    left = a.count
    unpack, peek, Corrupt, NOBLOCK, Again = msgpack.unpackb, skelcodec.peek, skelcodec.CorruptFrame, zmq.NOBLOCK, zmq.Again
    end = time.monotonic() + a.duration_s
    while left and time.monotonic() < end:
        for sock, _ in poller.poll(50):
            i = index[sock]
            while True:
                try:
                    frames = sock.recv_multipart(NOBLOCK)
                except Again:
                    break
                now = time.time_ns()
                try:
                    tseq, _, wall = unpack(frames[1])
                    body = unpack(frames[2])
                    p = body["payload"]
                    stamp = body["header"][stamp_at]
                except Exception:
                    bad += 1
                    continue
                lt, lw = last[i]
                if is_repeat(tseq, wall, lt, lw):
                    dups += 1
                    continue
                if lt >= 0 and tseq > lt + 1:
                    gaps += tseq - lt - 1
                last[i] = (tseq, wall)
                try:
                    peek(p)  # framing and CRC, no decoding
                except Corrupt:
                    bad += 1
                    continue
                if a.first <= tseq <= a.last:
                    got[i] += 1
                    lat.append((now - stamp) / 1e6)
                    tree.append((now - wall) / 1e6)
                if tseq >= a.last and not done[i]:
                    done[i] = True
                    left -= 1
    rep = {"receivers": a.count, "received": got, "latency_ms": lat, "tree_ms": tree, "corrupt": bad,
           "duplicates": dups, "gaps": gaps}
    for s in socks:
        s.close()
    ctx.term()
    with open(a.out, "w") as f:
        json.dump(rep, f)
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.lib.probe")
    sub = p.add_subparsers(dest="role", required=True)
    s = sub.add_parser("sensor")
    s.add_argument("--input", required=True)
    s.add_argument("--rate-hz", type=float, default=30.0)
    s.add_argument("--frames", type=int, default=0)
    s.add_argument("--duration-s", type=float, default=0)
    s.add_argument("--warmup-s", type=float, default=0.5)
    r = sub.add_parser("rigger")
    r.add_argument("--scan-id", type=int, default=1)
    r.add_argument("--texture-px", type=int, default=1024)
    r.add_argument("--duration-s", type=float, default=10)
    r.add_argument("--warmup-s", type=float, default=0.5)
    v = sub.add_parser("receiver")
    v.add_argument("--frames", type=int, default=0)
    v.add_argument("--duration-s", type=float, default=10)
    v.add_argument("--out", default="")
    v.add_argument("--curve-secret", default="")
    v.add_argument("--curve-server", default="")
    v.add_argument("--rcvbuf", type=int, default=RECEIVER_RCVBUF, help="SO_RCVBUF of its sockets (0 = default)")
    v.add_argument("--one-path", action="store_true", help="connect net.skeleton's main endpoint only")
    v.add_argument("--pose", action="store_true", help="run the viewer's pose step (bodycast.bone_frames) on every frame")
    v.add_argument("--no-keyframe-requests", dest="keyframe_requests", action="store_false",
                   help="after a gap, wait for the next scheduled keyframe instead of asking for one")
    v.add_argument("--reconnect-ms", type=int, default=1000,
                   help="net.skeleton: drop a connection silent this long and reconnect (0 = TCP's own timers)")
    f = sub.add_parser("fanout")
    f.add_argument("--count", type=int, default=25)
    f.add_argument("--endpoints", required=True, help="comma-separated net.skeleton endpoints (relays)")
    f.add_argument("--first", type=int, default=1, help="first transport sequence number counted")
    f.add_argument("--last", type=int, default=300, help="last transport sequence number counted")
    f.add_argument("--duration-s", type=float, default=30)
    f.add_argument("--out", required=True)
    f.add_argument("--one-path", action="store_true")
    a = p.parse_args(argv)
    return {"sensor": _sensor, "rigger": _rigger, "receiver": _receiver, "fanout": _fanout}[a.role](a)


if __name__ == "__main__":
    sys.exit(main())
