"""The thesis's published figures and the arithmetic of its tables: reductions against direct
Kinect streaming and Mekuria et al. (Tables 9.2, 9.3), Table 9.4's times and the refresh scenario,
computed from a report's measurements (:func:`derive`). Sizes in bytes, times as named (s, ms)."""
from __future__ import annotations

from .. import baselines as bl
from ..scan import at_link_s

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

