"""``bodycast bench fanout --receivers N [--depth D] [--fanout F] [--plot FILE.png]``: one streamer
to N receivers through a tree of relays.

Processes on loopback: a sensor (``benchmarks.lib.probe sensor``: a skeleton file at 30 Hz, stamped at
publish), the streamer, ``D`` levels of ``bodycast relay`` (level 1 is one relay fed by the
streamer; each relay feeds up to ``F`` relays of the next level, default 4; the last level has
``F ** (D - 1)`` relays, or fewer where that would give a relay under 32 receivers:
:func:`tree_shape`) and the receivers, spread
round-robin over the last level's relays, ``--per-process`` of them per process
(``benchmarks.lib.probe fanout``: one SUB socket per receiver, raw frames; per message the transport
sequence and the codec frame's own CRC are checked with C-speed calls only, so a small machine
can hold 1000 of them and the figures are the relays', not the receivers'). Relays and
receivers use one TCP path per hop (``--paths 2``: both, as over lossy links).

The sensor first sends ``WARMUP_FRAMES`` frames while the subscriptions settle; the next
``--frames`` frames (by the streamer's transport sequence, which relays forward unchanged) are
measured at every receiver. ``p50_ms`` / ``p99_ms`` / ``max_ms``: sensor stamp -> receiver;
``tree``: streamer send -> receiver (the relay tree alone); ``frames_lost``: measured frames times
receivers minus frames received; ``corrupt``: bad CRC or envelope; ``gaps``: sequence gaps seen.

``--plot FILE.png`` measures the grid ``--sweep-receivers`` x ``--sweep-depths`` (default 10, 100,
1000 receivers x depth 1, 2, 3) and draws p99 (and p50) against receivers, one line per depth;
the JSON then holds every point. Target: 1000 receivers, p99 <= 50 ms, nothing lost.
"""
from __future__ import annotations

import json
import math
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bodycast import registry

from .lib.options import kinectron_recording, positive_int, skeleton_file
from .lib.output import add_json_flag, emit, percentiles
from .lib.processes import loopback_env, spawn, stop

WARMUP_FRAMES = 60
TARGET_P99_MS = 50.0
PORT_STEP = 150  # one relay's ports (topics 5631-5682, health 5706) fit in this span
MIN_PER_LEAF = 32  # receivers per relay of the last level, at least (where the tree could be wider)


def tree_shape(receivers: int, depth: int, fanout: int, per_leaf: int = MIN_PER_LEAF) -> list[int]:
    """Relays per level, level 1 first: the last level ``fanout ** (depth - 1)`` wide but no wider
    than gives each of its relays ``per_leaf`` receivers (a tree of 73 relays for 100 receivers
    would measure this machine's process count, not relays), each level above ``ceil(next / fanout)``."""
    if depth < 1 or fanout < 1 or receivers < 1 or per_leaf < 1:
        raise ValueError("receivers, depth, fanout and per_leaf must be >= 1")
    levels = [max(1, min(fanout ** (depth - 1), math.ceil(receivers / per_leaf)))]
    while len(levels) < depth:
        levels.insert(0, math.ceil(levels[0] / fanout))
    return levels


