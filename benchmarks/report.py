"""``bodycast bench report [--out DIR] [--quick]``: every benchmark beside the thesis's tables.

Runs, with progress bars on stderr, and writes into DIR (default ``out/report``) ``report.md``,
``report.json`` (every figure the markdown shows, and more) and matplotlib PNG plots:

1. bandwidth per stage on the bus (:mod:`benchmarks.bandwidth`) beside the thesis's Table 9.1;
2. the baselines (:mod:`benchmarks.baselines`) on the real Kinect v2 recording and our model;
3. reduction against the number of animated frames, against direct Kinect streaming and against
   Mekuria et al. (Tables 9.2 and 9.3), for bodycast and for the thesis (``reduction.png``);
4. processing, scan transmission and skeleton frame times as min / max / mean beside Table 9.4
   (:mod:`benchmarks.scan` runs, :mod:`benchmarks.latency` frames; ``times.png``);
5. fidelity of the moving body for skin (DQS, LBS) and cages, with and without sensor
   imperfections, per person (``benchmarks.fidelity``): a table, error over time
   (``fidelity_error.png``) and the worst frames rendered (``worst-*.png``);
6. the machine, the commit and the date.

``--quick`` (the test suite runs it; <= 3 minutes here): 3 scan runs, 150 latency frames, one
person and two fidelity configurations on 12 frames. The full report (<= 20 minutes here): 10
scan runs, 600 latency frames, two persons (MakeHuman and the issue's ``rigify-tall`` test person,
:mod:`benchmarks.persons`) x {skin DQS, skin LBS, cages} x imperfections {off, on}, each on 90
frames spread evenly over the motion phase (~0.5 s per frame here).

A section that fails is written as a marked gap with its error (and the exit status is 1); the
others still run. Figures are measured in this run only, never copied from elsewhere; the
thesis's are its published ones (``THESIS``).
"""
from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import subprocess
import sys
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

from bodycast import paths

from . import baselines as bl
from .scan import LINK_MBIT_S, at_link_s, spread

#: the thesis's published figures (Nel 2020, chapter 9)
THESIS = {
    "scan_bytes": bl.THESIS_SCAN_BYTES, "frame_bytes": bl.THESIS_FRAME_BYTES, "raw_kinect_bytes": bl.THESIS_RAW_KINECT_BYTES,
    "before_processing_bytes": 17_800_000,
    "table_9_2": {1: 38.4, 2: 69.1, 5: 87.7, 10: 93.8, 100: 99.4, 1000: 99.9},
    "table_9_3": {1: -640.46, 2: -270.5, 5: -48.28, 10: 25.74, 100: 92.36, 1000: 99.02},
    "table_9_4": {"processing_s": (52.4, 67.2, 54.1), "scan_transmission_s": (27.3, 47.8, 42.2),
                  "skeleton_frame_ms": (13.0, 89.0, 32.4)},
}
FRAMES_N = (1, 2, 5, 10, 100, 1000)
REFRESH_FRAMES = 3600  # the thesis's scenario: a new scan every 2 minutes at 30 Hz


@dataclass(frozen=True)
class Plan:
    scan_runs: int
    latency_frames: int
    persons: tuple[str, ...]  # "makehuman" (the default person) or a benchmarks.persons recipe
    configs: tuple[tuple[str, str, bool], ...]  # (method, skinning, imperfections)
    fidelity_frames: int | None  # None: every frame of the motion phase
    worst_renders: int  # how many configurations get their worst frame rendered


FULL = Plan(10, 600, ("makehuman", "rigify-tall"),
            tuple((m, s, i) for m, s in (("skin", "dqs"), ("skin", "lbs"), ("cages", "dqs")) for i in (False, True)),
            90, 99)
QUICK = Plan(3, 150, ("makehuman",), (("skin", "dqs", False), ("cages", "dqs", False)), 12, 1)


# ---------------------------------------------------------------- arithmetic of the tables


def reduction_pct(scan_bytes: float, frame_bytes: float, n: int, per_frame_bytes: float) -> float:
    """Saving, in %, of sending the scan once + n frames instead of n frames of ``per_frame_bytes``
    (negative when it costs more): the thesis's Tables 9.2 and 9.3."""
    return 100.0 * (1.0 - (scan_bytes + n * frame_bytes) / (n * per_frame_bytes))


def reductions(scan_bytes: float, frame_bytes: float, raw_frame_bytes: float = bl.THESIS_RAW_KINECT_BYTES,
               views: int = 2, ns=FRAMES_N) -> dict:
    """{"kinect": {n: %}, "mekuria": {n: %}}. Against Kinect, as the thesis: n raw frames of
    ``views`` views (it captured front and back); against Mekuria: n compressed mesh frames."""
    return {"kinect": {n: round(reduction_pct(scan_bytes, frame_bytes, n, views * raw_frame_bytes), 3) for n in ns},
            "mekuria": {n: round(reduction_pct(scan_bytes, frame_bytes, n, bl.MEKURIA_FRAME_BYTES), 3) for n in ns}}


