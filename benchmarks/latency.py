"""``bodycast bench latency [--frames N] [--runs R]``: sensor publish -> decoded pose at the receiver,
with the cost of every hop.

Every stage is its own process on loopback: the sensor (``bodycast sensor --source skeleton-file
--loop``: publishes ``sensor.bodies`` at the recording's rate, stamped with the wall clock of the
instant each frame is due), the streamer (``bodycast streamer`` with ``hop_stamps`` on), and a
receiver (``benchmarks.lib.probe receiver --pose``) that decodes every net.skeleton payload with
bodycast.skelcodec and runs the viewer's pose step (``bodycast.bone_frames.bone_matrices``) on it.
``latency`` = wall clock when the frame is decoded minus the stamp of the sensor.bodies message it
came from; ``posed`` = the same once its bone frames are computed. ``lost`` = net.skeleton sequence
numbers missing between the first and last decoded frame.

``hops`` (p50 / p99 per hop, ms; they add up to ``posed``), from the stamps in the messages (the
streamer's ``hop_ns`` field, the net.skeleton header and transport frames) and the receiver's clock:

* ``sensor_wait``: the frame's due stamp to the sensor starting to publish it;
* ``sensor_serialize``: its header, schema check and msgpack (sensor.bodies);
* ``socket_sensor_streamer``: sent -> taken off the streamer's socket;
* ``streamer_bus_decode``: the streamer's bus check and unpacking (and any messages ahead of it);
* ``streamer_encode``: bodycast.skelcodec;
* ``streamer_publish``: net.skeleton header, schema check and msgpack;
* ``socket_streamer_receiver``: sent -> taken off the receiver's socket;
* ``receiver_bus_decode``, ``receiver_skelcodec_decode``, ``pose``.

With ``--runs R`` the whole measurement is repeated R times (fresh processes) and the headline
figures are the medians over the runs (``runs`` lists each run's). Target: p99 <= 2 ms on a quiet
machine; on a shared one the scheduler's delays land in the socket hops.
"""
from __future__ import annotations

import json
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .lib.options import kinectron_recording, positive_int, skeleton_file
from .lib.output import add_json_flag, emit, medians, percentiles
from .lib.probe import HOPS
from .lib.processes import loopback_env, spawn, stop

TARGET_P99_MS = 2.0


def measure_once(frames: int = 300, input_path: str | None = None, offset: int | None = None,
                 sensor: str = "service") -> dict:
    offset = offset if offset is not None else random.randrange(1000, 30000, 150)
    env = loopback_env(offset)
    env["BODYCAST_STREAMER_HOP_STAMPS"] = "1"
    inp = str(input_path or kinectron_recording())
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "recv.json"
        streamer = spawn(["-m", "bodycast.cli", "streamer"], env)
        recv = sen = None
        try:
            recv = spawn(["-m", "benchmarks.lib.probe", "receiver", "--frames", str(frames), "--pose",
                          "--duration-s", str(frames / 30.0 + 30), "--out", str(out)], env)
            time.sleep(1.0)
            if sensor == "service":  # the real sensor service, skeleton-file source, looping
                sen = spawn(["-m", "bodycast.cli", "sensor", "--source", "skeleton-file", "--input", inp, "--loop"], env)
            else:
                sen = spawn(["-m", "benchmarks.lib.probe", "sensor", "--input", inp, "--frames", str(frames + 60),
                             "--warmup-s", "1.5"], env, stdout=subprocess.DEVNULL)
            recv.wait(timeout=frames / 30.0 + 40)
        finally:
            for p in (sen, recv, streamer):
                if p is not None:
                    stop(p)
        rep = json.loads(out.read_text())
    seqs = rep["seqs"]
    span = (max(seqs) - min(seqs) + 1) if seqs else 0  # net.skeleton seqs from the first decoded frame
    hops = {k: percentiles(rep.get("hops_ms", {}).get(k, [])) for k in HOPS}
    lat = rep["latency_ms"]  # min and mean too: bench report sets them beside the thesis's Table 9.4
    return {"frames": len(lat), **percentiles(lat), "min_ms": round(min(lat), 3) if lat else None,
            "mean_ms": round(sum(lat) / len(lat), 3) if lat else None, "lost": int(span - len(set(seqs))),
            "posed": percentiles(rep.get("latency_posed_ms", [])),
            "hops": {k: {"p50_ms": v["p50_ms"], "p99_ms": v["p99_ms"]} for k, v in hops.items()},
            "mean_payload_bytes": round(rep["payload_bytes"] / max(1, rep["decoded"]), 2)}


def measure(frames: int = 300, input_path: str | None = None, offset: int | None = None, sensor: str = "service",
            runs: int = 1) -> dict:
    """``runs`` measurements (:func:`measure_once`); headline figures are their medians."""
    each = [measure_once(frames, input_path, offset if runs == 1 else None, sensor) for _ in range(runs)]
    out = {"frames": sum(r["frames"] for r in each), "runs": len(each),
           **medians(each, ("p50_ms", "p99_ms", "max_ms", "min_ms", "mean_ms")), "lost": sum(r["lost"] for r in each),
           **medians(each, ("posed", "hops", "mean_payload_bytes"))}
    out["stages"] = [f"sensor ({'bodycast sensor --source skeleton-file' if sensor == 'service' else 'probe'})",
                     "bodycast streamer (hop_stamps)", "receiver (bus + skelcodec decode + bodycast.bone_frames)"]
    out["target_p99_ms"] = TARGET_P99_MS
    if runs > 1:
        out["each_run"] = [{k: r[k] for k in ("p50_ms", "p99_ms", "max_ms", "lost")} | {"posed_p99_ms": r["posed"]["p99_ms"]}
                           for r in each]
    return out


def add_arguments(p):
    p.add_argument("--frames", type=positive_int, default=300, help="skeleton frames to send (30 Hz)")
    p.add_argument("--runs", type=positive_int, default=1, help="repeat the measurement; report medians over the runs")
    p.add_argument("--input", type=skeleton_file, default=None, help="skeleton file to replay (default: the kinectron recording)")
    p.add_argument("--sensor", choices=("service", "probe"), default="service",
                   help="service: the real sensor (skeleton-file source); probe: benchmarks.lib.probe sensor")
    add_json_flag(p)


def run(args) -> int:
    print(f"bench latency: {args.frames} frames x {args.runs} run(s) through sensor -> streamer -> receiver processes",
          file=sys.stderr)
    return emit(measure(args.frames, args.input, sensor=args.sensor, runs=args.runs), args.json)
