"""``bodycast bench replay``: how closely ``bodycast replay`` keeps a recording's timing.

The recording (``--input FILE.mcap``, or by default ``--seconds`` of ``sensor.bodies`` at 30 Hz
with the latched ``sensor.calibration``, written here with :mod:`bodycast.mcapio` at exact 1/30 s
log times) is replayed by ``bodycast replay --realtime`` in its own process into a receiver Bus
here. Error of each ``sensor.bodies`` message = |(its time - its recorded ``log_time``) - the
median of that difference| (the constant offset removed), in ms:

* ``send_*``: the time the replay stamped in the transport frame just before sending it (the
  replay's own timing);
* ``recv_*``: the time the receiver took it off its socket (adds this machine's scheduling of
  the receiver, which is not the replay's doing).

The receiver runs SCHED_FIFO where permitted (root or CAP_SYS_NICE; ``realtime`` says whether it
did). On a VM whose vCPUs are shared, even real-time threads wake late while the hypervisor
deschedules the VM: ``steal_ms`` (from /proc/stat) is that time during the pass, and a pass that
misses the target with steal > 0 is run again (``--attempts``). Target: send p99 <= 2 ms.
"""
from __future__ import annotations

import random
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import zmq

from bodycast import camera, codec, mcapio, registry
from bodycast.bus import Bus
from bodycast.replay import go_realtime

from .lib.options import positive_int
from .lib.output import add_json_flag, emit, percentiles
from .lib.processes import loopback_env, spawn, stop

TOPICS = ("sensor.bodies", "sensor.calibration")
RATE_HZ = 30.0
TARGET_SEND_P99_MS = 2.0


def write_recording(path: str, seconds: float) -> int:
    """``seconds`` of one tracked body at 30 Hz after one calibration, log times exactly 1/30 s
    apart from now; returns the number of ``sensor.bodies`` messages."""
    rng = np.random.default_rng(0)
    t0 = time.time_ns()
    n = int(round(seconds * RATE_HZ))
    with mcapio.Writer(path) as w:
        w.write("sensor.calibration", codec.encode(codec.make_header("calibration", 0, t0), camera.kinect2().to_msg()), t0)
        for i in range(n):
            t = t0 + int(round((i + 1) * 1e9 / RATE_HZ))
            body = {"tracking_id": 1, "body_number": 0,
                    "position_m": (rng.normal(scale=0.3, size=(25, 3)) + [0, 0, 2.5]).astype(np.float32),
                    "orientation_xyzw": np.tile(np.array([0, 0, 0, 1], np.float32), (25, 1)),
                    "tracking_state": np.full(25, 2, np.uint8), "has_orientation": True}
            w.write("sensor.bodies", codec.encode(codec.make_header("bodies", i, t, "kinect_camera"), {"bodies": [body]}), t)
    return n


def steal_ticks() -> int:
    """CPU time (1/100 s ticks) the hypervisor took from this VM: the 'steal' column of /proc/stat."""
    try:
        with open("/proc/stat") as f:
            return int(f.readline().split()[8])
    except (OSError, IndexError, ValueError):
        return 0


def _errors_ms(got_ns: list[int], want_ns: np.ndarray) -> dict:
    d = (np.asarray(got_ns, np.int64) - want_ns).astype(np.float64)
    return percentiles(list(np.abs(d - np.median(d)) / 1e6))


def replay_once(path: str, offset: int, timeout_s: float) -> dict:
    """One replay of ``path`` into a receiver here: what arrived and its timing errors."""
    reg = registry.load()
    recs = [r for r in mcapio.read(path) if r.topic == "sensor.bodies"]
    want = np.array([r.log_time_ns for r in recs], np.int64)
    want_seq = [codec.decode(r.parts).header["seq"] for r in recs]
    ctx = zmq.Context()  # its own context, made after go_realtime: libzmq's I/O thread inherits the policy
    bus = Bus("viewer", ctx=ctx)
    msgs, steal0 = [], steal_ticks()
    rep = None
    try:
        for t in TOPICS:
            bus.subscribe(t, endpoint=f"tcp://127.0.0.1:{reg.topic(t).port + offset}")
        rep = spawn(["-m", "bodycast.cli", "replay", path, "--realtime", "--wait-subscribers", "1",
                     "--topics", *TOPICS], loopback_env(offset))
        end = time.monotonic() + timeout_s
        while rep.poll() is None and time.monotonic() < end:
            msgs += bus.poll(20)
        msgs += bus.poll(100)
    finally:
        if rep is not None:
            stop(rep)
        bus.close()
        ctx.term()
    steal = steal_ticks() - steal0
    body = [m for m in msgs if m.topic == "sensor.bodies"]
    seqs = [m.header["seq"] for m in body]
    out = {"messages": len(want), "received": len(body), "lost": len(want) - len(set(seqs)),
           "in_order": seqs == want_seq[:len(seqs)],
           "calibration": any(m.topic == "sensor.calibration" for m in msgs), "steal_ms": steal * 10}
    if len(body) == len(want) and out["in_order"]:
        s, r = _errors_ms([m.transport["wall_ns"] for m in body], want), _errors_ms([m.recv_wall_ns for m in body], want)
        out.update({f"send_{k}": v for k, v in s.items()})
        out.update({f"recv_{k}": v for k, v in r.items()})
    return out


def measure(seconds: float = 4.0, input_path: str | None = None, attempts: int = 4, offset: int | None = None) -> dict:
    offset = offset if offset is not None else random.randrange(1000, 30000, 150)
    realtime = go_realtime()
    with tempfile.TemporaryDirectory() as d:
        path = input_path or str(Path(d) / "replay.mcap")
        if input_path is None:
            write_recording(path, seconds)
        log_ns = [r.log_time_ns for r in mcapio.read(path)]
        duration_s = (max(log_ns) - min(log_ns)) / 1e9 if log_ns else 0.0
        for attempt in range(1, attempts + 1):
            res = replay_once(path, offset, duration_s + 20.0)
            p99 = res.get("send_p99_ms")
            if p99 is None or p99 <= TARGET_SEND_P99_MS or res["steal_ms"] == 0:
                break
            print(f"bench replay: pass {attempt}: send p99 {p99} ms with {res['steal_ms']} ms of hypervisor steal; "
                  "again", file=sys.stderr)
    return {"bench": "replay", "rate_hz": RATE_HZ if input_path is None else None, "seconds": round(duration_s, 3),
            **res, "attempts": attempt, "realtime": realtime, "target_send_p99_ms": TARGET_SEND_P99_MS}


def add_arguments(p):
    p.add_argument("--seconds", type=positive_int, default=4, help="length of the generated 30 Hz recording")
    p.add_argument("--input", default=None, metavar="FILE.mcap", help="replay this recording instead (its sensor.bodies)")
    p.add_argument("--attempts", type=positive_int, default=4, help="passes at most while steal time spoils one")
    add_json_flag(p)


def run(args) -> int:
    if args.input is not None:
        try:
            mcapio.check_magic(args.input)
        except (OSError, ValueError) as e:
            print(f"bodycast bench replay: {e}", file=sys.stderr)
            return 2
    print("bench replay: record -> replay timing, replay in its own process", file=sys.stderr)
    return emit(measure(args.seconds, args.input, args.attempts), args.json)