# ---------------------------------------------------------------- where it ran


def machine() -> dict:
    """Cores, CPU model (/proc/cpuinfo), memory, OS, Python."""
    model, mem_kb = platform.processor() or "unknown", None
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                mem_kb = int(line.split()[1])
    except OSError:
        pass
    return {"cores": os.cpu_count(), "cpu_model": model, "memory_gib": round(mem_kb / 2**20, 1) if mem_kb else None,
            "os": platform.platform(), "python": platform.python_version()}


def commit() -> dict:
    """``git rev-parse HEAD`` of the checkout and whether the tree has uncommitted changes."""
    def git(*a):
        return subprocess.run(["git", *a], cwd=paths.ROOT, capture_output=True, text=True, timeout=30)
    try:
        head = git("rev-parse", "HEAD")
        if head.returncode != 0:
            return {"commit": None, "dirty": None}
        return {"commit": head.stdout.strip(), "dirty": bool(git("status", "--porcelain").stdout.strip())}
    except (OSError, subprocess.TimeoutExpired):
        return {"commit": None, "dirty": None}


# ---------------------------------------------------------------- the sections


class Steps:
    """Progress bars (rich) on stderr: one task per section, advanced by its steps."""

    def __init__(self, progress):
        self.p = progress
        self.task = None

    def section(self, name: str, total: int):
        self.task, self.total = self.p.add_task(name, total=total), total

    def step(self, text: str | None = None, advance: float = 1):
        if text:
            self.p.update(self.task, description=text)
        self.p.advance(self.task, advance)

    def done(self):
        self.p.update(self.task, completed=self.total)


def section_bandwidth(steps: Steps, out: dict) -> None:
    from . import bandwidth

    steps.section("bandwidth: recording the synthetic session", 3)
    rec = bandwidth.recording()
    steps.step("bandwidth: replay -> segmenter -> rigger -> streamer")
    out["bandwidth"] = bandwidth.measure(rec, progress=lambda s: None)
    steps.step()


def section_scan(steps: Steps, out: dict, plan: Plan, models: list) -> None:
    from . import scan

    steps.section(f"scan: {plan.scan_runs} captures to first pose", plan.scan_runs + 1)
    steps.step("scan: making the synthetic capture")
    out["scan"] = scan.measure(plan.scan_runs, progress=lambda k, n: steps.step(f"scan: run {k}/{n}"),
                               on_model=models.append)


def section_baselines(steps: Steps, out: dict, models: list) -> None:
    from bodycast.skeleton_file import load_recording

    from .options import kinectron_recording

    steps.section("baselines", 2)
    try:
        path = kinectron_recording()
        frames = load_recording(path)
    except FileNotFoundError as e:  # a clone without the third-party data: the synthetic session's skeleton
        from services.sensor.synthetic import SyntheticSource
        src = SyntheticSource(session="quick", color=False)
        frames = [(f.stamp_ns, f.bodies) for f in src.frames()]
        path = f"synthetic quick session ({e})"
    model = models[-1] if models else bl.synthetic_model()
    steps.step("baselines: model")
    out["baselines"] = bl.measure(model, frames, str(path))
    steps.step()


def section_latency(steps: Steps, out: dict, plan: Plan) -> None:
    from . import latency

    from .options import kinectron_recording

    steps.section(f"latency: {plan.latency_frames} skeleton frames", 1)
    try:
        rec = kinectron_recording()  # the real Kinect v2 recording the latency benchmark replays
    except FileNotFoundError as e:  # a clone without the third-party data
        out["latency"] = {"gap": f"no skeleton recording to replay ({e})"}
        return
    out["latency"] = latency.measure_once(plan.latency_frames, str(rec))  # one run: every frame's latency
    steps.step()


def _fidelity_people(plan: Plan) -> list[tuple[str, str | None, str | None]]:
    from . import persons

    d = paths.ROOT / "out" / "cache" / "report" / "persons"
    people = []
    for name in plan.persons:
        if name == "makehuman":
            people.append((name, None, None))
        else:
            glb, jm = persons.make_person(name, d)
            people.append((name, str(glb), str(jm)))
    return people


