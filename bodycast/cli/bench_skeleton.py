"""``bodycast bench skeleton --input FILE``: skeleton codec bytes per frame and errors on a recording.

FILE is anything the sensor's skeleton-file source reads (kinectron JSON, LabanotationSuite CSV,
NTU .skeleton). Every body of every frame is encoded and decoded; prints frames (payloads),
bytes_per_frame_mean/max (codec payload bytes), max_joint_error_mm, max_rotation_error_deg
against the float input, and the thesis's 3558 bytes per frame for comparison.
"""
from __future__ import annotations

import json
import sys
import time

import numpy as np

from bodycast import skelcodec

THESIS_BYTES_PER_FRAME = 3558


def load_recording(path) -> list[tuple[int, list[dict]]]:
    """[(stamp_ns, bodies)] of a skeleton file, read by the sensor's skeleton-file source."""
    from services.sensor.skeleton_file import SkeletonFileSource
    return [(int(f.stamp_ns), list(f.bodies or [])) for f in SkeletonFileSource(path).frames()]


def measure(frames: list[tuple[int, list[dict]]], keyframe_interval: int = 30, position_step_m: float = 0.002,
            rotation_step_deg: float = 1.0) -> dict:
    enc = skelcodec.Encoder(keyframe_interval, position_step_m, rotation_step_deg)
    dec = skelcodec.Decoder()
    sizes, pe, re, t_enc, t_dec = [], 0.0, 0.0, 0.0, 0.0
    for stamp, bodies in frames:
        for b in bodies:
            t0 = time.perf_counter()
            p = enc.encode(b, stamp)
            t1 = time.perf_counter()
            d = dec.decode(p)
            t_dec += time.perf_counter() - t1
            t_enc += t1 - t0
            if d is None:
                raise RuntimeError("decoder lost sync on a lossless stream")
            a, r = skelcodec.max_errors(b, d)
            pe, re = max(pe, a), max(re, r)
            sizes.append(len(p))
    n = max(1, len(sizes))
    return {"frames": len(sizes), "bytes_per_frame_mean": round(float(np.mean(sizes)) if sizes else 0.0, 2),
            "bytes_per_frame_max": int(max(sizes, default=0)), "max_joint_error_mm": round(pe, 3),
            "max_rotation_error_deg": round(re, 3), "thesis_bytes_per_frame": THESIS_BYTES_PER_FRAME,
            "keyframe_interval": keyframe_interval, "encode_us_mean": round(t_enc / n * 1e6, 1),
            "decode_us_mean": round(t_dec / n * 1e6, 1)}


def add_arguments(p):
    p.add_argument("--input", required=True, help="skeleton file (kinectron JSON, LabanotationSuite CSV, NTU .skeleton)")
    p.add_argument("--keyframe-interval", type=int, default=30)
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args) -> int:
    print(f"bench skeleton: reading {args.input}", file=sys.stderr)
    r = measure(load_recording(args.input), args.keyframe_interval)
    r["input"] = str(args.input)
    if args.json:
        print(json.dumps(r))
    else:
        for k, v in r.items():
            print(f"{k:24s} {v}")
    return 0
