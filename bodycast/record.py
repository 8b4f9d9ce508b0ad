"""``bodycast record``: subscribe to registry topics and write every valid message to MCAP.

Frames are written byte-identical (:mod:`bodycast.mcapio`): ``log_time`` = receive wall clock
(ns), ``publish_time`` = the header's ``stamp_ns``. SIGTERM / SIGINT / ``--duration`` end the
recording with the file finished (summary and footer written); the writer flushes a chunk every
``--flush-interval`` seconds, so a recorder killed with SIGKILL loses at most that much.
Runs as the Runtime ``record`` (``bodycast health record``).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import zmq

from . import config, curve, mcapio, registry
from .arguments import words
from .bus import default_hwm
from .service import Runtime

DESCRIPTION = __doc__
PROGRESS_S = 5.0

#: the common settings, and a CURVE client's for an encrypted streamer (BODYCAST_RECORD_CURVE_*)
SETTINGS = [*config.COMMON, *config.scoped("record", curve.client_settings("the recorder"))]


def add_arguments(p):
    p.add_argument("-o", "--output", required=True, metavar="FILE.mcap", help="file to write (overwritten; strftime fields such as %%Y%%m%%d-%%H%%M%%S are filled "
                        "in with the start time, so a restarted recorder never overwrites the last file)")
    p.add_argument("--topics", nargs="+", metavar="T", help="topics to record, apart or in one argument split by spaces or commas (default: every registry topic)")
    p.add_argument("--duration", type=float, default=0.0, metavar="S", help="stop after S seconds (0 = until a signal)")
    p.add_argument("--flush-interval", type=float, default=1.0, metavar="S",
                   help="write a chunk at least every S seconds (what a SIGKILL can lose)")
    config.add_flags(p, SETTINGS)


def output_path(pattern: str, t: float | None = None) -> str:
    """``pattern`` with its strftime fields filled in from local time ``t`` (s since the epoch; now)."""
    return time.strftime(pattern, time.localtime(t)) if "%" in pattern else pattern


def summary(per_topic: dict, elapsed_s: float, bus=None) -> str:
    """One line: messages and payload bytes (as ``bodycast info`` counts them) per topic, and
    messages lost before they reached the recorder (transport sequence gaps), if any."""
    def gaps(t):
        g = bus.stats[t].gaps if bus is not None and t in bus.stats else 0
        return f" ({g} lost in transit)" if g else ""
    parts = ", ".join(f"{t} {n} msgs {b} B{gaps(t)}" for t, (n, b) in sorted(per_topic.items())) or "no messages"
    n = sum(v[0] for v in per_topic.values())
    b = sum(v[1] for v in per_topic.values())
    return f"record: {n} messages, {b} bytes in {elapsed_s:.1f} s ({parts})"


def run(args) -> int:
    cfg = config.load(SETTINGS, args)
    reg = registry.load()
    topics = words(args.topics) or list(reg.topics)
    for t in topics:
        if t not in reg.topics:
            print(f"bodycast record: unknown topic {t!r}", file=sys.stderr)
            return 2
    hook, _ = curve.from_config(cfg, zmq.Context.instance(), "record", "client")
    rt = Runtime("record", cfg, hook=hook)
    args.output = output_path(args.output)
    try:
        Path(args.output).parent.mkdir(parents=True, exist_ok=True)
        w = mcapio.Writer(args.output, flush_interval_s=args.flush_interval)
    except OSError as e:
        print(f"bodycast record: cannot write {args.output}: {e}", file=sys.stderr)
        rt.close()
        return 2
    per_topic: dict[str, tuple[int, int]] = {}
    rt.status_fn = lambda: {"output": args.output, "messages": w.messages, "bytes": w.bytes}
    for t in topics:  # a queue of >= 1 s: completeness matters more than latency here
        rt.bus.subscribe(t, hwm=max(default_hwm(reg.topic(t)), int(reg.topic(t).rate_hz)))
    start = time.monotonic()
    next_progress = start + PROGRESS_S
    try:
        while rt.running:
            now = time.monotonic()
            if args.duration and now - start >= args.duration:
                break
            left_ms = (start + args.duration - now) * 1000 if args.duration else 100
            for m in rt.bus.poll(max(1, min(100, left_ms))):
                w.write(m.topic, m.parts, m.recv_wall_ns, m.header["stamp_ns"])
                n, b = per_topic.get(m.topic, (0, 0))
                per_topic[m.topic] = (n + 1, b + sum(memoryview(p).nbytes for p in m.parts))
            w.tick()
            if now >= next_progress:
                print(summary(per_topic, now - start, rt.bus), file=sys.stderr, flush=True)
                next_progress = now + PROGRESS_S
        line = summary(per_topic, time.monotonic() - start, rt.bus)
    finally:
        w.close()
        rt.close()
    print(line + f" -> {args.output}", file=sys.stderr, flush=True)
    return 0
