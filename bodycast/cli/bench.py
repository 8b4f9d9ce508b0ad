"""``bodycast bench NAME``: benchmarks (speed targets live here, never in timed tests).

Each benchmark module has ``add_arguments(parser)`` and ``run(args) -> int`` and prints one JSON
object with ``--json``.
"""
from __future__ import annotations

import argparse
import importlib
import sys

BENCHES = {
    "skeleton": ("bodycast.cli.bench_skeleton", "skeleton codec bytes per frame and errors on a recording"),
    "latency": ("bodycast.cli.bench_latency", "sensor publish to decoded pose at the receiver, every service on loopback"),
    "fanout": ("bodycast.cli.bench_fanout", "one streamer to N receivers through a relay"),
    "sensor": ("bodycast.cli.bench_sensor", "synthetic sensor render time per frame"),
    "segmenter": ("bodycast.cli.bench_segmenter", "mask + mesh time per frame"),
    "rigger": ("bodycast.cli.bench_rigger", "time to build the body model from a capture"),
    "viewer": ("bodycast.cli.bench_viewer", "skinning ms per frame and offscreen render fps"),
}


def add_arguments(p: argparse.ArgumentParser):
    p.add_argument("name", choices=sorted(BENCHES), help="; ".join(f"{k}: {v[1]}" for k, v in BENCHES.items()))
    p.add_argument("rest", nargs=argparse.REMAINDER, help="the benchmark's own options")


def run(args) -> int:
    mod = importlib.import_module(BENCHES[args.name][0])
    p = argparse.ArgumentParser(prog=f"bodycast bench {args.name}", description=BENCHES[args.name][1])
    mod.add_arguments(p)
    return int(mod.run(p.parse_args(args.rest)) or 0)


if __name__ == "__main__":
    sys.exit(run(argparse.Namespace(name=sys.argv[1], rest=sys.argv[2:])))
