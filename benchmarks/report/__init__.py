"""``bodycast bench report [--out DIR] [--quick]``: the benchmarks the thesis's tables need, beside
its published figures.

Runs, with progress bars on stderr (:mod:`.runner`), and writes into DIR (default ``out/report``)
``report.md`` (:mod:`.markdown`), ``report.json`` (every figure the markdown shows, and more; no
path of this machine: :mod:`.writer`) and matplotlib PNG plots (:mod:`.plots`):

1. bandwidth per stage on the bus (:mod:`.bandwidth`) beside the thesis's Table 9.1;
2. the baselines (:mod:`benchmarks.baselines`, with :mod:`benchmarks.skeleton`'s codec figures) on
   the real Kinect v2 recording and our model;
3. reduction against the number of animated frames, against direct Kinect streaming and against
   Mekuria et al. (Tables 9.2 and 9.3), for bodycast and for the thesis (``reduction.png``;
   :mod:`.tables`);
4. processing, scan transmission and skeleton frame times as min / max / mean beside Table 9.4
   (:mod:`benchmarks.scan` runs, :mod:`benchmarks.latency` frames; ``times.png``);
5. fidelity of the moving body for skin (DQS, LBS) and cages, with and without sensor
   imperfections, per person (:mod:`benchmarks.fidelity`): a table, error over time
   (``fidelity_error.png``) and the worst frames rendered (``worst-*.png``);
6. the machine (its load included), the commit and the date (:mod:`benchmarks.lib.machine`).

The other benchmarks are left out (:data:`LEFT_OUT` says why for each); the README's "The stream
at its limits" quotes them, each run alone.

``--quick`` (the test suite runs it; <= 3 minutes here): 3 scan runs, 150 latency frames, one
person and two fidelity configurations on 12 frames. The full report (<= 20 minutes here): 10
scan runs, 600 latency frames, two persons (MakeHuman and the issue's ``rigify-tall`` test person,
:mod:`benchmarks.lib.persons`) x {skin DQS, skin LBS, cages} x imperfections {off, on}, each on 90
frames spread evenly over the motion phase (~0.5 s per frame here).

A section that fails is written as a marked gap with its error (and the exit status is 1); the
others still run. Figures are measured in this run only, never copied from elsewhere; the
thesis's are its published ones (:data:`benchmarks.report.tables.THESIS`).
"""
from __future__ import annotations

import argparse
from pathlib import Path

from bodycast import paths

#: the benchmarks the report runs (their measurement, at the report's sizes)
RUNS = ("scan", "baselines", "skeleton", "latency", "fidelity")
#: benchmark -> why the report leaves it out; with RUNS, every ``bodycast bench`` name but this one
LEFT_OUT = {
    "fuzz": "a robustness check (crashes, hangs, rejections by reason), not a figure; no thesis table",
    "rigger": "its build time is inside scan's processing time, which the report gives",
    "sensor": "one service's speed; no thesis table",
    "segmenter": "one service's speed; no thesis table",
    "viewer": "one service's speed; no thesis table",
    "replay": "the replay tool's timing; no thesis table",
    "fanout": "many receivers through relays; no thesis table",
    "glass": "the pose on screen; no thesis table (with --link it needs root and network namespaces)",
    "link": "needs root and network namespaces",
    "web": "needs a headless browser (playwright's)",
    "pose": "needs the device environment (mediapipe)",
}
DESCRIPTION = ("The benchmarks the thesis's tables need, beside its published figures: report.md, report.json\n"
               "and PNG plots in DIR (no path of this machine in them).\n\n"
               "Runs: bus bandwidth per stage, " + ", ".join(RUNS) + ".\nLeaves out (run each alone):\n"
               + "\n".join(f"  {k}: {v}" for k, v in LEFT_OUT.items()))


def output_dir(s: str) -> str:
    """A folder to write into (made when missing); an existing file is a usage error."""
    p = Path(s)
    if p.exists() and not p.is_dir():
        raise argparse.ArgumentTypeError(f"{s}: exists and is not a folder")
    return s


def add_arguments(p):
    p.add_argument("--out", type=output_dir, default=str(paths.ROOT / "out" / "report"), metavar="DIR",
                   help="folder for report.md, report.json and the PNG plots (default out/report)")
    p.add_argument("--quick", action="store_true", help="fewer runs, frames, persons and configurations (<= 3 min)")


def run(args) -> int:
    from .runner import FULL, QUICK, build, failed
    from .writer import write

    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    out = build(out_dir, QUICK if args.quick else FULL, bool(args.quick))
    md = write(out, out_dir)
    bad = failed(out)
    print(f"bench report: {md} ({out['elapsed_s']:.0f} s)" + (f"; failed sections: {', '.join(bad)}" if bad else ""))
    return 1 if bad else 0