def measure(receivers: int = 100, depth: int = 1, fanout: int = 4, frames: int = 300, per_process: int = 250,
            input_path: str | None = None, paths: int = 1, per_leaf: int = MIN_PER_LEAF) -> dict:
    shape = tree_shape(receivers, depth, fanout, per_leaf)
    n_relays = sum(shape)
    # every relay's ports (registry ports up to ~5710 + its offset) under the ephemeral range
    # (32768+), where the kernel hands out client ports and a bind can fail "Address in use"
    top = 32768 - 5800 - PORT_STEP * (n_relays + 2)
    base = random.randrange(1000, max(top, 1001), PORT_STEP)
    env_s = loopback_env(base)
    skel = registry.load().topic("net.skeleton")
    two = "1" if paths == 2 else "0"
    inp = str(input_path or kinectron_recording())
    first, last = WARMUP_FRAMES + 1, WARMUP_FRAMES + frames
    procs, outs = [], []
    t_start = time.monotonic()
    with tempfile.TemporaryDirectory() as d:
        try:
            procs.append(spawn(["-m", "bodycast.cli", "streamer"], dict(env_s, BODYCAST_STREAMER_SKELETON_TWO_PATHS=two)))
            # relays level by level; relay k of level L has offset base + PORT_STEP * (its index + 1)
            offsets, parents = [], [base]
            k = 0
            for width in shape:
                level = []
                for i in range(width):
                    k += 1
                    off = base + PORT_STEP * k
                    env = dict(loopback_env(off), BODYCAST_RELAY_UPSTREAM_PORT_OFFSET=str(parents[i // fanout]),
                               BODYCAST_RELAY_TOPICS="net.skeleton", BODYCAST_RELAY_SKELETON_TWO_PATHS=two)
                    procs.append(spawn(["-m", "bodycast.cli", "relay"], env))
                    level.append(off)
                offsets.append(level)
                parents = level
            leaves = [f"tcp://127.0.0.1:{skel.port + off}" for off in offsets[-1]]
            n_proc = math.ceil(receivers / per_process)
            recv_procs, left, start = [], receivers, 0
            for j in range(n_proc):
                cnt = min(per_process, left)
                left -= cnt
                out = Path(d) / f"fan{j}.json"
                outs.append(out)
                eps = [leaves[(start + i) % len(leaves)] for i in range(min(cnt, len(leaves)))]
                start += cnt
                p = spawn(["-m", "benchmarks.lib.probe", "fanout", "--count", str(cnt), "--endpoints", ",".join(eps),
                           "--first", str(first), "--last", str(last), "--duration-s", str((frames + WARMUP_FRAMES) / 30.0 + 40),
                           "--out", str(out)] + (["--one-path"] if paths == 1 else []), env_s, stdout=subprocess.PIPE)
                recv_procs.append(p)
                procs.append(p)
            for p in recv_procs:
                p.stdout.readline()  # "ready"
            time.sleep(1.0 + 0.2 * depth)  # connections and subscriptions settle (the warm-up frames cover the rest)
            print(f"bench fanout: {receivers} receivers on {n_relays} relays {shape}, sending {WARMUP_FRAMES} + {frames} frames",
                  file=sys.stderr)
            sensor = spawn(["-m", "benchmarks.lib.probe", "sensor", "--input", inp, "--frames", str(WARMUP_FRAMES + frames + 30),
                            "--warmup-s", "0.5"], env_s, stdout=subprocess.PIPE)
            procs.append(sensor)
            sent = json.loads(sensor.communicate(timeout=(WARMUP_FRAMES + frames) / 30.0 + 30)[0].decode().strip().splitlines()[-1])["sent"]
            for p in recv_procs:
                p.wait(timeout=60)
        finally:
            for p in reversed(procs):
                stop(p)
        reps = [json.loads(o.read_text()) for o in outs]
    lat = [x for r in reps for x in r["latency_ms"]]
    tree = [x for r in reps for x in r["tree_ms"]]
    received = [n for r in reps for n in r["received"]]
    return {"receivers": len(received), "depth": depth, "fanout": fanout, "relays_per_level": shape,
            "frames": frames, "sensor_sent": sent, **percentiles(lat), "tree": percentiles(tree),
            "frames_lost": int(sum(max(0, frames - n) for n in received)),
            "corrupt": sum(r["corrupt"] for r in reps), "gaps": sum(r["gaps"] for r in reps),
            "paths": paths, "receiver_processes": len(reps), "wall_s": round(time.monotonic() - t_start, 1),
            "target_p99_ms": TARGET_P99_MS}


def plot(points: list[dict], path: str, fanout: int) -> None:
    """p99 (solid) and p50 (dashed) latency against receivers, one colour per depth."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=120)
    for i, depth in enumerate(sorted({p["depth"] for p in points})):
        pts = sorted((p for p in points if p["depth"] == depth), key=lambda p: p["receivers"])
        x = [p["receivers"] for p in pts]
        c = f"C{i}"
        ax.plot(x, [p["p99_ms"] for p in pts], "o-", color=c, label=f"depth {depth} p99")
        ax.plot(x, [p["p50_ms"] for p in pts], "s--", color=c, alpha=0.6, label=f"depth {depth} p50")
        for p in pts:
            if p["frames_lost"]:
                ax.annotate(f"{p['frames_lost']} lost", (p["receivers"], p["p99_ms"]), fontsize=7)
    ax.axhline(TARGET_P99_MS, color="grey", lw=0.8, ls=":", label=f"target p99 {TARGET_P99_MS:g} ms")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("receivers")
    ax.set_ylabel("sensor stamp -> receiver, ms")
    ax.set_title(f"bodycast relay tree, fan-out {fanout} per relay, all on one host", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _int_list(s: str) -> list[int]:
    from .lib.options import positive_int as pi
    return [pi(x) for x in s.split(",") if x.strip()]


def add_arguments(p):
    p.add_argument("--receivers", type=positive_int, default=100)
    p.add_argument("--depth", type=positive_int, default=1, help="levels of relays between the streamer and the receivers")
    p.add_argument("--fanout", type=positive_int, default=4, help="relays fed by each relay of the level above")
    p.add_argument("--frames", type=positive_int, default=300, help="frames measured (after the warm-up)")
    p.add_argument("--per-process", type=positive_int, default=250, help="receivers per receiving process")
    p.add_argument("--paths", type=int, choices=(1, 2), default=1, help="TCP paths per hop for net.skeleton")
    p.add_argument("--input", type=skeleton_file, default=None, help="skeleton file to replay (default: the kinectron recording)")
    p.add_argument("--plot", default=None, metavar="FILE.png", help="measure the sweep grid and draw p99 against receivers")
    p.add_argument("--sweep-receivers", type=_int_list, default=[10, 100, 1000])
    p.add_argument("--sweep-depths", type=_int_list, default=[1, 2, 3])
    add_json_flag(p)


def run(args) -> int:
    if not args.plot:
        return emit(measure(args.receivers, args.depth, args.fanout, args.frames, args.per_process, args.input,
                            args.paths), args.json)
    if not args.plot.lower().endswith(".png"):
        raise ValueError(f"--plot {args.plot}: the plot is written as PNG; name a .png file")
    Path(args.plot).parent.mkdir(parents=True, exist_ok=True)
    points = []
    for depth in args.sweep_depths:
        for n in args.sweep_receivers:
            r = measure(n, depth, args.fanout, args.frames, args.per_process, args.input, args.paths)
            print(f"bench fanout: depth {depth}, {n} receivers: p99 {r['p99_ms']} ms, lost {r['frames_lost']}",
                  file=sys.stderr)
            points.append(r)
    plot(points, args.plot, args.fanout)
    return emit({"plot": args.plot, "fanout": args.fanout, "points": points}, args.json)
