"""``bodycast replay``: republish an MCAP recording with its recorded timing.

Replay stands in for the original publishers: it binds the registry endpoints of the recorded
topics (Runtime ``replay``) and sends each recorded payload unchanged (``Publisher.send_parts``;
only the transport frame is new) at its recorded receive time (``log_time``), scaled by
``--rate``. Waits are precise (:class:`bodycast.pacing.Pacer`): the bus is serviced (latched
re-sends, health) until ~1.5 ms before a message is due, then the last stretch is spun.

* ``--settle S`` (default 0.5): wait after binding, so subscribers connect before the first
  message (PUB/SUB drops what is sent before a subscriber is connected).
* ``--start S`` skips the first S seconds, but first sends the latest message of each latched
  topic recorded before S (calibration, body model), so late-start consumers still get them.
* ``--wait-subscribers N``: after the settle wait, also wait until every replayed topic has at
  least N subscribers (deterministic start for scripts and tests; ``bodycast health replay``
  shows the counts).
* ``--loop`` repeats the recording (timing restarts each pass; header stamps are unchanged).
* ``--restamp`` shifts every header ``stamp_ns`` (and sets ``pub_mono_ns``) so the replay looks
  live: stamps move by (wall clock when the pass starts - recorded time of its first message),
  keeping their spacing and the shared stamp of one capture instant. Without it the payloads
  are byte-identical to the recording (and latency figures downstream show the recording's age).
* ``--paused`` starts paused. SIGUSR1 toggles pause/resume (``kill -USR1 PID``); on a terminal,
  Enter resumes too. While paused, latched topics keep being served.
* ``--rate 0`` sends as fast as possible (high-water marks may then drop large frames).
* A series (``bodycast record --split-size/--split-duration``) plays as one recording, part after
  part on one timeline: give its folder, its files in order, or its first file (``rec_0000.mcap``;
  :func:`bodycast.mcapio.series`). A truncated part (a crashed recorder's last) is played up to
  its last complete record.
* ``--realtime`` runs the replay under SCHED_FIFO (needs root or CAP_SYS_NICE; falls back with
  a warning). On a machine whose CPUs are busy, an ordinary process can wake up several ms
  late; a real-time one wakes within microseconds. The final line reports send lateness.
"""
from __future__ import annotations

import collections
import os
import select
import signal
import sys
import time

import zmq

from . import codec, config, mcapio, registry
from .pacing import Pacer
from .service import Runtime

DESCRIPTION = __doc__
PROGRESS_S = 5.0
SPIN_S = 0.0015


def add_arguments(p):
    p.add_argument("file", nargs="+", metavar="FILE.mcap", help="a recording, a series' folder, its files or its first file")
    p.add_argument("--rate", type=float, default=1.0, metavar="R", help="speed factor (2 = twice as fast, 0 = no waits)")
    p.add_argument("--loop", nargs="?", const=True, default=False, type=config.boolean, metavar="BOOL",
                   help="repeat until stopped (--loop, or --loop true|false as compose passes it)")
    p.add_argument("--start", type=float, default=0.0, metavar="S", help="skip the first S seconds (latched topics still sent)")
    p.add_argument("--topics", nargs="+", metavar="T", help="replay only these topics")
    p.add_argument("--paused", action="store_true", help="start paused; SIGUSR1 or Enter (on a tty) resumes")
    p.add_argument("--settle", type=float, default=0.5, metavar="S", help="seconds to let subscribers connect first")
    p.add_argument("--wait-subscribers", type=int, default=0, metavar="N",
                   help="then wait until every topic has N subscribers")
    p.add_argument("--realtime", action="store_true", help="SCHED_FIFO scheduling for precise timing on a busy machine")
    p.add_argument("--restamp", action="store_true", help="shift header stamps to the wall clock (payloads change)")
    p.add_argument("--hold", type=float, default=0.0, metavar="S", help="keep serving latched topics S seconds after the end")
    config.add_flags(p, config.COMMON)


class Clock(Pacer):
    """The replay's :class:`~bodycast.pacing.Pacer`: recording time -> deadlines spun precisely
    (the last ``SPIN_S``), ``rate`` as given, never moved on lag; pause/resume (SIGUSR1, Enter on
    a terminal) announced on stderr."""

    def __init__(self, rt: Runtime, rate: float, paused: bool = False):
        super().__init__(rt.bus.poll, lambda: rt.running, rate=rate, paused=paused, spin_s=SPIN_S)
        self.rt = rt
        self.tty = sys.stdin.isatty() if sys.stdin else False

    def paused_tick(self) -> None:
        if self.tty and select.select([sys.stdin], [], [], 0)[0]:
            sys.stdin.readline()
            self.paused = False

    def hold_while_paused(self) -> None:
        if not self.paused:
            return
        print("replay: paused (SIGUSR1" + (" or Enter" if self.tty else "") + f" resumes; pid {os.getpid()})",
              file=sys.stderr, flush=True)
        super().hold_while_paused()
        print("replay: resumed", file=sys.stderr, flush=True)


