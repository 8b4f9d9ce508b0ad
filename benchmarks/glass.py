"""``bodycast bench glass [--link] [--frames N] [--runs R] [--size WxH] [--json]``: sensor stamp ->
the rendered frame that first shows that pose, at a headless viewer (latency to the glass).

The pipeline of ``bodycast bench link`` (:func:`benchmarks.link.run_link`), with the real viewer
as the receiver: the sensor stand-in (``benchmarks.probe sensor``: the kinectron recording at
30 Hz, each frame stamped with the wall clock at publish), the streamer with CURVE keys, the
rigger stand-in (the default person: the MakeHuman body with a 2048 px texture) and ``bodycast
viewer --frame-log FILE``: headless, offscreen (llvmpipe), each pose rendered once as soon as its
jitter buffer lets it go (``services.viewer.loops.frames``). On loopback (:class:`OneHost`) or,
with ``--link``, between two network namespaces over a link of ``--rate-mbit`` (6.38), one-way
``--delay-ms`` (20) and ``--loss`` (1 %) each way (:class:`benchmarks.netem.TwoHosts`). The
viewer's settings come from the environment as usual (``BODYCAST_VIEWER_JITTER_FLOOR_MS=50
BODYCAST_VIEWER_JITTER_MS=50``: the old fixed 50 ms buffer).

Per rendered pose the viewer logs when the render call returned (wall clock; both "hosts" share
it); after ``--warmup-s`` from the first pose on the body model, ``--frames`` poses are measured:

* ``p50_ms`` / ``p99_ms`` / ``max_ms``: sensor stamp -> render returned (the glass);
* ``parts``: ``network`` (stamp -> the viewer's bus read it), ``buffer`` (read -> out of the
  jitter buffer), ``render`` (-> render returned: skinning, scene, draw), each p50 / p99 / max;
  they add up to the glass;
* ``delay_ms``: the jitter buffer's playout delay the poses were due by (p50 / max);
  ``jitter_ms``: its arrival-jitter estimate (median); ``unsure_arrivals``: arrivals it left out
  of the estimate (read after a render: see services/viewer/jitter.py);
* ``poses_not_shown``: poses in the measured span never rendered (lost on the link, dropped late
  or skipped by a busy renderer);
* ``target_p99_ms``: 33 on loopback (one frame at 30 Hz), 60 over the link (its 20 ms + 40 ms).

With ``--runs R`` the headline figures are the medians over R runs (``each_run`` lists them).
Targets are the benchmark's; the tests check behaviour only.
"""
from __future__ import annotations

import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from .link import loss_fraction, run_link
from .lib.machine import load
from .lib.netem import OneHost
from .lib.options import positive_float, positive_int, skeleton_file
from .lib.output import add_json_flag, emit, median, medians, percentiles
from .lib.ports import free_offset

TARGET_LOOPBACK_P99_MS = 1000.0 / 30  # one frame at 30 Hz
TARGET_LINK_EXTRA_MS = 40.0  # over the link: its one-way delay + this
RATE_HZ = 30.0


def read_log(path: Path) -> list[dict]:
    """The viewer's frame log (:class:`services.viewer.loops.FrameLog`), whole lines only."""
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except ValueError:  # a line being written
            pass
    return out


def measured(recs: list[dict], frames: int, warmup_s: float) -> list[dict]:
    """The poses measured: rendered on a body model, from ``warmup_s`` after the first such render,
    at most ``frames`` of them, in render order."""
    recs = sorted((r for r in recs if r.get("scan_id") is not None), key=lambda r: r["shown_s"])
    if not recs:
        return []
    t0 = recs[0]["shown_s"] + warmup_s
    return [r for r in recs if r["shown_s"] >= t0][:frames]


def summarise(recs: list[dict]) -> dict:
    """The figures of the module docstring from the measured frame-log records."""
    a = {k: np.array([r[k] for r in recs], np.float64) for k in
         ("stamp_ns", "shown_wall_ns", "recv_wall_ns", "arrival_s", "applied_s", "shown_s")}
    glass = (a["shown_wall_ns"] - a["stamp_ns"]) / 1e6
    parts = {"network": (a["recv_wall_ns"] - a["stamp_ns"]) / 1e6, "buffer": (a["applied_s"] - a["arrival_s"]) * 1e3,
             "render": (a["shown_s"] - a["applied_s"]) * 1e3}
    seqs = sorted({int(r["seq"]) for r in recs})
    delay = [r["delay_ms"] for r in recs if r.get("delay_ms") is not None]
    unsure = [r["unsure"] for r in recs if r.get("unsure") is not None]
    return {"frames": len(recs), **percentiles(glass.tolist()),
            "parts": {k: percentiles(v.tolist()) for k, v in parts.items()},
            "delay_ms": {"p50_ms": median(delay), "max_ms": round(max(delay), 3) if delay else None},
            "jitter_ms": median([r.get("jitter_ms") for r in recs]),
            "unsure_arrivals": (unsure[-1] - unsure[0]) if unsure else None,
            "poses_not_shown": (seqs[-1] - seqs[0] + 1 - len(seqs)) if seqs else 0}


