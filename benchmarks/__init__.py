"""``bodycast bench NAME``: benchmarks (speed targets live here, never in timed tests).

A top-level package above the services: a benchmark measures the floor (``bodycast``) and the
services and may import both, never the CLI; the CLI knows it only by module name (``bodycast
bench`` dispatches here). Each benchmark module has ``add_arguments(parser)`` and ``run(args) -> int``;
``--json`` prints one JSON object (:mod:`benchmarks.lib.output`). Run one as
``bodycast bench NAME [options]``.

Layout: every module here is one command named in :data:`BENCHES` (``report`` is a package:
runner, bandwidth, tables, plots, markdown, writer); what they share is in :mod:`benchmarks.lib`, among it
``benchmarks.lib.probe``, the stand-in ends (sensor, rigger, receivers) that benchmarks and tests
spawn as ``python -m benchmarks.lib.probe ROLE``.
"""
from __future__ import annotations

import argparse
import textwrap

from bodycast.arguments import command

# name -> one-line description; the benchmark is the module benchmarks.<name>
BENCHES = {
    "skeleton": "skeleton codec bytes per frame and errors on a recording",
    "latency": "sensor publish to decoded pose at the receiver, every service on loopback",
    "fanout": "one streamer to N receivers through a tree of relays (D levels, F per relay)",
    "link": "the stream over a bad link between two network namespaces: loss, delay, rate, a cut",
    "sensor": "synthetic sensor render time per frame",
    "segmenter": "mask + mesh time per frame",
    "rigger": "time to build the body model from a capture",
    "viewer": "skinning ms per frame and offscreen render fps",
    "glass": "sensor stamp to the rendered frame that first shows the pose, headless viewer, loopback or --link",
    "web": "skeleton frame at the viewer to the pose applied in a headless browser's web page (WebXR page)",
    "replay": "how closely bodycast replay keeps a recording's timing (send and receive error)",
    "fidelity": "the moving body at the receiver against the ground truth: surface error, silhouette IoU, per part",
    "scan": "body scan bytes on net.scan, processing time and capture to first animated pose on loopback",
    "baselines": "the thesis's wire formats, float32+zstd, VMC/OSC, raw Kinect, Mekuria, Draco, beside ours",
    "report": "bus bandwidth, scan, baselines, skeleton, latency and fidelity beside the thesis's tables: "
              "report.md, report.json and plots (the others run alone: bench report --help says why)",
    "pose": "the pose service's skeleton from colour and depth against the synthetic truth: joint error, jitter, ms per frame",
    "fuzz": "every decoder of outside bytes (skeleton, scan, envelope, MCAP) fed mutated inputs: crashes, hangs, rejections by reason, worst ms",
}


#: ``bodycast bench --help``: every benchmark on its own line
DESCRIPTION = ("The benchmarks, speed targets included (never timed tests):\n\n"
               + "\n".join(textwrap.fill(v, 100, initial_indent=f"  {k:<10} ", subsequent_indent=" " * 13)
                           for k, v in BENCHES.items())
               + "\n\nbodycast bench NAME --help: that benchmark's options")


def module_of(name: str) -> str:
    """The module of benchmark ``name`` (``benchmarks.<name>``)."""
    return f"{__name__}.{name}"


def add_arguments(p: argparse.ArgumentParser):
    p.add_argument("name", choices=sorted(BENCHES), help="the benchmark (each is described above)")
    p.add_argument("rest", nargs=argparse.REMAINDER, help="the benchmark's own options")


def run(args) -> int:
    p, mod = command(f"bodycast bench {args.name}", module_of(args.name), BENCHES[args.name])
    args._prog = p.prog  # the CLI names "bodycast bench NAME" when it reports this run's error
    return int(mod.run(p.parse_args(args.rest)) or 0)