def go_realtime(priority: int = 10) -> bool:
    """Switch this thread (and threads it starts later, e.g. libzmq's I/O thread) to SCHED_FIFO;
    False (with a warning) where that is not permitted."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return True
    except (AttributeError, OSError) as e:
        print(f"replay: --realtime not available ({e}); timing may suffer on a busy machine", file=sys.stderr)
        return False


def play_once(path, pubs: dict, clock: Clock, start_s: float, stats: dict,
              restamp: bool = False) -> mcapio.ReadResult:
    """One pass over the file (a path, or a list of paths: a series, see
    :func:`bodycast.mcapio.series`). ``stats`` accumulates {"sent": n, "bytes": n}."""
    res = mcapio.SeriesResult()
    held: dict[str, mcapio.Record] = {}
    t_first = None
    base = None
    shift = 0
    next_progress = time.monotonic() + PROGRESS_S

    def send(rec):
        parts = rec.parts
        if restamp:
            parts = [codec.restamp(parts[0], shift), *parts[1:]]
        stats["bytes"] += pubs[rec.topic].send_parts(parts)
        stats["sent"] += 1

    for rec in mcapio.read_series([path] if isinstance(path, str) else path, list(pubs), res):
        if not clock.rt.running:
            break
        if t_first is None:
            t_first = rec.log_time_ns
        if (rec.log_time_ns - t_first) / 1e9 < start_s:
            if rec.latched:
                held[rec.topic] = rec
            continue
        if base is None:
            clock.hold_while_paused()
            shift = time.time_ns() - rec.log_time_ns
            for r in held.values():
                send(r)
            held.clear()
            base = rec.log_time_ns
            clock.reset()
        late = clock.wait((rec.log_time_ns - base) / 1e9)
        send(rec)
        stats["timed"] += 1
        stats["late_ms"].append(late * 1e3)
        if time.monotonic() >= next_progress:
            print(f"replay: {stats['sent']} messages sent, at {(rec.log_time_ns - t_first) / 1e9:.1f} s of the file",
                  file=sys.stderr, flush=True)
            next_progress = time.monotonic() + PROGRESS_S
    for r in held.values():  # --start beyond the last message: the latched values still go out
        send(r)
    return res


def run(args) -> int:
    cfg = config.load(config.COMMON, args)
    reg = registry.load()
    try:
        files = mcapio.series(args.file)
        chans = mcapio.series_channels(files)
    except (OSError, ValueError) as e:
        print(f"bodycast replay: {e}", file=sys.stderr)
        return 2
    name = files[0] if len(files) == 1 else f"{files[0]} .. {files[-1]} ({len(files)} files)"
    missing = [t for t in args.topics or [] if t not in chans]
    if missing:
        print(f"bodycast replay: not in the recording: {', '.join(missing)}", file=sys.stderr)
    topics = [t for t in chans if not args.topics or t in args.topics]
    unknown = [t for t in topics if t not in reg.topics]
    if unknown:
        print(f"bodycast replay: skipping topics not in the registry: {', '.join(unknown)}", file=sys.stderr)
    topics = [t for t in topics if t in reg.topics]
    if not topics:
        print(f"bodycast replay: nothing to replay in {name}", file=sys.stderr)
        return 2
    if args.realtime:  # before the first socket: libzmq's I/O thread inherits the policy
        go_realtime()
    rt = Runtime("replay", cfg)
    stats = {"sent": 0, "bytes": 0, "passes": 0, "timed": 0, "late_ms": collections.deque(maxlen=100_000)}
    pubs: dict = {}
    rt.status_fn = lambda: {"file": name, **{k: v for k, v in stats.items() if k != "late_ms"},
                            "subscribers": {t: p.subscribers for t, p in pubs.items()}}
    clock = Clock(rt, args.rate, paused=args.paused)
    prev_usr1 = signal.signal(signal.SIGUSR1, clock.toggle)
    try:
        pubs.update({t: rt.bus.publisher(t) for t in topics})
        end = time.monotonic() + args.settle
        while rt.running and (left := end - time.monotonic()) > 0:
            rt.bus.poll(left * 1000)
        while rt.running and min(p.subscribers for p in pubs.values()) < args.wait_subscribers:
            rt.bus.poll(20)
        while rt.running:
            timed = stats["timed"]
            res = play_once(files, pubs, clock, args.start, stats, args.restamp)
            stats["passes"] += 1
            if res.truncated and stats["passes"] == 1:
                print(f"replay: {name} is truncated ({res.error}); replayed what was readable",
                      file=sys.stderr, flush=True)
            if not args.loop or stats["timed"] == timed:  # nothing after --start: do not spin
                break
        end = time.monotonic() + args.hold
        while rt.running and (left := end - time.monotonic()) > 0:
            rt.bus.poll(min(left, 0.1) * 1000)
    except (OSError, ValueError, zmq.ZMQError) as e:
        print(f"bodycast replay: {e}", file=sys.stderr)
        return 2
    finally:
        signal.signal(signal.SIGUSR1, prev_usr1)
        rt.close()
    late = sorted(stats["late_ms"]) or [0.0]
    print(f"replay: {stats['sent']} messages, {stats['bytes']} bytes, {stats['passes']} pass(es) of {name}; "
          f"send lateness p50 {late[len(late) // 2]:.3f} ms, p99 {late[int(len(late) * 0.99)]:.3f} ms, "
          f"max {late[-1]:.3f} ms", file=sys.stderr, flush=True)
    return 0
