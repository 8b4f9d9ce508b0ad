"""``bodycast topic list | hz TOPIC | bw TOPIC | echo TOPIC``: inspect a running system.

Like ``ros2 topic``. Sizes are the serialized bytes of all frames that crossed the socket
(topic, transport, msgpack body and array buffers: ``Subscription`` stats), not decoded sizes.

* ``list``: every registry topic with publisher, expected rate, latched, endpoint; probes each
  for ``--probe`` seconds (default 1) to say whether it is live and its measured rate.
* ``hz TOPIC`` / ``bw TOPIC``: one line per ``--window`` seconds (default 1). The rate is
  1 / mean inter-arrival time of the messages that arrived in the window; bandwidth is the
  bytes of those messages over the same intervals (= mean size x rate). ``--duration S`` /
  ``--count N`` (windows) end it, ``--json`` prints one JSON object per line.
* ``echo TOPIC``: header and fields of each message (arrays as dtype, shape, min, max; bytes as
  their length). ``--once`` exits after one message, ``--timeout S`` gives up (exit 1).

``list``, ``hz`` and ``bw`` only *watch* (``watch=True`` subscriptions, :mod:`bodycast.latch`):
they measure what flows and ask for nothing, so a topic built on demand (registry ``on_demand``:
scan.view, meshed only for a consumer) is not built for them; ``hz|bw --demand`` subscribes as
a consumer, to measure what its producer makes when asked. ``echo`` is a consumer: it wants a
message.
"""
from __future__ import annotations

import json
import sys
import time

import numpy as np

from . import config, registry
from .bus import Bus

DESCRIPTION = __doc__


def add_arguments(p):
    sub = p.add_subparsers(dest="cmd", required=True, metavar="list|hz|bw|echo")
    note = "Sizes are serialized bytes of all frames that crossed the socket."
    lp = sub.add_parser("list", help="registry topics, live or not, measured rate",
                        description="Registry topics with publisher, expected rate, latched, endpoint; probes "
                                    "each to say whether it is live and its measured rate.")
    lp.add_argument("--probe", type=float, default=1.0, metavar="S", help="seconds to listen to every topic")
    lp.add_argument("--json", action="store_true")
    for name, what in (("hz", "message rate"), ("bw", "bandwidth (serialized bytes on the socket)")):
        sp = sub.add_parser(name, help=f"{what} of one topic, per window",
                            description=f"{what} of one topic, one line per window. {note}")
        sp.add_argument("topic")
        sp.add_argument("--window", type=float, default=1.0, metavar="S", help="seconds per output line")
        sp.add_argument("--duration", type=float, default=0.0, metavar="S", help="stop after S seconds")
        sp.add_argument("--count", type=int, default=0, metavar="N", help="stop after N windows")
        sp.add_argument("--json", action="store_true", help="one JSON object per window")
        sp.add_argument("--demand", action="store_true",
                        help="subscribe as a consumer: an on-demand topic (scan.view) is built for this command")
    ep = sub.add_parser("echo", help="print messages of one topic",
                        description="Header and fields of each message (arrays as dtype/shape/min/max, bytes as "
                                    f"their length). {note}")
    ep.add_argument("topic")
    ep.add_argument("--once", action="store_true", help="exit after one message")
    ep.add_argument("--count", type=int, default=0, metavar="N", help="exit after N messages")
    ep.add_argument("--timeout", type=float, default=0.0, metavar="S", help="give up after S seconds without one (exit 1)")
    for sp in sub.choices.values():
        config.add_flags(sp, config.COMMON)


def network(args) -> registry.Network:
    """The endpoints the flags (over env) name, as a Runtime resolves them for services."""
    return registry.Network.from_env().configured(config.load(config.COMMON, args))


# ---------------------------------------------------------------- rate windows


