"""``bodycast tap``: watch a running system without disturbing it — Prometheus, Foxglove, Rerun.

The tap is one more receiver (Runtime ``tap``): it subscribes to every registry topic (or
``--topics``) and serves what it sees in one or more ways, any combination in one process:

* ``--prometheus PORT``: ``http://ADDR:PORT/metrics`` (prometheus_client, below).
* ``--foxglove PORT``: a Foxglove WebSocket server (``foxglove-sdk``) at ``ws://ADDR:PORT``:
  every topic republished in Foxglove's schemas (:mod:`bodycast.foxglove_map`: images with their
  camera calibration, skeletons and meshes as scene updates, the animated body, frame
  transforms, each topic's header and counters as JSON). Open it in Foxglove with "Open
  connection" -> ``ws://HOST:PORT`` and the layout ``docs/foxglove-layout.json``. A client that
  subscribes late gets the last transform, calibration and body model again.
* ``--rerun`` (a gRPC server on ADDR:``--rerun-port``, default 9876: ``rerun --connect
  rerun+http://HOST:9876/proxy``; it keeps up to 1 GiB for viewers that connect late),
  ``--rerun-connect URL`` (push to a running viewer) and / or ``--rerun-save FILE.rrd`` (written
  as it goes, without the footer index: ``rerun rrd optimize`` adds one): the same content as
  Rerun entities (:mod:`bodycast.rerun_map`) on the ``sensor_time`` timeline.

Not disturbing the system: the tap only *watches* (``watch=True`` subscriptions, the empty
prefix, :mod:`bodycast.latch`): it sees every message that flows but asks for nothing, so a topic
built on demand (registry ``on_demand``: the segmenter meshes scan.view only for a consumer such
as the viewer's compare mode) is not built for the tap. ``--demand TOPIC`` makes the tap a
consumer of those topics (then the segmenter meshes at 30 Hz for it). Publishers never wait for a
subscriber (ZeroMQ PUB drops at the high-water mark), so a tap that stalls or dies costs the
pipeline nothing. With Foxglove or Rerun on, the large per-frame topics (images, scan views,
truth) are subscribed ``latest_only``: when the tap falls behind it takes the newest and counts
the ones it skipped (``superseded``); meshes are limited to ``--mesh-hz`` per stream
(``skipped.mesh_rate``); image and mesh topics nobody has subscribed to in Foxglove are not
converted for it (``skipped.no_subscriber``); a message that does not convert is a counted drop
(``unmappable``). ``bodycast health tap --json`` shows all of it per topic; Foxglove's own
per-client queue drops the oldest message for a client that reads too slowly.

Prometheus metrics, all labelled ``topic`` (sizes are serialized bytes that crossed the socket):

* ``bodycast_topic_messages_total``: messages received, including ones then dropped as invalid
  (latched re-sends already seen are not counted).
* ``bodycast_topic_bytes_total``: serialized bytes of those messages.
* ``bodycast_topic_sequence_gaps_total``: messages missing from the transport sequence.
* ``bodycast_topic_dropped_total{reason}``: invalid messages dropped (bodycast.drops reasons).
* ``bodycast_topic_latency_seconds``: histogram of receive wall time minus the header's
  ``stamp_ns`` (capture-to-here; meaningless for replayed recordings, whose stamps are old).
* ``bodycast_topic_transport_latency_seconds``: histogram of receive wall time minus the last
  hop's publish wall time (the socket alone).
"""
from __future__ import annotations

import sys
from collections import Counter

import zmq
from prometheus_client import CollectorRegistry, Counter as PromCounter, Histogram, start_http_server

from . import config, curve, registry
from .arguments import words
from .scene import DEFAULT_MESH_HZ, mesh_hz_arg
from .service import Runtime

