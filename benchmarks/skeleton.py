"""``bodycast bench skeleton --input FILE``: skeleton codec bytes per frame, errors and the entropy
bound on a recording.

FILE is anything the sensor's skeleton-file source reads (kinectron JSON, LabanotationSuite CSV,
NTU .skeleton). Every body of every frame is encoded and decoded (:mod:`bodycast.skelcodec`).
Prints:

* ``bytes_per_frame_mean`` / ``_max`` (codec payload bytes, keyframes included),
  ``keyframe_bytes_mean``, ``delta_bytes_mean``; the thesis's 3558 bytes per frame;
* ``max_joint_error_mm``; ``max_rotation_error_deg``: on what is sent (the twist about the
  decoded bone for twist-mode joints, the whole rotation for full-mode ones);
  ``max_rotation_full_error_deg``: the whole decoded rotation against the float input (twist
  joints add their decoded bone direction's error: position quantization on short bones);
* the bound: ``residual_entropy_bits_per_delta``, the zero-order entropy of the integer residuals
  the delta frames send (each stream's own histogram over the whole recording: per joint and
  component the BCC parity and the halves given it, per joint the twist, the time step), against
  ``delta_coded_bits_mean`` (what the entropy coder spent on them, framing excluded), and
  ``bytes_per_frame_at_entropy``: the mean if every delta frame's residuals cost exactly that
  entropy (keyframes and framing as sent);
* mean encode / decode time per frame (us), from ``time.process_time`` (CPU time of this
  process, less sensitive than wall time to other work on the machine).

``--full-orientations`` sends every orientation whole (no swing from the bones) for comparison.
"""
from __future__ import annotations

import math
import sys
import time
from collections import Counter, defaultdict

import numpy as np

from bodycast import skelcodec, skelmetrics
from bodycast.skeleton_file import load_recording

from .lib.options import input_file, positive_float, positive_int
from .lib.output import add_json_flag, emit

THESIS_BYTES_PER_FRAME = 3558
FRAMING_BYTES = 5  # a delta frame's 3 header bytes and 2 CRC bytes


def entropy_bits(values: list) -> float:
    """Zero-order entropy of a list of symbols, bits per symbol."""
    n = len(values)
    return -sum(c / n * math.log2(c / n) for c in Counter(values).values()) if n else 0.0


def measure(frames: list[tuple[int, list[dict]]], keyframe_interval: int = 30, position_error_m: float = 0.00173,
            rotation_error_deg: float = 0.87, derive_swing: bool = True) -> dict:
    """Every body of every ``(stamp_ns, bodies)`` frame through one Encoder and Decoder (see the
    module docstring for the fields returned)."""
    enc = skelcodec.Encoder(keyframe_interval, position_error_m, rotation_error_deg, derive_swing)
    enc.residuals = []
    dec = skelcodec.Decoder()
    sizes, keys, streams = [], [], defaultdict(list)
    pe = re = rf = 0.0
    t_enc = t_dec = 0.0
    for stamp, bodies in frames:
        for b in bodies:
            t0 = time.process_time()
            p = enc.encode(b, stamp)
            t1 = time.process_time()
            d = dec.decode(p)
            t_dec += time.process_time() - t1
            t_enc += t1 - t0
            if d is None:
                raise RuntimeError("decoder lost sync on a lossless stream")
            e = skelmetrics.errors(b, d)
            pe, re, rf = max(pe, e["joint_mm"]), max(re, e["rotation_deg"]), max(rf, e["rotation_full_deg"])
            sizes.append(len(p))
            keys.append(bool(d["keyframe"]))
            if not d["keyframe"]:
                for k, v in enc.residuals:
                    streams[k].append(v)
    n = max(1, len(sizes))
    sz = np.asarray(sizes, np.float64)
    key = np.asarray(keys, bool)
    n_delta = int((~key).sum())
    h = sum(len(v) * entropy_bits(v) for v in streams.values()) / max(1, n_delta)
    coded = float((sz[~key] - FRAMING_BYTES).mean() * 8) if n_delta else 0.0
    at_entropy = (float(sz[key].sum()) + n_delta * (FRAMING_BYTES + h / 8)) / n if sizes else 0.0
    return {"frames": len(sizes), "bytes_per_frame_mean": round(float(sz.mean()) if sizes else 0.0, 2),
            "bytes_per_frame_max": int(sz.max()) if sizes else 0,
            "keyframe_bytes_mean": round(float(sz[key].mean()), 1) if key.any() else None,
            "delta_bytes_mean": round(float(sz[~key].mean()), 2) if n_delta else None,
            "max_joint_error_mm": round(pe, 3), "max_rotation_error_deg": round(re, 3),
            "max_rotation_full_error_deg": round(rf, 3),
            "residual_entropy_bits_per_delta": round(h, 1), "delta_coded_bits_mean": round(coded, 1),
            "bytes_per_frame_at_entropy": round(at_entropy, 2),
            "thesis_bytes_per_frame": THESIS_BYTES_PER_FRAME, "keyframe_interval": keyframe_interval,
            "format": skelcodec.FORMAT, "position_error_bound_mm": round(enc.max_position_error_m * 1000, 3),
            "twist_error_bound_deg": round(enc.max_twist_error_deg, 3), "derive_swing": derive_swing,
            "encode_us_mean": round(t_enc / n * 1e6, 1), "decode_us_mean": round(t_dec / n * 1e6, 1)}


def add_arguments(p):
    p.add_argument("--input", required=True, type=input_file,
                   help="skeleton file (kinectron JSON, LabanotationSuite CSV, NTU .skeleton)")
    p.add_argument("--keyframe-interval", type=positive_int, default=30)
    p.add_argument("--position-error-mm", type=positive_float, default=1.73, help="max joint error, mm")
    p.add_argument("--rotation-error-deg", type=positive_float, default=0.87, help="max twist / rotation error, degrees")
    p.add_argument("--full-orientations", action="store_true",
                   help="send every orientation whole instead of the twist about its bone")
    add_json_flag(p)


def run(args) -> int:
    frames = load_recording(args.input)  # a bad file: SourceError, one line from the CLI
    print(f"bench skeleton: {len(frames)} frames from {args.input}", file=sys.stderr)
    r = measure(frames, args.keyframe_interval, args.position_error_mm / 1000.0, args.rotation_error_deg,
                not args.full_orientations)
    r["input"] = str(args.input)
    return emit(r, args.json)