def section_fidelity(steps: Steps, out: dict, plan: Plan, out_dir: Path) -> None:
    try:
        from . import fidelity
    except ImportError as e:  # issue 12 item 1 has not landed in this checkout
        out["fidelity"] = {"gap": f"benchmarks.fidelity is not available ({type(e).__name__}: {e})"}
        return
    runs = len(plan.persons) * len(plan.configs)
    steps.section("fidelity", runs)
    rows, renders = [], []
    for person, glb, jm in _fidelity_people(plan):
        for method, skinning, imperfect in plan.configs:
            how = method if method == "cages" else f"{method} {skinning}"  # cages are always rigid LBS
            label = f"{person} {how} imperfections {'on' if imperfect else 'off'}"
            steps.step(f"fidelity: {label}", 0)
            kw = {"person": glb, "joint_map": jm, "imperfections": imperfect, "method": method, "skinning": skinning,
                  "progress": lambda done, total, what, label=label: steps.step(f"fidelity: {label}: {what} {done}/{total}", 0)}
            if plan.fidelity_frames:
                kw["frames"] = plan.fidelity_frames
            row = {"person": person, "method": method, "skinning": skinning, "imperfections": imperfect, "label": label}
            try:
                r = fidelity.measure(**kw)
                row.update({k: v for k, v in fidelity.public(r).items() if k not in ("method", "skinning", "imperfections", "person")})
                row["person_name"] = r.get("person")
                if len(renders) < plan.worst_renders:
                    png = out_dir / f"worst-{person}-{how.replace(' ', '-')}-{'imperfect' if imperfect else 'clean'}.png"
                    fidelity.render_worst(r, png)
                    renders.append(png.name)
                    row["worst_png"] = png.name
            except Exception as e:  # noqa: BLE001 - one configuration failing must not lose the others
                row["error"] = f"{type(e).__name__}: {e}"
            rows.append(row)
            steps.step()
    out["fidelity"] = {"rows": rows, "renders": renders, "frames": plan.fidelity_frames}


def derive(out: dict) -> None:
    """The tables computed from the measurements: reductions, Table 9.4, the refresh scenario."""
    scan, bw, lat = out.get("scan"), out.get("bandwidth"), out.get("latency")
    frame = None
    if bw and "topics" in bw:
        frame = bw["topics"]["net.skeleton"]["bytes_per_message"]
    elif out.get("baselines"):
        frame = out["baselines"]["bodycast_skeleton"]["payload_bytes_mean"]
    if scan and "scan_bytes" in scan and frame:
        out["reduction"] = {"bodycast": reductions(scan["scan_bytes"], frame),
                            "thesis_computed": reductions(THESIS["scan_bytes"], THESIS["frame_bytes"]),
                            "thesis_published": {"kinect": THESIS["table_9_2"], "mekuria": THESIS["table_9_3"]},
                            "bodycast_scan_bytes": scan["scan_bytes"], "bodycast_frame_bytes": frame,
                            "refresh": {"frames": REFRESH_FRAMES,
                                        "bodycast_bytes": round(scan["scan_bytes"] + frame * REFRESH_FRAMES),
                                        "thesis_bytes": THESIS["scan_bytes"] + THESIS["frame_bytes"] * REFRESH_FRAMES,
                                        "mekuria_bytes": bl.MEKURIA_FRAME_BYTES * REFRESH_FRAMES}}
    times = {}
    if scan and "spread" in scan:
        times["processing_s"] = {**scan["spread"]["process_s"], "runs": scan["runs_n"]}
        times["scan_transmission_s"] = {**scan["scan_at_6_38_mbit_s_spread"], "runs": scan["runs_n"]}
    if lat and lat.get("frames"):
        times["skeleton_frame_ms"] = {"min": lat["min_ms"], "max": lat["max_ms"], "mean": lat["mean_ms"],
                                      "median": lat["p50_ms"], "p99": lat["p99_ms"], "runs": lat["frames"],
                                      "at_6_38_mbit_s_adds_ms": round(at_link_s(frame or 0) * 1e3, 3)}
    out["times"] = times


# ---------------------------------------------------------------- the plots


