"""``bodycast info FILE.mcap|FOLDER [FILE.mcap ...] [--json]``: what a recording holds.

A series (``bodycast record --split-size/--split-duration``) is summed over its parts, given as
its folder, its files in order, or its first file (``rec_0000.mcap``: the parts after it are
found; :func:`bodycast.mcapio.series`); ``files`` lists each part's messages and whether it is
truncated.

Per topic: message count, recorded bytes (the payload frames, as stored), mean rate (Hz, from
the first to the last receive time), duration; whole-file start and duration. A file cut off
mid-write (recorder killed) is reported as ``truncated after N messages: <why>`` with what was
readable, exit 0. A missing or non-MCAP file is a one-line error, exit 2.
"""
from __future__ import annotations

import json
import sys
import time

from . import mcapio

DESCRIPTION = __doc__


def add_arguments(p):
    p.add_argument("file", nargs="+", metavar="FILE.mcap", help="a recording, a series' folder, its files or its first file")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def summarize(path) -> dict:
    """Read the whole file (a path, or a list of paths: a series); raises OSError / ValueError for
    missing or non-bodycast files."""
    paths = [path] if isinstance(path, str) else list(path)
    res = mcapio.SeriesResult()
    topics: dict[str, dict] = {}
    for r in mcapio.read_series(paths, result=res):
        t = topics.get(r.topic)
        if t is None:
            t = topics[r.topic] = {"messages": 0, "bytes": 0, "first_ns": r.log_time_ns, "last_ns": r.log_time_ns,
                                   "latched": r.latched}
        t["messages"] += 1
        t["bytes"] += sum(len(p) for p in r.parts)
        t["first_ns"] = min(t["first_ns"], r.log_time_ns)
        t["last_ns"] = max(t["last_ns"], r.log_time_ns)
    for name, t in topics.items():
        d = (t["last_ns"] - t["first_ns"]) / 1e9
        t["duration_s"] = round(d, 6)
        t["rate_hz"] = round((t["messages"] - 1) / d, 3) if d > 0 else 0.0
        t["schema"] = res.channels.get(name, {}).get("schema", "")
    first = min((t["first_ns"] for t in topics.values()), default=0)
    last = max((t["last_ns"] for t in topics.values()), default=0)
    n = sum(t["messages"] for t in topics.values())
    return {"file": paths[0] if len(paths) == 1 else " ".join(paths), "files": res.files, "messages": n, "bytes": sum(t["bytes"] for t in topics.values()),
            "start_ns": first, "duration_s": round((last - first) / 1e9, 6), "truncated": res.truncated,
            "error": res.error, "topics": dict(sorted(topics.items()))}


def format_text(s: dict) -> str:
    start = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(s["start_ns"] / 1e9)) if s["start_ns"] else "-"
    lines = [f"file:      {s['file']}", f"start:     {start}", f"duration:  {s['duration_s']:.3f} s",
             f"messages:  {s['messages']} ({s['bytes']} bytes)"]
    if len(s.get("files", [])) > 1:
        lines.append(f"files:     {len(s['files'])} ({s['files'][0]['file']} .. {s['files'][-1]['file']})")
    if s["truncated"]:
        lines.append(f"truncated after {s['messages']} messages: {s['error']}")
    if s["topics"]:
        w = max(len(t) for t in s["topics"])
        lines.append(f"{'topic'.ljust(w)}  {'messages':>8}  {'bytes':>12}  {'rate Hz':>8}  {'duration s':>10}  latched")
        for name, t in s["topics"].items():
            lines.append(f"{name.ljust(w)}  {t['messages']:>8}  {t['bytes']:>12}  {t['rate_hz']:>8.2f}  "
                         f"{t['duration_s']:>10.3f}  {'yes' if t['latched'] else 'no'}")
    return "\n".join(lines)


def run(args) -> int:
    try:
        s = summarize(args.file)
    except (OSError, ValueError) as e:
        print(f"bodycast info: {e}", file=sys.stderr)
        return 2
    print(json.dumps(s, indent=1) if args.json else format_text(s))
    return 0
