"""``bodycast bench latency [--frames N]``: sensor publish -> decoded pose at the receiver.

Every stage is its own process on loopback: the sensor (``bodycast sensor --source skeleton-file
--loop``: publishes ``sensor.bodies`` at the recording's rate, stamped with the wall clock of the
instant each frame is due), the streamer (``bodycast streamer``), and a receiver (``bodycast.cli.probe receiver``) that
decodes every net.skeleton payload with bodycast.skelcodec; latency = wall clock when the pose
is decoded minus the stamp of the sensor.bodies message it came from. ``lost`` = net.skeleton
sequence numbers missing between the first and last decoded frame. Stages (medians):
``upstream`` = the sensor's stamp to the streamer sending the net.skeleton frame (sensor wait and
send, first hop, decode + skelcodec encode in the streamer), ``last_hop`` = streamer send to the
receiver taking it off its socket, ``decode`` = that to the decoded pose. Target: p99 <= 5 ms.
"""
from __future__ import annotations

import json
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bodycast import paths

PY = sys.executable


def default_input() -> str:
    return str(paths.shared_data_dir() / "kinect2-skeleton" / "recorded_skeleton.json")


def _env(offset: int) -> dict:
    e = dict(os.environ)
    e["BODYCAST_PORT_OFFSET"] = str(offset)
    e["PYTHONPATH"] = str(paths.ROOT) + os.pathsep + e.get("PYTHONPATH", "")
    e.setdefault("BODYCAST_LOG_LEVEL", "warning")
    return e


def spawn(args: list[str], env: dict, **kw) -> subprocess.Popen:
    return subprocess.Popen([PY, *args], env=env, cwd=str(paths.ROOT), **kw)


def stop(p: subprocess.Popen, timeout: float = 5.0) -> None:
    if p.poll() is None:
        p.terminate()
        try:
            p.wait(timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def percentiles(lat: list[float]) -> dict:
    a = np.asarray(lat, np.float64)
    if a.size == 0:
        return {"p50_ms": None, "p99_ms": None, "max_ms": None}
    return {"p50_ms": round(float(np.percentile(a, 50)), 3), "p99_ms": round(float(np.percentile(a, 99)), 3),
            "max_ms": round(float(a.max()), 3)}


def measure(frames: int = 300, input_path: str | None = None, offset: int | None = None, sensor: str = "service") -> dict:
    offset = offset if offset is not None else random.randrange(1000, 30000, 150)
    env = _env(offset)
    inp = input_path or default_input()
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "recv.json"
        streamer = spawn(["-m", "bodycast.cli", "streamer"], env)
        recv = sen = None
        try:
            recv = spawn(["-m", "bodycast.cli.probe", "receiver", "--frames", str(frames),
                          "--duration-s", str(frames / 30.0 + 30), "--out", str(out)], env)
            time.sleep(1.0)
            if sensor == "service":  # the real sensor service, skeleton-file source, looping
                sen = spawn(["-m", "bodycast.cli", "sensor", "--source", "skeleton-file", "--input", inp, "--loop"], env)
            else:
                sen = spawn(["-m", "bodycast.cli.probe", "sensor", "--input", inp, "--frames", str(frames + 60),
                             "--warmup-s", "1.5"], env, stdout=subprocess.DEVNULL)
            recv.wait(timeout=frames / 30.0 + 40)
        finally:
            for p in (sen, recv, streamer):
                if p is not None:
                    stop(p)
        rep = json.loads(out.read_text())
    seqs = rep["seqs"]
    span = (max(seqs) - min(seqs) + 1) if seqs else 0  # net.skeleton seqs from the first decoded frame
    lat = rep["latency_ms"]
    return {"frames": len(lat), **percentiles(lat), "lost": int(span - len(set(seqs))),
            "upstream_p50_ms": percentiles(rep.get("upstream_ms", []))["p50_ms"],
            "last_hop_p50_ms": percentiles(rep.get("hop_ms", []))["p50_ms"],
            "decode_p50_ms": percentiles(rep.get("decode_ms", []))["p50_ms"],
            "mean_payload_bytes": round(rep["payload_bytes"] / max(1, rep["decoded"]), 2),
            "stages": [f"sensor ({'bodycast sensor --source skeleton-file' if sensor == 'service' else 'probe'})",
                       "bodycast streamer", "receiver (bus + skelcodec decode)"],
            "target_p99_ms": 5.0}


def add_arguments(p):
    p.add_argument("--frames", type=int, default=300, help="skeleton frames to send (30 Hz)")
    p.add_argument("--input", default=None, help="skeleton file to replay (default: the kinectron recording)")
    p.add_argument("--sensor", choices=("service", "probe"), default="service",
                   help="service: the real sensor (skeleton-file source); probe: bodycast.cli.probe sensor")
    p.add_argument("--json", action="store_true")


def run(args) -> int:
    print(f"bench latency: {args.frames} frames through sensor -> streamer -> receiver processes", file=sys.stderr)
    r = measure(args.frames, args.input, sensor=args.sensor)
    print(json.dumps(r) if args.json else "\n".join(f"{k:20s} {v}" for k, v in r.items()))
    return 0