def _plots(out: dict, d: Path) -> list[str]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    made = []

    def save(fig, name):
        fig.tight_layout()
        fig.savefig(d / name, dpi=110)
        plt.close(fig)
        made.append(name)

    bw = out.get("bandwidth")
    if bw and "topics" in bw:
        names = list(bw["topics"])
        fig, ax = plt.subplots(figsize=(8, 4.2))
        ax.barh(names, [max(bw["topics"][n]["bytes_per_message"], 1) for n in names], color="tab:blue", label="bodycast")
        for y, (n, v) in enumerate((("raw Kinect frame (thesis)", THESIS["raw_kinect_bytes"]),
                                    ("body scan (thesis)", THESIS["scan_bytes"]),
                                    ("skeleton frame (thesis)", THESIS["frame_bytes"]))):
            ax.axvline(v, color=f"C{y + 1}", ls="--", label=n)
        ax.set_xscale("log")
        ax.set_xlabel("bytes per message on the bus (log)")
        ax.invert_yaxis()
        ax.legend(fontsize=7, loc="lower right")
        ax.set_title("Bytes per message per stage")
        save(fig, "bandwidth.png")
    red = out.get("reduction")
    if red:
        ns = np.unique(np.round(np.logspace(0, 3.6, 80)).astype(int))
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        for ax, key, title in ((axes[0], "kinect", "against direct Kinect streaming (2 views, raw)"),
                               (axes[1], "mekuria", "against Mekuria et al. (1,446 KB per frame)")):
            for who, s, f, style in (("bodycast", red["bodycast_scan_bytes"], red["bodycast_frame_bytes"], "-"),
                                     ("thesis", THESIS["scan_bytes"], THESIS["frame_bytes"], "--")):
                per = 2 * bl.THESIS_RAW_KINECT_BYTES if key == "kinect" else bl.MEKURIA_FRAME_BYTES
                ax.plot(ns, [reduction_pct(s, f, int(n), per) for n in ns], style, label=who)
            pub = red["thesis_published"][key]
            ax.plot(list(pub), list(pub.values()), "o", color="C1", ms=4, label="thesis tables (published)")
            ax.set_xscale("log")
            ax.set_ylim(-100 if key == "mekuria" else 0, 101)
            ax.axhline(0, color="grey", lw=0.5)
            ax.set_xlabel("animated frames sent after the scan")
            ax.set_ylabel("reduction %")
            ax.set_title(title, fontsize=9)
            ax.legend(fontsize=7)
        save(fig, "reduction.png")
    times = out.get("times")
    if times:
        rows = [(k, t) for k, t in times.items()]
        fig, axes = plt.subplots(1, len(rows), figsize=(3.4 * len(rows), 3.6))
        axes = np.atleast_1d(axes)
        for ax, (k, t) in zip(axes, rows):
            th = THESIS["table_9_4"][k]
            for x, (who, lo, hi, mean) in enumerate((("thesis", th[0], th[1], th[2]), ("bodycast", t["min"], t["max"], t["mean"]))):
                ax.bar(x, mean, color=f"C{x}", alpha=0.8)
                ax.errorbar(x, mean, yerr=[[mean - lo], [hi - mean]], color="k", capsize=4)
            ax.set_xticks([0, 1], ["thesis", "bodycast"])
            ax.set_yscale("log")
            ax.set_title(k.replace("_", " "), fontsize=9)
        save(fig, "times.png")
    fid = out.get("fidelity") or {}
    rows = [r for r in fid.get("rows", []) if "error" not in r and _series(r.get("per_frame"))]
    if rows:
        people = list(dict.fromkeys(r["person"] for r in rows))
        configs = list(dict.fromkeys(r["label"][len(r["person"]) + 1:] for r in rows))
        fig, axes = plt.subplots(1, len(people), figsize=(6 * len(people), 4), sharey=True, squeeze=False)
        for ax, person in zip(axes[0], people):
            for r in (r for r in rows if r["person"] == person):
                x, y, _ = _series(r["per_frame"])
                cfg = r["label"][len(person) + 1:]
                ax.plot(x, y, label=cfg, lw=1, color=f"C{configs.index(cfg)}", marker="." if len(y) < 40 else None)
            ax.set_xlabel("session time, s" if _series(rows[0]["per_frame"])[2] else "frame")
            ax.set_title(person, fontsize=10)
            ax.legend(fontsize=6)
        axes[0][0].set_ylabel("mean surface error, mm")
        fig.suptitle("Received body against the ground truth, per frame", fontsize=11)
        save(fig, "fidelity_error.png")
    return made


def _series(per_frame):
    """(x, mean surface error mm, x is seconds) from a fidelity per-frame series: a dict of lists or
    a list of dicts; None when there is none."""
    if not per_frame:
        return None
    if isinstance(per_frame, dict):
        y = per_frame.get("mean_mm") or per_frame.get("mean_surface_error_mm")
        x = per_frame.get("t_s")
    else:
        y = [f.get("mean_mm", f.get("mean_surface_error_mm")) for f in per_frame]
        x = [f.get("t_s") for f in per_frame]
        x = None if any(v is None for v in x) else x
        y = None if any(v is None for v in y) else y
    if not y:
        return None
    return (x if x else list(range(len(y)))), y, bool(x)


# ---------------------------------------------------------------- the markdown


def _n(v, nd=1) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:,.{nd}f}"
    return f"{v:,}"


def _gap(out: dict, key: str) -> str | None:
    v = out.get(key)
    if not v:
        return f"**Not measured**: {key} needs sections that did not run."
    if "error" in v:
        return f"**Not measured: the {key} section failed** — `{v['error']}`"
    if "gap" in v:
        return f"**Gap:** {v['gap']}."
    return None