def measure_once(link: bool, frames: int = 300, size: str = "1280x720", warmup_s: float = 3.0,
                 rate_mbit: float = 6.38, delay_ms: float = 20.0, loss: float = 0.01, input_path: str | None = None) -> dict:
    """One run: the pipeline up until ``frames`` poses past the warm-up were rendered."""
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        log = tmp / "frames.jsonl"

        def viewer(tmp):
            return (["-m", "bodycast.cli", "viewer", "--frame-log", str(log), "--size", size, "--camera", "front"],
                    {"BODYCAST_VIEWER_CURVE_SECRET": str(tmp / "viewer.key_secret"),
                     "BODYCAST_VIEWER_CURVE_SERVER": str(tmp / "streamer.key")})

        duration_s = 20.0 + warmup_s + frames / RATE_HZ  # the scan, start-up, warm-up, then the poses
        rep = run_link(tmp, rate_mbit, delay_ms, loss, duration_s, hosts=None if link else OneHost(free_offset()),
                       input_path=input_path, receiver=viewer,
                       until=lambda: len(measured(read_log(log), frames, warmup_s)) >= frames)
        recs = measured(read_log(log), frames, warmup_s)
        if not recs:
            err = (tmp / "receiver.err").read_text()[-1500:]
            raise RuntimeError(f"bench glass: the viewer rendered no pose on the body model; its log ends: {err}")
    out = summarise(recs)
    out["link"] = rep.get("link")
    out.update(load())  # this run's, for each_run
    return out


def measure(link: bool = False, frames: int = 300, runs: int = 1, size: str = "1280x720", warmup_s: float = 3.0,
            rate_mbit: float = 6.38, delay_ms: float = 20.0, loss: float = 0.01, input_path: str | None = None) -> dict:
    """``runs`` runs of :func:`measure_once`; headline figures are their medians."""
    each = []
    for k in range(runs):
        print(f"bench glass: run {k + 1}/{runs} ({'link' if link else 'loopback'}, {frames} poses at {size})",
              file=sys.stderr)
        each.append(measure_once(link, frames, size, warmup_s, rate_mbit, delay_ms, loss, input_path))
    keys = ("p50_ms", "p99_ms", "max_ms")
    out = {"frames": sum(r["frames"] for r in each), "runs": runs,
           **medians(each, (*keys, "parts", "delay_ms", "jitter_ms", "unsure_arrivals")),
           "poses_not_shown": sum(r["poses_not_shown"] for r in each), "link": each[0]["link"], "size": size}
    target = TARGET_LINK_EXTRA_MS + delay_ms if link else TARGET_LOOPBACK_P99_MS
    out["target_p99_ms"] = round(target, 1)
    out["meets_target"] = out["p99_ms"] is not None and out["p99_ms"] <= target
    if link:
        out.update(rate_mbit=rate_mbit, delay_ms_link=delay_ms, loss=loss)
    out["jitter_settings"] = {k: v for k, v in os.environ.items() if k.startswith("BODYCAST_VIEWER_JITTER")}
    if runs > 1:
        out["each_run"] = [{k: r[k] for k in (*keys, "poses_not_shown", "load_avg_1m")} for r in each]
    return out


def add_arguments(p):
    p.add_argument("--link", action="store_true", help="over the two-namespace link (needs root and ip netns)")
    p.add_argument("--frames", type=positive_int, default=300, help="poses measured per run (30 Hz)")
    p.add_argument("--runs", type=positive_int, default=1, help="repeat; report medians over the runs")
    p.add_argument("--size", default="1280x720", help="the viewer's render size WxH (its default)")
    p.add_argument("--warmup-s", type=positive_float, default=3.0, help="seconds of poses before measuring")
    p.add_argument("--loss", type=loss_fraction, default=0.01, help="--link: random loss each way, 0.01 or 1%%")
    p.add_argument("--delay-ms", type=positive_float, default=20.0, help="--link: one-way delay, ms")
    p.add_argument("--rate-mbit", type=positive_float, default=6.38, help="--link: rate, Mbit/s")
    p.add_argument("--input", type=skeleton_file, default=None, help="skeleton file (default: the kinectron recording)")
    add_json_flag(p)


def run(args) -> int:
    from services.viewer.settings import parse_size
    parse_size(args.size)  # a bad size fails here, not in the viewer process
    return emit(measure(args.link, args.frames, args.runs, args.size, args.warmup_s, args.rate_mbit, args.delay_ms,
                        args.loss, args.input), args.json)