DESCRIPTION = __doc__
BUCKETS = (0.0001, 0.00025, 0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0)
#: per-frame topics a viewer only needs the newest of (taken latest_only when Foxglove / Rerun are on)
HEAVY = ("sensor.color", "sensor.depth", "sensor.body_index", "sensor.truth", "scan.view")
#: topics whose conversion Foxglove may skip while nobody is subscribed to their channels (the
#: others keep state — calibration, the skeleton decoder, the body model — or are latched, whose
#: last message a client that subscribes later is sent again)
SKIPPABLE = HEAVY


#: the common settings, and a CURVE client's for an encrypted streamer (BODYCAST_TAP_CURVE_*)
SETTINGS = [*config.COMMON, *config.scoped("tap", curve.client_settings("the tap"))]


def add_arguments(p):
    p.add_argument("--prometheus", type=int, metavar="PORT", help="HTTP port for /metrics")
    p.add_argument("--foxglove", type=int, metavar="PORT", help="Foxglove WebSocket server port (ws://ADDR:PORT)")
    p.add_argument("--rerun", action="store_true", help="serve a Rerun gRPC stream on --rerun-port")
    p.add_argument("--rerun-port", type=int, default=9876, metavar="PORT", help="port of --rerun's gRPC server")
    p.add_argument("--rerun-connect", metavar="URL", help="push to a running Rerun viewer, e.g. rerun+http://HOST:9876/proxy")
    p.add_argument("--rerun-save", metavar="FILE.rrd", help="write a Rerun recording of what the tap sees")
    p.add_argument("--mesh-hz", type=mesh_hz_arg, default=DEFAULT_MESH_HZ, metavar="HZ",
                   help="Foxglove / Rerun: meshes per second per mesh stream (0 = all)")
    p.add_argument("--addr", default="127.0.0.1", help="address to serve on (0.0.0.0 in containers)")
    p.add_argument("--topics", nargs="+", metavar="T", help="topics to tap, apart or in one argument split by spaces or commas (default: all)")
    p.add_argument("--demand", nargs="+", metavar="T", default=[],
                   help="topics the tap asks for, as a consumer: an on-demand topic (scan.view) is built for it "
                        "(default: none, the tap only watches what flows)")
    config.add_flags(p, SETTINGS)


class Metrics:
    """Prometheus metrics fed from a Bus's stats and drop counter (call :meth:`update` after polls)."""

    def __init__(self, reg: CollectorRegistry | None = None):
        self.registry = reg or CollectorRegistry()
        r = self.registry
        self.messages = PromCounter("bodycast_topic_messages", "messages received (serialized, incl. dropped)", ["topic"], registry=r)
        self.bytes = PromCounter("bodycast_topic_bytes", "serialized bytes received, all frames", ["topic"], registry=r)
        self.gaps = PromCounter("bodycast_topic_sequence_gaps", "messages missing from the transport sequence", ["topic"], registry=r)
        self.dropped = PromCounter("bodycast_topic_dropped", "invalid messages dropped", ["topic", "reason"], registry=r)
        self.latency = Histogram("bodycast_topic_latency_seconds", "receive wall time - header stamp_ns", ["topic"],
                                 buckets=BUCKETS, registry=r)
        self.transport = Histogram("bodycast_topic_transport_latency_seconds", "receive wall time - last hop publish time",
                                   ["topic"], buckets=BUCKETS, registry=r)
        self._seen: dict = {}

    def _inc(self, counter, labels: tuple, total: int) -> None:
        key = (id(counter), labels)
        d = total - self._seen.get(key, 0)
        if d > 0:
            counter.labels(*labels).inc(d)
            self._seen[key] = total

    def update(self, bus, msgs) -> None:
        for name, st in bus.stats.items():
            self._inc(self.messages, (name,), st.messages)
            self._inc(self.bytes, (name,), st.bytes)
            self._inc(self.gaps, (name,), st.gaps)
        for (topic, reason), n in list(bus.drops.counts.items()):
            self._inc(self.dropped, (topic, reason), n)
        for m in msgs:
            self.latency.labels(m.topic).observe((m.recv_wall_ns - m.header["stamp_ns"]) / 1e9)
            self.transport.labels(m.topic).observe((m.recv_wall_ns - m.transport["wall_ns"]) / 1e9)