def _md_bandwidth(out: dict) -> list[str]:
    L: list[str] = []
    bw = out["bandwidth"]
    L += ["The synthetic `quick` session (front, turn, back; 120 frames) replayed into segmenter, rigger "
          "and streamer processes; sizes are the serialized messages on the bus as `bodycast topic bw` "
          "counts them (topic, transport and msgpack frames included). Mbit/s at the topic's rate (30 Hz); "
          "latched topics are sent once per scan.", "",
          "| stage | topic | messages | bytes per message | Mbit/s at rate | measured Mbit/s | thesis |",
          "| --- | --- | ---: | ---: | ---: | ---: | --- |"]
    thesis_of = {"net.scan": f"body scan {THESIS['scan_bytes']:,} B",
                 "net.skeleton": f"skeleton frame {THESIS['frame_bytes']:,} B "
                                 f"({THESIS['frame_bytes'] * 30 * 8 / 1e6:.3f} Mbit/s at 30 Hz)",
                 "scan.capture": f"{THESIS['before_processing_bytes'] / 1e6:.1f} MB before processing"}
    stage = {"sensor": "raw sensor", "scan": "segmenter/rigger", "net": "network"}
    for t, r in bw["topics"].items():
        L.append(f"| {stage[t.split('.')[0]]} | `{t}` | {r['messages']} | {_n(r['bytes_per_message'], 0)} | "
                 f"{_n(r['mbit_s'], 3) if r['rate_hz'] else 'once'} | {_n(r['measured_mbit_s'], 3)} | {thesis_of.get(t, '')} |")
    raw = bw["raw_sensor"]
    rk = (out.get("baselines") or {}).get("raw_kinect_frame") or bl.raw_kinect_frame()
    L += [f"| raw sensor | all five sensor topics | | {_n(raw['bytes_per_frame'], 0)} | {_n(raw['mbit_s'], 1)} | | "
          f"raw Kinect frame {THESIS['raw_kinect_bytes']:,} B ({THESIS['raw_kinect_bytes'] * 30 * 8 / 1e6:,.0f} Mbit/s at 30 Hz) |", "",
          f"bodycast's raw colour is BGR (3 B/px) where the Kinect SDK's is BGRA (4 B/px). A Kinect v2 frame "
          f"as the SDK hands it over sums to {rk['bytes']:,} B (colour {rk['color_bytes']:,} + depth "
          f"{rk['depth_bytes']:,} + body index {rk['body_index_bytes']:,} + one body's Joint and "
          f"JointOrientation structs {rk['skeleton_bytes']:,}); the thesis's {rk['thesis_bytes']:,} B is "
          f"{abs(rk['difference_bytes']):,} B {'less' if rk['difference_bytes'] > 0 else 'more'}. The "
          "tables below use the thesis's figure for both systems.", "", "![bandwidth](bandwidth.png)", ""]
    return L


def _md_baselines(out: dict) -> list[str]:
    L: list[str] = []
    b = out["baselines"]
    sk, mo = b["skeleton"], b["model"]
    ours = b["bodycast_skeleton"]["payload_bytes_mean"]
    onbus = (out.get("bandwidth") or {}).get("topics", {}).get("net.skeleton", {}).get("bytes_per_message")
    L += [f"Skeleton frames: {sk['frames']} frames of `{b['recording']}`.", "",
          "| skeleton frame | bytes per frame | × bodycast payload |", "| --- | ---: | ---: |",
          f"| bodycast skelcodec payload | {_n(ours, 1)} | 1 |"]
    if onbus:
        L.append(f"| bodycast `net.skeleton` message on the bus | {_n(onbus, 1)} | {onbus / ours:.1f} |")
    rows = [("thesis frame, numbers only (25 joint + 25 bone positions and rotations, float32)", sk["thesis_frame"]["numbers_bytes"]),
            ("thesis frame re-implemented, .NET BinaryFormatter-like framing", sk["thesis_frame"]["framed_bytes"]),
            ("thesis frame as measured by the thesis", sk["thesis_frame"]["thesis_bytes"]),
            ("float32 positions + orientations", sk["float32_zstd"]["raw_bytes"]),
            ("float32 + zstd, each frame alone", sk["float32_zstd"]["per_frame_bytes"]),
            ("float32 + zstd, one stream flushed per frame", sk["float32_zstd"]["stream_bytes"]),
            (f"VMC OSC bundle ({sk['vmc_osc']['messages']} messages)", sk["vmc_osc"]["bundle_bytes"]),
            ("raw Kinect v2 frame (thesis)", THESIS["raw_kinect_bytes"]),
            ("Mekuria et al. compressed mesh frame", b["mekuria_frame_bytes"])]
    L += [f"| {n} | {_n(v, 1) if isinstance(v, float) else _n(v)} | {v / ours:,.1f} |" for n, v in rows]
    ts, un = mo["thesis_scan_file"], mo["uncompressed_model"]
    scan_b = (out.get("scan") or {}).get("scan_bytes")
    L += ["", f"The model: {mo['vertices']:,} vertices, {mo['triangles']:,} triangles (bodycast's model of the "
          "synthetic person as the rigger built it).", "",
          "| model | bytes | × bodycast |", "| --- | ---: | ---: |"]
    base = scan_b or mo["net_scan_payload_bytes"]
    mrows = ([("bodycast `net.scan` message on the socket", scan_b)] if scan_b else []) + [
        ("bodycast scancodec payload (Draco geometry + skin, JPEG texture)", mo["net_scan_payload_bytes"]),
        ("Draco alone (geometry only, 1 mm, level 7)", mo["draco_geometry_bytes"]),
        (f"uncompressed: float32 vertices/normals/UVs + int32 faces + raw RGB {un['texture_px'][0]}×{un['texture_px'][1]}", un["bytes"]),
        (f"thesis scan-file layout on this model ({ts['part_triangles']:,} part + {ts['linking_triangles']:,} "
         f"linking triangles, 5 raw RGB group textures {ts['texture_rgb_bytes']:,} B)", ts["bytes"]),
        ("thesis's mean body scan (measured by the thesis)", ts["thesis_bytes"])]
    L += [f"| {n} | {_n(v)} | {v / base:,.2f} |" for n, v in mrows]
    L.append("")
    return L


