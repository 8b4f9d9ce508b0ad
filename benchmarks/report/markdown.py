"""report.md from a report's results (the dict report.json holds): one section per thesis table,
a marked gap where a section failed or did not run, and the issue's targets as measured."""
from __future__ import annotations

from .. import baselines as bl
from ..scan import LINK_MBIT_S
from .tables import FRAMES_N, THESIS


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
    """report.md's text for ``out`` (a report's results, as :func:`benchmarks.report.runner.build`
    makes them)."""
    m, c = out["machine"], out["commit"]
    L = ["# bodycast evaluation against the thesis", "",
         f"Generated by `bodycast bench report{' --quick' if out['quick'] else ''}` on {out['date']} in "
         f"{out['elapsed_s']:.0f} s: {m['cpus']} cores, {m['cpu_model']}, {m['memory_gib']} GiB, {m['os']}, "
         f"Python {m['python']}"
         + (f", 1-minute load average {m['load_avg_1m']} as it started" if m.get("load_avg_1m") is not None else "")
         + f"; commit `{c['commit']}`{' (with uncommitted changes)' if c['dirty'] else ''}."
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

