"""``bodycast bench link [--loss L] [--delay-ms D] [--rate-mbit R] [--cut-s S] [--sweep] --json``: the
whole stream over a bad link between two network namespaces (:class:`benchmarks.lib.netem.TwoHosts`).

Sender namespace: a sensor (``benchmarks.lib.probe sensor``: the kinectron recording at 30 Hz,
looping, stamped at publish), a rigger (``benchmarks.lib.probe rigger``: the MakeHuman body model with
a 2048 px texture, published 3 s after the stream starts) and the streamer with CURVE keys.
Receiver namespace: ``benchmarks.lib.probe receiver``, which decodes net.scan and net.skeleton (its
net.skeleton connections notice a dead link and reconnect: ``--reconnect-ms``). The link: rate R,
one-way delay D and random loss L each way (tc netem, or the user-space emulator where the kernel
has no sch_netem). ``--cut-s S`` pulls the link for S seconds, ``--cut-at-s`` after the rigger
publishes. Needs root and ``ip netns``.

Reported (:func:`summarise`): ``first_pose_s`` (rigger publish -> first pose animated on the
decoded scan), ``scan_s`` (-> scan decoded), skeleton latency ``p50_ms`` / ``p99_ms`` / ``max_ms``
(sensor stamp -> decoded frame), ``frames_sent`` (net.skeleton frames the streamer sent while the
receiver was up), ``frames_lost`` (sent but never shown: lost on the way, or waiting for a
keyframe after a gap; ``waiting`` splits the latter by reason), ``longest_freeze_s`` (the longest
time without a new pose), ``resync_s`` (with a cut: link back -> next pose), ``scan_messages``
(copies of net.scan that crossed the link: 1 unless the receiver lacked it), ``latency_trend_ms``
(median latency over the first and the last third of the run: equal when no backlog grows).
``--sweep`` runs the issue's set: 0, 1, 5 and 10 % loss, then a 5 s cut at 1 % loss, on the
given rate and delay, and reports each.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bodycast import curve

from .lib.netem import TwoHosts, can_make_namespaces
from .lib.options import kinectron_recording, positive_float, skeleton_file
from .lib.output import add_json_flag, emit, percentiles
from .lib.processes import stop

KEYFRAME_INTERVAL_S = 1.0  # the streamer's default: 30 frames at 30 Hz


def run_link(tmp: Path, rate_mbit: float = 6.38, delay_ms: float = 20.0, loss: float = 0.01, duration_s: float = 14.0,
             cut_s: float = 0.0, cut_at_s: float = 4.0, input_path: str | None = None, receiver_args: tuple = (),
             texture_px: int = 2048, streamer_env: dict | None = None, scan: bool = True, hosts=None,
             receiver=None, until=None) -> dict:
    """Run the scenario (see the module docstring); returns the receiver's report plus the
    rigger's publish, the cut's wall times and the link's mode and counters. ``scan=False``: no
    rigger (the skeleton stream alone on the link). ``hosts``: the two ends (default
    ``TwoHosts(rate_mbit, delay_ms, loss)``; :class:`benchmarks.lib.netem.OneHost` for loopback).
    ``receiver(tmp)``: (argv, env) of another receiving process than the probe receiver (the
    CURVE files are in ``tmp``: ``viewer.key_secret``, ``streamer.key``); the run then ends when
    ``until()`` is true, the receiver exits or ``duration_s`` + 30 s pass, and the report holds
    what the probe receiver would have written only if that process wrote ``tmp/recv.json``."""
    if hosts is None:
        why = can_make_namespaces()
        if why:
            raise OSError(f"bench link needs network namespaces: {why}")
        hosts = TwoHosts(rate_mbit, delay_ms, loss)
    recording = str(input_path or kinectron_recording())
    tmp = Path(tmp)
    for n in ("streamer", "viewer"):
        curve.generate(tmp, n)
    allow = tmp / "allow"
    allow.mkdir(exist_ok=True)
    (allow / "viewer.key").write_bytes((tmp / "viewer.key").read_bytes())
    from bodycast import paths
    base = dict(os.environ, PYTHONPATH=str(paths.ROOT), BODYCAST_LOG_LEVEL="info",
                BODYCAST_PORT_OFFSET=str(getattr(hosts, "port_offset", 0)))
    if cut_s:
        duration_s = max(duration_s, 3.0 + cut_at_s + cut_s + 6.0)
    cut = {}
    with hosts as net:
        env_s = dict(base, BODYCAST_STREAMER_CURVE_SECRET=str(tmp / "streamer.key_secret"),
                     BODYCAST_STREAMER_CURVE_ALLOW=str(allow), **(streamer_env or {}))
        env_r = dict(base, BODYCAST_HOST_STREAMER=net.ip_s)
        procs = []
        logs = {n: open(tmp / f"{n}.err", "w") for n in ("streamer", "receiver", "sensor", "rigger")}
        line = ""
        if receiver is None:
            argv = ["-m", "benchmarks.lib.probe", "receiver", "--duration-s", str(duration_s), "--out", str(tmp / "recv.json"),
                    "--curve-secret", str(tmp / "viewer.key_secret"), "--curve-server", str(tmp / "streamer.key"),
                    *receiver_args]
        else:
            argv, extra = receiver(tmp)
            env_r.update(extra)
        try:
            procs.append(net.spawn(net.s, ["-m", "bodycast.cli", "streamer"], env_s, stderr=logs["streamer"]))
            recv = net.spawn(net.r, argv, env_r, stderr=logs["receiver"])
            procs.append(recv)
            procs.append(net.spawn(net.s, ["-m", "benchmarks.lib.probe", "sensor", "--input", recording,
                                           "--duration-s", str(duration_s), "--warmup-s", "1.0"], env_s,
                                   stdout=subprocess.DEVNULL, stderr=logs["sensor"]))
            time.sleep(3.0)  # skeleton stream running before the scan arrives
            if scan:
                rig = net.spawn(net.s, ["-m", "benchmarks.lib.probe", "rigger", "--duration-s", str(duration_s),
                                        "--warmup-s", "0.3", "--texture-px", str(texture_px)], env_s,
                                stdout=subprocess.PIPE, stderr=logs["rigger"])
                procs.append(rig)
                line = rig.stdout.readline().decode()
            if cut_s:
                time.sleep(cut_at_s)
                cut["down_wall_ns"] = time.time_ns()
                net.cut(True)
                time.sleep(cut_s)
                net.cut(False)
                cut["up_wall_ns"] = time.time_ns()
            if until is None:
                recv.wait(timeout=duration_s + 30)
            else:
                end = time.monotonic() + duration_s + 30
                while recv.poll() is None and not until() and time.monotonic() < end:
                    time.sleep(0.25)
        finally:
            for p in procs:
                stop(p)
            for f in logs.values():
                f.close()
        out = tmp / "recv.json"
        rep = json.loads(out.read_text()) if receiver is None or out.exists() else {}
        rep["rigger"] = json.loads(line) if line.strip() else None
        rep["streamer_log"] = (tmp / "streamer.err").read_text()[-3000:]
        rep["link"] = net.mode
    rep["link_stats"] = net.emu_stats
    rep["cut"] = cut
    rep["link_params"] = {"rate_mbit": rate_mbit, "delay_ms": delay_ms, "loss": loss, "cut_s": cut_s}
    return rep


def summarise(rep: dict) -> dict:
    """The figures of one run (see the module docstring) from :func:`run_link`'s report."""
    rig = rep.get("rigger") or {}
    t0 = rig.get("published_wall_ns")
    lat = np.asarray(rep["latency_ms"], np.float64)
    stamps = np.asarray(rep.get("stamp_ns", []), np.int64)
    shown = stamps + (lat * 1e6).astype(np.int64)  # wall clock when each frame was decoded
    seqs = rep.get("seqs", [])
    sent = (max(seqs) - min(seqs) + 1) if seqs else 0
    out = {"first_pose_s": round((rep["first_pose_wall_ns"] - t0) / 1e9, 3) if t0 and rep.get("first_pose_wall_ns") else None,
           "scan_s": round((rep["scan_decoded_wall_ns"] - t0) / 1e9, 3) if t0 and rep.get("scan_decoded_wall_ns") else None,
           "scan_bytes": rep.get("scan_bytes"), **percentiles(lat.tolist()),
           "frames_sent": int(sent), "frames_shown": int(len(set(seqs))), "frames_lost": int(sent - len(set(seqs))),
           "waiting": rep.get("waiting", {}),
           "longest_freeze_s": round(float(np.diff(np.sort(shown)).max()) / 1e9, 3) if len(shown) > 1 else None,
           "scan_messages": rep.get("scan_messages"), "link": rep.get("link"), **rep.get("link_params", {})}
    if len(lat) >= 9:
        k = len(lat) // 3
        out["latency_trend_ms"] = [round(float(np.median(lat[:k])), 2), round(float(np.median(lat[-k:])), 2)]
    cut = rep.get("cut") or {}
    if cut.get("up_wall_ns"):
        after = shown[shown > cut["up_wall_ns"]]
        out["resync_s"] = round(float(after.min() - cut["up_wall_ns"]) / 1e9, 3) if len(after) else None
        out["keyframe_interval_s"] = KEYFRAME_INTERVAL_S
        during = (shown > cut["down_wall_ns"]) & (shown <= cut["up_wall_ns"])
        out["frames_shown_during_cut"] = int(during.sum())
    if rep.get("drops"):
        out["drops"] = rep["drops"]
    return out