class Window:
    """Inter-arrival statistics of the messages received in one window."""

    def __init__(self, prev_t: float | None):
        self.prev_t = prev_t  # receive time (monotonic s) of the last message before this window
        self.intervals: list[float] = []
        self.sizes: list[int] = []  # bytes of the messages that closed an interval
        self.messages = 0
        self.bytes = 0

    def add(self, t: float, nbytes: int) -> None:
        self.messages += 1
        self.bytes += nbytes
        if self.prev_t is not None:
            self.intervals.append(t - self.prev_t)
            self.sizes.append(nbytes)
        self.prev_t = t

    def result(self, topic: str, window_s: float) -> dict:
        iv = np.array(self.intervals)
        span = float(iv.sum()) if iv.size else 0.0
        d = {"topic": topic, "window_s": window_s, "messages": self.messages, "bytes": self.bytes,
             "intervals": int(iv.size), "span_s": round(span, 6),
             "rate_hz": round(iv.size / span, 4) if span > 0 else 0.0,
             "bytes_per_s": round(sum(self.sizes) / span, 1) if span > 0 else 0.0,
             "mean_bytes": round(self.bytes / self.messages, 1) if self.messages else 0.0}
        if iv.size:
            d.update(min_s=round(float(iv.min()), 6), max_s=round(float(iv.max()), 6), std_s=round(float(iv.std()), 6))
        if self.sizes:
            d.update(min_bytes=min(self.sizes), max_bytes=max(self.sizes))
        return d


