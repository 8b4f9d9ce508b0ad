"""``bodycast bench sensor [--json]``: synthetic sensor render time per frame.

Renders ``--frames`` frames spread over the default session (imperfections on, colour raw) and
reports the median / p90 wall-clock milliseconds (and the CPU time of the rendering thread:
on a shared machine wall > CPU) per frame for the whole frame (pose + depth + body index +
colour + skeleton), for depth-only frames (``--no-color`` part), the encode cost of one frame's
messages, and the projected time to record the default 30 s session at 30 fps
(frames x (render + encode) on one core; ``bodycast sensor --record`` overlaps the two).
"""
from __future__ import annotations

import time

import numpy as np

from .lib.options import positive_int
from .lib.output import add_json_flag, emit


def add_arguments(p):
    p.add_argument("--frames", type=positive_int, default=40, help="frames to time (default 40)")
    p.add_argument("--session", default="default", help="synthetic session (default: default)")
    add_json_flag(p)
    p.add_argument("--sheet", metavar="FILE.png", help="also write a contact sheet (colour above depth) of 8 frames")


def _time(src, ts, cpu: list | None = None) -> list[float]:
    out = []
    for t in ts:
        t0, c0 = time.perf_counter(), time.thread_time()
        src.frame_at(t)
        out.append((time.perf_counter() - t0) * 1000)
        if cpu is not None:
            cpu.append((time.thread_time() - c0) * 1000)
    return out


def run(args) -> int:
    from services.sensor.publish import encode_frame
    from services.sensor.synthetic import SyntheticSource

    t0 = time.perf_counter()
    src = SyntheticSource(session=args.session)
    setup_s = time.perf_counter() - t0
    src.frame_at(0.0)  # warm-up (compiled loops load from the numba cache)
    ts = np.linspace(0, src.duration_s, args.frames, endpoint=False)
    cpu: list = []
    full = _time(src, ts, cpu)
    nocolor = SyntheticSource(session=args.session, color=False)
    nocolor.frame_at(0.0)
    depth = _time(nocolor, ts[: max(5, len(ts) // 2)])
    f = src.frame_at(float(ts[len(ts) // 2]))
    enc = []
    for _ in range(5):
        t1 = time.perf_counter()
        encode_frame(f, f.seq, f.stamp_ns)
        enc.append((time.perf_counter() - t1) * 1000)
    enc_jpeg = []
    for _ in range(3):
        t1 = time.perf_counter()
        encode_frame(f, f.seq, f.stamp_ns, color_jpeg=True)
        enc_jpeg.append((time.perf_counter() - t1) * 1000)
    n_default = int(round(30.0 * 30))
    res = {
        "frames_timed": len(full),
        "render_ms_median": round(float(np.median(full)), 2),
        "render_ms_p90": round(float(np.percentile(full, 90)), 2),
        "render_cpu_ms_median": round(float(np.median(cpu)), 2),
        "render_no_color_ms_median": round(float(np.median(depth)), 2),
        "encode_raw_ms_median": round(float(np.median(enc)), 2),
        "encode_jpeg_ms_median": round(float(np.median(enc_jpeg)), 2),
        "setup_s": round(setup_s, 2),
        "projected_default_session_s": round(n_default * (float(np.median(full)) + float(np.median(enc))) / 1000, 1),
        "realtime_fps_render_only": round(1000 / float(np.median(full)), 1),
    }
    if args.sheet:
        res["sheet"] = write_sheet(src, args.sheet)
    return emit(res, args.json)


def write_sheet(src, path: str, n: int = 8) -> str:
    """Contact sheet of n frames over the session: colour (top) and depth 1.5-4 m (bottom)."""
    import cv2
    tiles = []
    for t in np.linspace(0, src.duration_s, n, endpoint=False) + 0.5:
        f = src.frame_at(float(t))
        c = cv2.resize(f.color_bgr[60:1080, 480:1440], (240, 255))
        d = np.clip((f.depth_mm.astype(np.float32) - 1500) / 2500 * 255, 0, 255).astype(np.uint8)
        d = cv2.applyColorMap(255 - d, cv2.COLORMAP_TURBO)
        d[f.depth_mm == 0] = 0
        d = cv2.resize(d[20:424, 96:416], (240, 255))
        tile = np.vstack([c, d])
        cv2.putText(tile, f"{t:.1f} s", (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
        tiles.append(tile)
    cv2.imwrite(path, np.hstack(tiles))
    return path