def _md_reduction(out: dict) -> list[str]:
    red = out["reduction"]
    L: list[str] = []
    L += [f"Scan once, then n skeleton frames: bodycast {red['bodycast_scan_bytes']:,} B + n × "
          f"{red['bodycast_frame_bytes']:,.1f} B (the `net.scan` and `net.skeleton` messages measured above); "
          f"the thesis {THESIS['scan_bytes']:,} B + n × {THESIS['frame_bytes']:,} B. Against direct Kinect "
          f"streaming: n raw frames of two views ({THESIS['raw_kinect_bytes']:,} B each), as the thesis "
          "computes; against Mekuria et al.: n × 1,446 KB.", "",
          "| frames | vs Kinect: thesis (published) | thesis (recomputed) | bodycast | vs Mekuria: thesis (published) | thesis (recomputed) | bodycast |",
          "| ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for n in FRAMES_N:
        L.append(f"| {n:,} | {red['thesis_published']['kinect'][n]} % | {red['thesis_computed']['kinect'][n]:.2f} % | "
                 f"{red['bodycast']['kinect'][n]:.3f} % | {red['thesis_published']['mekuria'][n]} % | "
                 f"{red['thesis_computed']['mekuria'][n]:.2f} % | {red['bodycast']['mekuria'][n]:.2f} % |")
    r = red["refresh"]
    L += ["", f"A new scan every 2 minutes ({r['frames']:,} frames at 30 Hz): bodycast {r['bodycast_bytes']:,} B, "
          f"the thesis {r['thesis_bytes']:,} B, Mekuria et al. {r['mekuria_bytes']:,} B "
          f"(bodycast {100 * r['bodycast_bytes'] / r['mekuria_bytes']:.3f} % of Mekuria, the thesis "
          f"{100 * r['thesis_bytes'] / r['mekuria_bytes']:.2f} %).", "", "![reduction](reduction.png)", ""]
    return L


def _md_times(out: dict) -> list[str]:
    times = out["times"]
    L: list[str] = []
    L += ["| | thesis min / max / mean | bodycast min / max / mean | runs | bodycast measured as |",
          "| --- | ---: | ---: | ---: | --- |"]
    how = {"processing_s": "front+back capture published → `scan.body` sent by the rigger process (`bench scan`)",
           "scan_transmission_s": f"`scan.body` → `net.scan` decoded at the receiver on loopback + the message's bits at {LINK_MBIT_S} Mbit/s (computed)",
           "skeleton_frame_ms": "sensor publish → pose decoded at the receiver, sensor, streamer and receiver processes on loopback (`bench latency`)"}
    for k, label, unit in (("processing_s", "processing the mesh data", "s"),
                           ("scan_transmission_s", "transmitting the body scan", "s"),
                           ("skeleton_frame_ms", "transmitting a skeleton frame", "ms")):
        th = THESIS["table_9_4"][k]
        t = times.get(k)
        ours = f"{t['min']:.3f} / {t['max']:.3f} / {t['mean']:.3f} {unit}" if t else "not measured"
        L.append(f"| {label} | {th[0]} / {th[1]} / {th[2]} {unit} | {ours} | {t['runs'] if t else '–'} | {how[k]} |")
    sf = times.get("skeleton_frame_ms")
    if "gap" in (out.get("latency") or {}):
        L += ["", f"Skeleton frames not measured: {out['latency']['gap']}."]
    if sf:
        L += ["", f"Skeleton frames: p50 {sf['median']} ms, p99 {sf['p99']} ms; {LINK_MBIT_S} Mbit/s would add "
              f"{sf['at_6_38_mbit_s_adds_ms']} ms of serialization per frame. The thesis's times crossed a real "
              "network; bodycast's here are loopback (the link's serialization added where stated)."]
    sc = out.get("scan") or {}
    if "to_first_pose_s" in sc:
        L += ["", f"Capture to the first animated pose at the receiver: {sc['to_first_pose_s']:.2f} s on loopback "
              f"(median of {sc['runs_n']}), {sc['to_first_pose_at_6_38_mbit_s']:.2f} s with the scan's "
              f"{sc['scan_bytes']:,} B at {LINK_MBIT_S} Mbit/s added (computed); the model has "
              f"{sc['vertices']:,} vertices, {sc['triangles']:,} triangles, closed: {'yes' if sc['closed'] else 'no'}."]
    L += ["", "![times](times.png)", ""]
    return L


def _md_fidelity(out: dict) -> list[str]:
    L: list[str] = []
    fid = out["fidelity"]
    L += [("Every frame of the motion phase" if not fid.get("frames") else
           f"{fid['frames']} frames spread evenly over the motion phase") +
          ": the body the receiver animates against the synthetic sensor's ground-truth mesh at the same stamp "
          "(symmetric surface distance, area-weighted samples both ways; silhouette IoU from the sensor and "
          "from a side view at 90°).", "",
          "| person | method | skinning | imperfections | frames | mean mm | p95 mm | IoU | side IoU |",
          "| --- | --- | --- | --- | ---: | ---: | ---: | ---: | ---: |"]
    for r in fid["rows"]:
        if "error" in r:
            L.append(f"| {r['person']} | {r['method']} | {r['skinning']} | {'on' if r['imperfections'] else 'off'} | "
                     f"**failed**: `{r['error']}` | | | | |")
            continue
        L.append(f"| {r['person']} | {r['method']} | {r['skinning'] if r['method'] != 'cages' else '–'} | "
                 f"{'on' if r['imperfections'] else 'off'} | {_n(r.get('frames'))} | {_n(r.get('mean_surface_error_mm'), 2)} | "
                 f"{_n(r.get('p95_surface_error_mm'), 2)} | {_n(r.get('silhouette_iou'), 4)} | {_n(r.get('side_silhouette_iou'), 4)} |")
    L += ["", *checks(fid["rows"]), ""]
    if "fidelity_error.png" in out.get("plots", []):
        L += ["![error over time](fidelity_error.png)", ""]
    for png in fid.get("renders", []):
        L += [f"Worst frame, truth and received body overlaid: `{png}`", "", f"![worst frame]({png})", ""]
    return L


#: the report's sections: (title, key of report.json, lines when it is there)
MD_SECTIONS = (
    ("1. Bandwidth per stage (thesis Table 9.1)", "bandwidth", _md_bandwidth),
    ("2. Baselines: other ways to send the same body", "baselines", _md_baselines),
    ("3. Reduction against the number of animated frames (thesis Tables 9.2 and 9.3)", "reduction", _md_reduction),
    ("4. Processing and transmission times (thesis Table 9.4)", "times", _md_times),
    ("5. Fidelity of the moving body", "fidelity", _md_fidelity),
)


def markdown(out: dict) -> str:
    m, c = out["machine"], out["commit"]
    L = ["# bodycast evaluation against the thesis", "",
         f"Generated by `bodycast bench report{' --quick' if out['quick'] else ''}` on {out['date']} in "
         f"{out['elapsed_s']:.0f} s: {m['cores']} cores, {m['cpu_model']}, {m['memory_gib']} GiB, {m['os']}, "
         f"Python {m['python']}; commit `{c['commit']}`{' (with uncommitted changes)' if c['dirty'] else ''}."
         + (" **Quick mode**: fewer runs, frames, persons and configurations." if out["quick"] else ""), "",
         "The thesis is J. B. Nel, *Low-Bandwidth Transmission of Body Scan Using Skeletal Animation* "
         "(Stellenbosch, 2020); its figures are its published ones (chapter 9). Every bodycast figure below "
         "was measured in this run.", ""]

    for title, key, lines in MD_SECTIONS:
        L += [f"## {title}", ""]
        g = _gap(out, key)
        L += [g, ""] if g else lines(out)
    L += ["## How to reproduce", "", f"`bodycast bench report{' --quick' if out['quick'] else ''}` (this file, "
          "`report.json` and the plots); each section alone: `bodycast bench scan`, `bodycast bench baselines`, "
          "`bodycast bench latency`, `bodycast bench fidelity`.", ""]
    return "\n".join(L)


FIGURES = (("mean_surface_error_mm", "mean", -1), ("p95_surface_error_mm", "p95", -1), ("silhouette_iou", "IoU", 1),
           ("side_silhouette_iou", "side IoU", 1))  # (key, name, +1 when higher is better)


def checks(rows: list[dict]) -> list[str]:
    """The issue's targets, as measured here (never asserted): lines for the markdown."""
    ok = [r for r in rows if "error" not in r and r.get("mean_surface_error_mm") is not None]
    out = []
    for r in ok:
        lim = 10.0 if r["imperfections"] else 5.0
        out.append(f"- {r['label']}: mean {r['mean_surface_error_mm']:.2f} mm (target ≤ {lim:g} mm: "
                   f"{'met' if r['mean_surface_error_mm'] <= lim else 'missed'}), silhouette IoU "
                   f"{_n(r.get('silhouette_iou'), 4)} (target ≥ 0.97: {'met' if (r.get('silhouette_iou') or 0) >= 0.97 else 'missed'})")
    for r in ok:  # no person may score better with imperfections than without
        twin = next((o for o in ok if o["person"] == r["person"] and o["method"] == r["method"] and
                     o["skinning"] == r["skinning"] and o["imperfections"] and not r["imperfections"]), None)
        if twin:
            better = twin["mean_surface_error_mm"] < r["mean_surface_error_mm"]
            out.append(f"- {twin['label'].replace(' imperfections on', '')}: with imperfections "
                       f"{twin['mean_surface_error_mm']:.2f} mm, without {r['mean_surface_error_mm']:.2f} mm: "
                       + ("**better with imperfections: a fault**" if better else "no better with imperfections"))
    for c in (r for r in ok if r["method"] == "cages"):  # skin better than cages on every figure
        for s in (o for o in ok if o["method"] == "skin" and o["person"] == c["person"] and o["imperfections"] == c["imperfections"]):
            figs = [(name, s.get(k), c.get(k), sign) for k, name, sign in FIGURES if s.get(k) is not None and c.get(k) is not None]
            wins = [name for name, a, b, sign in figs if sign * (a - b) > 0]
            detail = ", ".join(f"{name} {a:g} vs {b:g}" for name, a, b, _ in figs)
            out.append(f"- {s['label']} against cages: skin better on {len(wins)} of {len(figs)} figures "
                       f"({'every figure' if len(wins) == len(figs) else 'target missed'}; {detail})")
    return out


# ---------------------------------------------------------------- the command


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


def build(out_dir: Path, plan: Plan, quick: bool) -> dict:
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    t0 = time.monotonic()
    out: dict = {"quick": quick, "date": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
                 "machine": machine(), "commit": commit(), "plan": plan.__dict__, "thesis": THESIS}
    models: list = []
    sections = [("bandwidth", lambda s: section_bandwidth(s, out)),
                ("scan", lambda s: section_scan(s, out, plan, models)),
                ("baselines", lambda s: section_baselines(s, out, models)),
                ("latency", lambda s: section_latency(s, out, plan)),
                ("fidelity", lambda s: section_fidelity(s, out, plan, out_dir))]
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=Console(stderr=True)) as prog:
        steps = Steps(prog)
        for name, fn in sections:
            try:
                fn(steps)
            except Exception as e:  # noqa: BLE001 - a failed section is a marked gap, the rest still runs
                out[name] = {"error": f"{type(e).__name__}: {e}"}
                print(f"bench report: section {name} failed:\n{traceback.format_exc()}", file=sys.stderr)
            if steps.task is not None:
                steps.done()
    derive(out)
    out["plots"] = _plots(out, out_dir)
    out["elapsed_s"] = round(time.monotonic() - t0, 1)
    return out


def run(args) -> int:
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    out = build(out_dir, QUICK if args.quick else FULL, bool(args.quick))
    (out_dir / "report.json").write_text(json.dumps(out, indent=1, default=str) + "\n")
    (out_dir / "report.md").write_text(markdown(out))
    failed = [k for k in ("bandwidth", "scan", "baselines", "latency", "fidelity") if "error" in (out.get(k) or {})]
    print(f"bench report: {out_dir / 'report.md'} ({out['elapsed_s']:.0f} s)"
          + (f"; failed sections: {', '.join(failed)}" if failed else ""))
    return 1 if failed else 0