def _recv_sizes(sub, bus, timeout_ms: float) -> list[tuple[float, int]]:
    """(receive time, serialized bytes) of every message that arrived, valid or not."""
    before_n, before_b = sub.stats.messages, sub.stats.bytes
    bus.poll(timeout_ms)
    n, b = sub.stats.messages - before_n, sub.stats.bytes - before_b
    if n == 0:
        return []
    t = time.monotonic()
    return [(t, b // n + (1 if i < b % n else 0)) for i in range(n)] if n > 1 else [(t, b)]


def measure(args, kind: str) -> int:
    reg = registry.load()
    if args.topic not in reg.topics:
        print(f"bodycast topic {kind}: unknown topic {args.topic!r}", file=sys.stderr)
        return 2
    if reg.topics[args.topic].on_demand and not args.demand:
        print(f"{args.topic} is built on demand and this only watches: it counts what flows "
              "(--demand asks for it)", file=sys.stderr, flush=True)
    bus = Bus("topic", net=args.net)
    sub = bus.subscribe(args.topic, validate=False, watch=not args.demand)
    start = time.monotonic()
    windows = 0
    prev_t = None
    try:
        while True:
            w = Window(prev_t)
            w_end = time.monotonic() + args.window
            while (left := w_end - time.monotonic()) > 0:
                for t, n in _recv_sizes(sub, bus, left * 1000):
                    w.add(t, n)
            prev_t = w.prev_t
            windows += 1
            d = w.result(args.topic, args.window)
            if args.json:
                print(json.dumps(d), flush=True)
            elif kind == "hz":
                extra = f"  min {d['min_s'] * 1e3:.2f} ms  max {d['max_s'] * 1e3:.2f} ms  std {d['std_s'] * 1e3:.2f} ms" \
                    if "min_s" in d else ""
                print(f"{args.topic}: average rate {d['rate_hz']:.3f} Hz ({d['messages']} msgs){extra}", flush=True)
            else:
                print(f"{args.topic}: {d['bytes_per_s'] / 1e3:.2f} kB/s  mean {d['mean_bytes']:.0f} B/msg "
                      f"({d['messages']} msgs, serialized bytes)", flush=True)
            if (args.count and windows >= args.count) or (args.duration and time.monotonic() - start >= args.duration - 1e-3):
                return 0
    finally:
        bus.close()


# ---------------------------------------------------------------- list


def list_topics(args) -> int:
    reg = registry.load()
    bus = Bus("topic", net=args.net)
    subs = {name: bus.subscribe(name, validate=False, watch=True) for name in reg.topics}
    times: dict[str, list[float]] = {name: [] for name in reg.topics}
    end = time.monotonic() + args.probe
    while (left := end - time.monotonic()) > 0:
        before = {n: s.stats.messages for n, s in subs.items()}
        bus.poll(left * 1000)
        now = time.monotonic()
        for n, s in subs.items():
            times[n] += [now] * (s.stats.messages - before[n])
    rows = []
    for name, t in reg.topics.items():
        ts = times[name]
        rate = (len(ts) - 1) / (ts[-1] - ts[0]) if len(ts) > 1 and ts[-1] > ts[0] else 0.0
        rows.append({"topic": name, "schema": t.schema, "publisher": t.publisher, "rate_hz": t.rate_hz,
                     "latched": t.latched, "endpoint": subs[name].endpoint, "live": bool(ts),
                     "messages": len(ts), "measured_hz": round(rate, 2),
                     "drops": bus.drops.total(name)})
    bus.close()
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    w = max(len(r["topic"]) for r in rows)
    print(f"{'topic'.ljust(w)}  {'publisher':<10} {'rate':>5} {'latched':<7} {'endpoint':<22} {'live':<4} {'measured':>9}")
    for r in rows:
        meas = f"{r['measured_hz']:.1f} Hz" if r["messages"] > 1 else (f"{r['messages']} msg" if r["live"] else "-")
        print(f"{r['topic'].ljust(w)}  {r['publisher']:<10} {r['rate_hz']:>5g} {'yes' if r['latched'] else 'no':<7} "
              f"{r['endpoint']:<22} {'yes' if r['live'] else 'no':<4} {meas:>9}")
    return 0


# ---------------------------------------------------------------- echo


def describe(v, indent: str = "") -> list[str]:
    """Readable lines for a decoded value: arrays summarized, bytes as a length."""
    if isinstance(v, dict):
        out = []
        for k, x in v.items():
            sub = describe(x, indent + "  ")
            if len(sub) == 1 and not isinstance(x, (dict, list)):
                out.append(f"{indent}{k}: {sub[0].strip()}")
            else:
                out += [f"{indent}{k}:", *sub]
        return out
    if isinstance(v, list):
        if not v:
            return [f"{indent}[]"]
        out = []
        for i, x in enumerate(v):
            out += [f"{indent}- [{i}]", *describe(x, indent + "  ")]
        return out
    if isinstance(v, np.ndarray):
        if v.size and v.dtype.kind in "biuf":
            return [f"{indent}ndarray {v.dtype} {tuple(v.shape)} min {v.min()} max {v.max()}"]
        return [f"{indent}ndarray {v.dtype} {tuple(v.shape)}"]
    if isinstance(v, (bytes, bytearray, memoryview)):
        return [f"{indent}<{memoryview(v).nbytes} bytes>"]
    return [f"{indent}{v!r}"]


def echo(args) -> int:
    reg = registry.load()
    if args.topic not in reg.topics:
        print(f"bodycast topic echo: unknown topic {args.topic!r}", file=sys.stderr)
        return 2
    bus = Bus("topic", net=args.net)
    bus.subscribe(args.topic)
    want = 1 if args.once else args.count
    n = 0
    last = time.monotonic()
    try:
        while True:
            for m in bus.poll(100):
                n += 1
                last = time.monotonic()
                print(f"--- {m.topic} ({m.nbytes} serialized bytes, transport seq {m.transport['seq']})")
                print("\n".join(["header:", *describe(m.header, "  "), *describe(m.fields)]), flush=True)
                if want and n >= want:
                    return 0
            if args.timeout and time.monotonic() - last > args.timeout:
                print(f"bodycast topic echo: no {args.topic} message in {args.timeout} s", file=sys.stderr)
                return 1
    finally:
        bus.close()


def run(args) -> int:
    args.net = network(args)
    if args.cmd == "list":
        return list_topics(args)
    if args.cmd in ("hz", "bw"):
        return measure(args, args.cmd)
    return echo(args)