def counters(bus, topic: str) -> dict:
    """The tap's figures for one topic, as the ``meta`` channels carry them."""
    st = bus.stats.get(topic)
    if st is None:
        return {}
    return {"messages": st.messages, "bytes": st.bytes, "gaps": st.gaps, "duplicates": st.duplicates,
            "superseded": st.superseded, "dropped": bus.drops.total(topic)}


class FoxgloveTap:
    """A Foxglove WebSocket server fed by a Mapper; knows which channels clients subscribe to."""

    def __init__(self, addr: str, port: int, mesh_hz: float, drops):
        import foxglove

        from .foxglove_map import Mapper, Sink
        self.context = foxglove.Context()
        self.mapper = Mapper(mesh_hz=mesh_hz, drops=drops)
        self.sink = Sink(self.context)
        self.subscribed: Counter = Counter()  # channel name -> subscriptions (all clients)
        self.by_topic: dict[str, set] = {}  # bodycast topic -> the channels it fed so far
        self._resend: list[str] = []
        self.skipped: Counter = Counter()
        tap = self

        class Listener:  # called from the server's thread: only note things, the loop acts on them
            def on_subscribe(self, client, channel):
                tap.subscribed[channel.topic] += 1
                tap._resend.append(channel.topic)

            def on_unsubscribe(self, client, channel):
                tap.subscribed[channel.topic] = max(0, tap.subscribed[channel.topic] - 1)

        try:
            self.server = foxglove.start_server(name="bodycast", host=addr, port=port, context=self.context,
                                                server_listener=Listener())
        except RuntimeError as e:  # FoxgloveError: the port is taken, the address is wrong
            raise OSError(f"Foxglove server on {addr}:{port}: {e}") from None
        self.url = f"ws://{addr}:{self.server.port}"

    def wanted(self, topic: str) -> bool:
        chans = self.by_topic.get(topic)
        if topic not in SKIPPABLE or not chans:  # first message: map it, so its channels are advertised
            return True
        return any(self.subscribed[c] > 0 for c in chans)

    def handle(self, m, counts: dict) -> None:
        while self._resend:
            self.sink.resend(self._resend.pop())
        if not self.wanted(m.topic):
            self.skipped["no_subscriber"] += 1
            return
        anim = "/body/animated"  # posing the model is the dearest item: only while someone looks (or before it exists)
        self.mapper.scene.animate = anim not in self.sink.channels or self.subscribed[anim] > 0
        outs = self.mapper.map(m.topic, m.header, m.fields, counts)
        self.by_topic.setdefault(m.topic, set()).update(name for name, _, _ in outs if name != "/tf")
        self.sink.log(outs)

    def status(self) -> dict:
        return {"url": self.url, "subscriptions": sum(self.subscribed.values()), "channels": dict(self.sink.logged),
                "skipped": dict(self.skipped + self.mapper.scene.skipped)}

    def close(self) -> None:
        self.server.stop()


class RerunTap:
    """A Rerun recording stream (gRPC server, viewer connection and / or file) fed by a RerunSink."""

    def __init__(self, args, drops):
        import rerun as rr

        from .rerun_map import RerunSink, recording
        self.rec = recording()
        sinks, self.where = [], []
        if args.rerun_save:
            open(args.rerun_save, "ab").close()  # a bad path fails here, with the CLI's one line
            # no footer: a footer's chunk manifest grows in memory for as long as the tap runs
            sinks.append(rr.FileSink(args.rerun_save, write_footer=False))
            self.where.append(args.rerun_save)
        if args.rerun:
            server = rr.GrpcServerSink(bind_ip=args.addr, port=args.rerun_port)
            sinks.append(server)
            self.where.append(server.uri)
        if args.rerun_connect:
            sinks.append(rr.GrpcSink(args.rerun_connect))
            self.where.append(args.rerun_connect)
        self.rec.set_sinks(*sinks)  # one stream, every sink (set_sinks replaces, so all at once)
        self.sink = RerunSink(self.rec, mesh_hz=args.mesh_hz, drops=drops)

    def handle(self, m, counts: dict) -> None:
        self.sink.log(m.topic, m.header, m.fields, counts)

    def status(self) -> dict:
        return {"to": self.where, "entities": len(self.sink.logged), "logged": sum(self.sink.logged.values()),
                "skipped": dict(self.sink.scene.skipped)}

    def close(self) -> None:
        self.rec.flush()
        self.rec.disconnect()


