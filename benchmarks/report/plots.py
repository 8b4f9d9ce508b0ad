"""The report's matplotlib plots (PNG, written beside report.md), each drawn when its section's
results are there: bytes per stage (``bandwidth.png``), reduction against the number of frames
(``reduction.png``), Table 9.4's times (``times.png``) and the fidelity error over time
(``fidelity_error.png``)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import baselines as bl
from .tables import THESIS, reduction_pct


def plots(out: dict, d: Path) -> list[str]:
    """Every plot ``out`` (a report's results) has the figures for, as PNGs in ``d`` -> their file
    names."""
    import matplotlib
    matplotlib.use("Agg")  # no display: files only
    import matplotlib.pyplot as plt

    made = []
    for name, draw in (("bandwidth.png", _bandwidth), ("reduction.png", _reduction), ("times.png", _times),
                       ("fidelity_error.png", _fidelity_error)):
        fig = draw(plt, out)
        if fig is None:
            continue
        fig.tight_layout()
        fig.savefig(d / name, dpi=110)
        plt.close(fig)
        made.append(name)
    return made


def _bandwidth(plt, out: dict):
    bw = out.get("bandwidth")
    if not bw or "topics" not in bw:
        return None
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
    return fig


def _reduction(plt, out: dict):
    red = out.get("reduction")
    if not red:
        return None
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
    return fig


def _times(plt, out: dict):
    times = out.get("times")
    if not times:
        return None
    fig, axes = plt.subplots(1, len(times), figsize=(3.4 * len(times), 3.6))
    for ax, (k, t) in zip(np.atleast_1d(axes), times.items()):
        th = THESIS["table_9_4"][k]
        for x, (lo, hi, mean) in enumerate(((th[0], th[1], th[2]), (t["min"], t["max"], t["mean"]))):
            ax.bar(x, mean, color=f"C{x}", alpha=0.8)
            ax.errorbar(x, mean, yerr=[[mean - lo], [hi - mean]], color="k", capsize=4)
        ax.set_xticks([0, 1], ["thesis", "bodycast"])
        ax.set_yscale("log")
        ax.set_title(k.replace("_", " "), fontsize=9)
    return fig


def _fidelity_error(plt, out: dict):
    rows = [r for r in (out.get("fidelity") or {}).get("rows", []) if "error" not in r and r.get("per_frame")]
    if not rows:
        return None
    people = list(dict.fromkeys(r["person"] for r in rows))
    configs = list(dict.fromkeys(r["label"][len(r["person"]) + 1:] for r in rows))
    fig, axes = plt.subplots(1, len(people), figsize=(6 * len(people), 4), sharey=True, squeeze=False)
    for ax, person in zip(axes[0], people):
        for r in (r for r in rows if r["person"] == person):
            # per_frame: benchmarks.fidelity's rows, one per frame measured ({"t_s", "mean_mm", ...})
            x, y = [f["t_s"] for f in r["per_frame"]], [f["mean_mm"] for f in r["per_frame"]]
            cfg = r["label"][len(person) + 1:]
            ax.plot(x, y, label=cfg, lw=1, color=f"C{configs.index(cfg)}", marker="." if len(y) < 40 else None)
        ax.set_xlabel("session time, s")
        ax.set_title(person, fontsize=10)
        ax.legend(fontsize=6)
    axes[0][0].set_ylabel("mean surface error, mm")
    fig.suptitle("Received body against the ground truth, per frame", fontsize=11)
    return fig
