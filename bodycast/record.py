"""``bodycast record``: subscribe to registry topics and write every valid message to MCAP.

Frames are written byte-identical (:mod:`bodycast.mcapio`): ``log_time`` = receive wall clock
(ns), ``publish_time`` = the header's ``stamp_ns``. SIGTERM / SIGINT / ``--duration`` end the
recording with the file finished (summary and footer written); the writer flushes a chunk every
``--flush-interval`` seconds, so a recorder killed with SIGKILL loses at most that much.
Runs as the Runtime ``record`` (``bodycast health record``).

A full disk (or any write the disk refuses) ends the recording: the file keeps every message of
the chunks written before, gets its summary and footer (:mod:`bodycast.mcapio` keeps their room
reserved), one line says so (``record: disk full after N messages (X MB) in FILE; the file is
finished and readable``) and the exit status is 1 (2 stays for bad arguments).

``--split-size`` / ``--split-duration`` (as rosbag2's ``--max-bag-size`` / ``--max-bag-duration``)
write a series instead of one file: ``-o rec.mcap`` gives ``rec_0000.mcap``, ``rec_0001.mcap``, ...
(:func:`bodycast.mcapio.part_path`), each finished (summary and footer) when the next one opens,
so a crash loses at most the open part's last flush interval. A part is closed once its size
(bytes written plus message bytes not yet compressed) reaches the split size, or it has been
open for the split duration and holds a message; parts can exceed the size by one message and
the summary. ``bodycast info`` and ``bodycast replay`` read a series given as its folder, its
files, or its first file.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import zmq

from . import config, curve, mcapio, registry
from .errors import ReasonError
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
    p.add_argument("--topics", nargs="+", metavar="T", help="topics to record, apart or in one argument split by spaces or commas (default: every registry topic; on-demand ones such as scan.view only as they flow: name them to ask for them)")
    p.add_argument("--duration", type=float, default=0.0, metavar="S", help="stop after S seconds (0 = until a signal)")
    p.add_argument("--flush-interval", type=float, default=1.0, metavar="S",
                   help="write a chunk at least every S seconds (what a SIGKILL can lose)")
    p.add_argument("--split-size", type=byte_size, default=0, metavar="BYTES|NM",
                   help="write a series FILE_0000.mcap, FILE_0001.mcap, ..., each closed at this size "
                        "(bytes, or a number with K, M or G: KiB, MiB, GiB; 0 = one file)")
    p.add_argument("--split-duration", type=float, default=0.0, metavar="SECONDS",
                   help="write a series, each part closed after this many seconds (0 = one file)")
    config.add_flags(p, SETTINGS)


_UNITS = {"": 1, "K": 1 << 10, "M": 1 << 20, "G": 1 << 30}
MIN_SPLIT_BYTES = 4096


def byte_size(text: str) -> int:
    """``"2000000"``, ``"500K"``, ``"100M"``, ``"2G"`` (K, M, G = KiB, MiB, GiB; a trailing ``B`` or
    ``iB`` allowed) -> bytes; 0, or at least MIN_SPLIT_BYTES. Raises ValueError (one line)."""
    t = text.strip().upper().removesuffix("IB").removesuffix("B")
    unit = t[-1:] if t[-1:] in "KMG" and t[-1:] else ""
    try:
        n = float(t[:-1] if unit else t) * _UNITS[unit]
    except ValueError:
        raise ValueError(f"not a size in bytes: {text!r} (e.g. 2000000, 500K, 100M, 2G)") from None
    if not (n == 0 or MIN_SPLIT_BYTES <= n < 1 << 50):
        raise ValueError(f"size {text!r} must be 0 (no split) or at least {MIN_SPLIT_BYTES} bytes")
    return int(n)


class Recording:
    """One file, or a series of parts (``split_size`` bytes / ``split_duration_s`` seconds, 0 = no
    limit): :meth:`write` each message, :meth:`tick` while idle, :meth:`close` at the end. Raises
    :class:`bodycast.mcapio.WriteStopped` when the disk refuses a write (the file is closed)."""

    def __init__(self, output: str, flush_interval_s: float, split_size: int = 0, split_duration_s: float = 0.0):
        self.output, self.flush_interval_s = output, flush_interval_s
        self.split_size, self.split_duration_s = split_size, split_duration_s
        self.split = bool(split_size or split_duration_s)
        self.closed: list[str] = []  # finished parts
        self._done_msgs = self._done_bytes = 0
        self._open()

    def _open(self) -> None:
        self.path = mcapio.part_path(self.output, len(self.closed)) if self.split else self.output
        self.w = mcapio.Writer(self.path, flush_interval_s=self.flush_interval_s)
        self.opened = time.monotonic()

    @property
    def messages(self) -> int:
        return self._done_msgs + self.w.messages

    @property
    def bytes(self) -> int:
        return self._done_bytes + self.w.bytes

    def write(self, topic: str, parts, log_time_ns: int, publish_time_ns: int) -> None:
        self.w.write(topic, parts, log_time_ns, publish_time_ns)
        if self.split_size and self.w.size >= self.split_size:
            self._next()

    def tick(self) -> None:
        self.w.tick()
        if self.split_duration_s and self.w.messages and time.monotonic() - self.opened >= self.split_duration_s:
            self._next()

    def _next(self) -> None:
        self.w.close()
        self.closed.append(self.path)
        self._done_msgs += self.w.messages
        self._done_bytes += self.w.bytes
        self._open()

    def close(self) -> None:
        self.w.close()

    def files(self) -> str:
        """Where it went: the file, or the first and last part and their number."""
        if not self.split:
            return self.output
        n = len(self.closed) + 1
        return self.path if n == 1 else f"{self.closed[0]} .. {self.path} ({n} files)"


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
        if args.split_size < 0 or args.split_duration < 0 or args.duration < 0:
            raise ReasonError("bad_argument", "--split-size, --split-duration and --duration must be >= 0")
        Path(args.output).parent.mkdir(parents=True, exist_ok=True)
        rec = Recording(args.output, args.flush_interval, args.split_size, args.split_duration)
    except (OSError, ValueError) as e:
        print(f"bodycast record: cannot write {args.output}: {e}", file=sys.stderr)
        rt.close()
        return 2
    per_topic: dict[str, tuple[int, int]] = {}
    rt.status_fn = lambda: {"output": rec.path, "messages": rec.messages, "bytes": rec.bytes, "files": len(rec.closed) + 1}
    named = set(words(args.topics))
    for t in topics:  # a queue of >= 1 s: completeness matters more than latency here
        # an on-demand topic (scan.view) is only watched unless named: recording "everything"
        # must not keep the segmenter meshing (a tap never makes a producer work)
        watch = reg.topic(t).on_demand and t not in named
        rt.bus.subscribe(t, hwm=max(default_hwm(reg.topic(t)), int(reg.topic(t).rate_hz)), watch=watch)
    start = time.monotonic()
    next_progress = start + PROGRESS_S
    stopped = None
    try:
        while rt.running:
            now = time.monotonic()
            if args.duration and now - start >= args.duration:
                break
            left_ms = (start + args.duration - now) * 1000 if args.duration else 100
            for m in rt.bus.poll(max(1, min(100, left_ms))):
                rec.write(m.topic, m.parts, m.recv_wall_ns, m.header["stamp_ns"])
                n, b = per_topic.get(m.topic, (0, 0))
                per_topic[m.topic] = (n + 1, b + sum(memoryview(p).nbytes for p in m.parts))
            rec.tick()
            if now >= next_progress:
                print(summary(per_topic, now - start, rt.bus), file=sys.stderr, flush=True)
                next_progress = now + PROGRESS_S
        line = summary(per_topic, time.monotonic() - start, rt.bus)
    except mcapio.WriteStopped as e:
        stopped = e
    finally:
        if stopped is None:
            try:
                rec.close()
            except mcapio.WriteStopped as e:
                stopped = e
        rt.close()
    if stopped is not None:  # one line; the parts closed before it are whole
        before = f" (the {len(rec.closed)} parts before it are finished too)" if rec.closed else ""
        print(f"record: {stopped}{before}", file=sys.stderr, flush=True)
        return 1
    print(line + f" -> {rec.files()}", file=sys.stderr, flush=True)
    return 0