def measure(rate_mbit: float = 6.38, delay_ms: float = 20.0, loss: float = 0.01, cut_s: float = 0.0,
            duration_s: float = 14.0, input_path: str | None = None) -> dict:
    with tempfile.TemporaryDirectory() as d:
        return summarise(run_link(Path(d), rate_mbit, delay_ms, loss, duration_s, cut_s, input_path=input_path))


def loss_fraction(s: str) -> float:
    """A loss probability 0 <= L < 1 (``0.05``), or a percentage (``5%``)."""
    import argparse
    try:
        v = float(s[:-1]) / 100 if s.endswith("%") else float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} is not a loss fraction (0.05 or 5%)") from None
    if not 0 <= v < 1:
        raise argparse.ArgumentTypeError(f"loss {s} must be in [0, 1)")
    return v


def add_arguments(p):
    p.add_argument("--loss", type=loss_fraction, default=0.01, help="random loss each way: 0.05 or 5%%")
    p.add_argument("--delay-ms", type=positive_float, default=20.0, help="one-way delay, ms")
    p.add_argument("--rate-mbit", type=positive_float, default=6.38, help="link rate, Mbit/s")
    p.add_argument("--cut-s", type=float, default=0.0, help="pull the link this long, 4 s after the scan is published")
    p.add_argument("--duration-s", type=positive_float, default=14.0, help="receiver run time (longer with a cut)")
    p.add_argument("--input", type=skeleton_file, default=None, help="skeleton file (default: the kinectron recording)")
    p.add_argument("--sweep", action="store_true", help="0, 1, 5, 10 %% loss and a 5 s cut at 1 %%")
    add_json_flag(p)


def run(args) -> int:
    if args.cut_s < 0:
        raise ValueError(f"--cut-s {args.cut_s}: must be >= 0")
    if not args.sweep:
        return emit(measure(args.rate_mbit, args.delay_ms, args.loss, args.cut_s, args.duration_s, args.input), args.json)
    runs = {}
    for name, loss, cut in (("loss_0", 0.0, 0.0), ("loss_1", 0.01, 0.0), ("loss_5", 0.05, 0.0), ("loss_10", 0.10, 0.0),
                            ("cut_5s", 0.01, 5.0)):
        print(f"bench link: {name}", file=sys.stderr)
        runs[name] = measure(args.rate_mbit, args.delay_ms, loss, cut, args.duration_s, args.input)
    return emit(runs, args.json)
