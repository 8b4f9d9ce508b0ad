"""Bandwidth per pipeline stage, measured on the bus: the report's Table 9.1 beside the thesis's.

A short synthetic recording (the sensor's ``quick`` session: front 1.5 s, turn 1 s, back 1.5 s,
rendered once into ``out/cache/report/`` by ``bodycast sensor --record``, kept while its settings
match) is replayed by ``bodycast replay`` into ``bodycast segmenter``, ``bodycast rigger`` and
``bodycast streamer`` processes on a private ``BODYCAST_PORT_OFFSET``; this process subscribes
every topic of the chain (unvalidated, like ``bodycast topic bw``) and reads the bus's per-topic
counters (:class:`bodycast.bus.TopicStats`: serialized bytes of all frames that crossed the
socket — topic, transport, msgpack body, array buffers). It stops once ``net.scan`` has arrived
and the replay has finished.

Per topic: ``messages`` received, ``bytes_per_message`` (mean), ``rate_hz`` (the registry's
publish rate; 0 for latched, once-per-scan topics), ``mbit_s`` = bytes_per_message x rate_hz x 8
/ 1e6 (what the topic needs at its rate; 0 for once-only topics, whose cost is their size), and
``measured_mbit_s`` = bytes received / the span between the first and the last arrival (lower
than ``mbit_s`` when the tap, sharing the CPU, could not take every large frame: each frame's
size is still exact). ``raw_sensor`` sums the five sensor topics per frame, the figure beside the
thesis's raw Kinect v2 frame.
"""
from __future__ import annotations

import subprocess
import time
from pathlib import Path

from bodycast import paths, registry
from bodycast.bus import Bus

from ..lib.ports import PortClash, free_offset, with_free_offset
from ..lib.processes import loopback_env, spawn, stop

SENSOR_TOPICS = ("sensor.color", "sensor.depth", "sensor.body_index", "sensor.bodies", "sensor.calibration")
STAGE_TOPICS = (*SENSOR_TOPICS, "scan.view", "scan.capture", "scan.body", "net.scan", "net.skeleton")
SESSION = "quick"


def recording(out_dir: Path | None = None, session: str = SESSION) -> Path:
    """The synthetic ``session`` recorded by the sensor service (``bodycast sensor --record``,
    cached by its settings: a second call with the same settings returns at once)."""
    d = Path(out_dir or paths.ROOT / "out" / "cache" / "report")
    d.mkdir(parents=True, exist_ok=True)
    path = d / f"synthetic-{session}.mcap"
    p = spawn(["-m", "bodycast.cli", "sensor", "--source", "synthetic", "--session", session, "--record", str(path)],
              loopback_env(free_offset()), stderr=subprocess.DEVNULL)  # it binds its health endpoint only
    if p.wait(timeout=900) != 0:
        raise RuntimeError(f"bodycast sensor --record {path} failed (exit {p.returncode})")
    return path


def measure(rec: Path | None = None, offset: int | None = None, timeout_s: float = 90.0, progress=None) -> dict:
    """Replay ``rec`` (default :func:`recording`) through segmenter, rigger and streamer processes
    (at port ``offset``, default a free one); per-topic sizes and rates as the module docstring
    says. ``progress(text)`` is told each step."""
    rec = rec or recording()
    return with_free_offset(lambda off: _measure(rec, off, timeout_s, progress or (lambda s: None)), offset)


def _measure(rec: Path, offset: int, timeout_s: float, say) -> dict:
    env = loopback_env(offset)
    reg = registry.load()
    say("starting segmenter, rigger, streamer")
    procs = [spawn(["-m", "bodycast.cli", name], env) for name in ("segmenter", "rigger", "streamer")]
    bus = None
    replay = None
    try:
        bus = Bus("topic", net=registry.Network.from_env(env))  # the taps, on the children's offset
        subs = {t: bus.subscribe(t, validate=False) for t in STAGE_TOPICS}
        first: dict[str, float] = {}
        last: dict[str, float] = {}
        time.sleep(1.0)
        say("replaying the synthetic session")
        # 2 subscribers per sensor topic: the segmenter and this tap (sensor.bodies has the streamer too)
        replay = spawn(["-m", "bodycast.cli", "replay", str(rec), "--wait-subscribers", "2", "--hold", "0"], env)
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            before = {t: s.stats.messages for t, s in subs.items()}
            bus.poll(50)
            now = time.monotonic()
            for t, s in subs.items():
                if s.stats.messages != before[t]:
                    first.setdefault(t, now)
                    last[t] = now
            if subs["net.scan"].stats.messages and replay.poll() is not None:
                break
            dead = [a for a, p in zip(("segmenter", "rigger", "streamer", "replay"), [*procs, replay]) if p.poll()]
            if dead:  # most likely a port another system holds
                raise PortClash(f"bandwidth run: {', '.join(dead)} exited early (port offset {offset})")
        else:
            raise RuntimeError(f"no net.scan within {timeout_s} s (replay exit {replay.poll()})")
        say("done")
        rows = {}
        for t, s in subs.items():
            st = s.stats
            rate = float(reg.topics[t].rate_hz)
            per = st.bytes / st.messages if st.messages else 0.0
            span = last.get(t, 0.0) - first.get(t, 0.0)
            rows[t] = {"messages": st.messages, "bytes_per_message": round(per, 1), "rate_hz": rate,
                       "mbit_s": round(per * rate * 8 / 1e6, 4),
                       # n arrivals span n - 1 intervals
                       "measured_mbit_s": round(per * (st.messages - 1) * 8 / span / 1e6, 4)
                       if span > 0 and st.messages > 1 else None}
        raw = sum(rows[t]["bytes_per_message"] for t in SENSOR_TOPICS if t != "sensor.calibration")
        return {"recording": str(rec), "session": SESSION, "topics": rows,
                "raw_sensor": {"bytes_per_frame": round(raw, 1), "mbit_s": round(raw * 30 * 8 / 1e6, 3)}}
    finally:
        if replay is not None:
            stop(replay)
        for p in procs:
            stop(p)
        if bus is not None:
            bus.close()