def run(args) -> int:
    viz = args.foxglove is not None or args.rerun or args.rerun_save or args.rerun_connect
    if args.prometheus is None and not viz:
        print("bodycast tap: name at least one of --prometheus PORT, --foxglove PORT, --rerun, --rerun-save FILE, "
              "--rerun-connect URL", file=sys.stderr)
        return 2
    cfg = config.load(SETTINGS, args)
    reg = registry.load()
    topics = words(args.topics) or list(reg.topics)
    demand = words(args.demand)
    topics += [t for t in demand if t not in topics]
    bad = [t for t in topics if t not in reg.topics]
    if bad:
        print(f"bodycast tap: unknown topic(s) {', '.join(bad)}", file=sys.stderr)
        return 2
    hook, _ = curve.from_config(cfg, zmq.Context.instance(), "tap", "client")
    rt = Runtime("tap", cfg, hook=hook)
    metrics = fox = rer = None
    try:
        if args.prometheus is not None:
            metrics = Metrics()
            try:
                start_http_server(args.prometheus, addr=args.addr, registry=metrics.registry)
            except OSError as e:
                raise OSError(f"cannot serve on {args.addr}:{args.prometheus}: {e}") from None
        if args.foxglove is not None:
            fox = FoxgloveTap(args.addr, args.foxglove, args.mesh_hz, rt.bus.drops)
        if args.rerun or args.rerun_save or args.rerun_connect:
            rer = RerunTap(args, rt.bus.drops)
    except BaseException:
        if fox is not None:
            fox.close()
        rt.close()
        raise
    outputs = [o for o in (fox, rer) if o is not None]

    def status() -> dict:
        d = {"superseded": {t: st.superseded for t, st in rt.bus.stats.items() if st.superseded},
             "demand": demand}
        if metrics is not None:
            d["metrics"] = f"http://{args.addr}:{args.prometheus}/metrics"
        if fox is not None:
            d["foxglove"] = fox.status()
        if rer is not None:
            d["rerun"] = rer.status()
        return d
    rt.status_fn = status
    for t in topics:
        rt.bus.subscribe(t, latest_only=bool(outputs) and t in HEAVY, watch=t not in demand)
    if metrics is not None:
        for t in topics:  # every topic shows up at 0 before its first message
            metrics.messages.labels(t)
            metrics.bytes.labels(t)
            metrics.gaps.labels(t)
    where = ([f"http://{args.addr}:{args.prometheus}/metrics"] if metrics else []) + \
        ([fox.url] if fox else []) + (rer.where if rer else [])
    print(f"tap: serving {', '.join(where)} for {len(topics)} topics", file=sys.stderr, flush=True)
    watched = [t for t in topics if reg.topics[t].on_demand and t not in demand]
    if watched:
        print(f"tap: {', '.join(watched)} only watched: built only for a consumer (--demand {watched[0]} asks for it)",
              file=sys.stderr, flush=True)
    try:
        while rt.running:
            msgs = rt.bus.poll(100)
            if metrics is not None:
                metrics.update(rt.bus, msgs)
            for m in msgs:
                counts = counters(rt.bus, m.topic)
                for o in outputs:
                    try:
                        o.handle(m, counts)
                    except Exception as e:  # content no tool can show: counted, never fatal
                        rt.bus.drops.drop(m.topic, "unmappable", f"{type(e).__name__}: {e}")
    finally:
        for o in outputs:
            o.close()
        rt.close()
    return 0
