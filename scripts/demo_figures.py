"""The demo's own figures, printed at its end: where the time went and what a person saw.

    python scripts/demo_figures.py OUT_DIR

reads ``OUT_DIR/logs/phases.tsv`` (``name<TAB>unix seconds`` lines that ``scripts/demo.sh``
writes as each phase starts), the services' JSON log lines in ``OUT_DIR/logs/*.log`` and the video
``OUT_DIR/demo.mp4``, and prints

* the phases and their seconds (set-up, the session, the pipeline, the video);
* capture -> model -> first animated pose, from the services' own log lines (wall clock);
* the video: frames, how many repeat the frame before (fewer than ``--still-px`` pixels differ:
  a slideshow shows up here), the longest run of repeats, and the viewer's render figures.

``--stills DIR`` also writes the README's four views (``demo-front.png``, ``-left``, ``-back``,
``-right``): the video's frames where the orbit camera (``services/viewer/camera_path.py``, its
``for_video`` timing) is in front of the person, at their left, behind them and at their right.
``--json`` prints the same as one JSON object. It never fails the demo: anything missing is
reported as missing.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def phases(path: Path) -> list[tuple[str, float]]:
    """[(phase name, seconds it took)] from ``name<TAB>unix s`` lines; the last line ends them."""
    rows = []
    for line in path.read_text().splitlines() if path.exists() else []:
        name, _, t = line.partition("\t")
        try:
            rows.append((name, float(t)))
        except ValueError:
            continue
    return [(a[0], round(b[1] - a[1], 1)) for a, b in zip(rows, rows[1:])]


def log_lines(folder: Path) -> dict[str, list[dict]]:
    """{log file stem: [JSON objects]} of every ``*.log`` in ``folder`` (other lines skipped)."""
    out: dict[str, list[dict]] = {}
    for p in sorted(folder.glob("*.log")):
        rows = []
        for line in p.read_text(errors="replace").splitlines():
            if line.startswith("{"):
                try:
                    rows.append(json.loads(line))
                except ValueError:
                    pass
        out[p.stem] = rows
    return out


def _first(rows: list[dict], text: str) -> dict | None:
    return next((r for r in rows if text in str(r.get("msg", ""))), None)


def milestones(logs: dict[str, list[dict]]) -> dict:
    """Capture, model and first pose from the services' log lines: seconds between them and the
    rigger's build seconds (None where a line is missing)."""
    cap = _first(logs.get("segmenter", []), "published scan.capture")
    built = _first(logs.get("rigger", []), "scan.body published")
    got = _first(logs.get("viewer", []), "body model")
    pose = _first(logs.get("viewer", []), "first animated pose")

    def dt(a, b):
        return None if a is None or b is None else round(b["ts"] - a["ts"], 2)
    build = None
    if built is not None:
        t = built.get("timings_s")
        build = t.get("total") if isinstance(t, dict) else built.get("total_s")
    return {"capture_to_model_s": dt(cap, built), "rigger_build_s": build, "model_to_viewer_s": dt(built, got),
            "capture_to_first_pose_s": dt(cap, pose)}


def still_frames(video: Path, still_px: int = 50) -> dict:
    """Frames of a video and those that repeat the one before (fewer than ``still_px`` pixels
    differ by more than 8 grey levels: compression noise aside, the same picture)."""
    import av
    import numpy as np
    n = repeats = run = longest = 0
    prev = None
    with av.open(str(video)) as c:
        for frame in c.decode(video=0):
            g = frame.to_ndarray(format="gray").astype(np.int16)
            n += 1
            if prev is not None and int((np.abs(g - prev) > 8).sum()) < still_px:
                repeats += 1
                run += 1
                longest = max(longest, run)
            else:
                run = 0
            prev = g
    return {"frames": n, "repeated_frames": repeats, "longest_repeat_run": longest}


def _orbit_fraction(angle_deg: float) -> float:
    """Where in a video the orbit camera reaches ``angle_deg`` (0..360), as a fraction of its length:
    front for the first 10 %, then one smoothstep-eased turn over 70 % (camera_path.for_video)."""
    lo, hi = 0.0, 1.0
    for _ in range(40):  # invert p*p*(3-2p) = angle/360 by bisection
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if mid * mid * (3 - 2 * mid) < angle_deg / 360 else (lo, mid)
    return 0.1 + 0.7 * lo


STILLS = {"front": 0.05, "left": _orbit_fraction(90), "back": _orbit_fraction(180), "right": _orbit_fraction(270)}


def write_stills(video: Path, folder: Path) -> list[Path]:
    """The frames at :data:`STILLS` of ``video`` as ``folder/demo-<view>.png``."""
    import av
    import cv2
    with av.open(str(video)) as c:
        frames = [f.to_ndarray(format="bgr24") for f in c.decode(video=0)]
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for name, frac in STILLS.items():
        p = folder / f"demo-{name}.png"
        cv2.imwrite(str(p), frames[min(len(frames) - 1, int(round(frac * len(frames))))])
        out.append(p)
    return out


def viewer_figures(logs: dict[str, list[dict]]) -> dict:
    """The viewer's closing line (``viewer: wrote FILE: ...``): its fields, when it logged one."""
    r = _first(logs.get("viewer", []), "viewer: wrote")
    return {k: v for k, v in (r or {}).items() if k not in ("ts", "level", "service", "logger", "msg")}


def figures(out: Path, still_px: int = 50) -> dict:
    logs = log_lines(out / "logs")
    d = {"phases_s": dict(phases(out / "logs" / "phases.tsv")), **milestones(logs),
         "viewer": viewer_figures(logs)}
    video = out / "demo.mp4"
    try:
        d["video"] = still_frames(video, still_px)
    except Exception as e:  # no video, or one PyAV cannot read: say so, do not fail the demo
        d["video"] = {"error": f"{video.name}: {type(e).__name__}"}
    return d


def _text(d: dict) -> str:
    lines = ["where the time went:"]
    lines += [f"  {k:<28} {v:7.1f} s" for k, v in d["phases_s"].items()]
    names = {"capture_to_model_s": "capture -> model", "rigger_build_s": "rigger build",
             "model_to_viewer_s": "model -> viewer", "capture_to_first_pose_s": "capture -> first pose"}
    for k, label in names.items():
        v = d.get(k)
        lines.append(f"  {label:<28} " + ("missing" if v is None else f"{v:7.2f} s"))
    v = d["video"]
    if "error" in v:
        lines.append(f"video: {v['error']}")
    else:
        share = v["repeated_frames"] / max(1, v["frames"] - 1)
        lines.append(f"video: {v['frames']} frames, {v['repeated_frames']} repeat the frame before ({share:.0%}), "
                     f"longest run {v['longest_repeat_run']}")
    if d["viewer"]:
        lines.append("viewer: " + ", ".join(f"{k} {v}" for k, v in d["viewer"].items()))
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("out", type=Path, help="the demo's output folder (out)")
    ap.add_argument("--still-px", type=int, default=50, help="pixels that may differ in a repeated frame")
    ap.add_argument("--stills", type=Path, metavar="DIR", help="also write the four views as PNG files here")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    d = figures(a.out, a.still_px)
    if a.stills:
        d["stills"] = [str(p) for p in write_stills(a.out / "demo.mp4", a.stills)]
    print(json.dumps(d) if a.json else _text(d))
    return 0


if __name__ == "__main__":
    sys.exit(main())
