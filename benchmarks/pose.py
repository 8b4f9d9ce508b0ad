"""``bodycast bench pose [--json]``: the pose service's skeleton against the synthetic truth.

The synthetic person performs a scripted session (``--session``, default ``default``: 30 s of
front, turn, back, turn and 21 s of motion) with depth noise and flying pixels on and its
joints exact (no jitter), rendered once into a cached recording with JPEG colour (as the
sensor sends it on a network). The pose pipeline of the service (services/pose: decode,
landmarks, lifting, mapping, One Euro filter, orientations, depth-only body index) runs over
every frame in the device environment (``.venv-device``: mediapipe needs numpy < 2; this
benchmark spawns ``python -m benchmarks.pose --worker`` there) and is compared with the truth:

* ``mean_joint_error_mm``, ``p95_joint_error_mm``: 3D distance over the 25 joints and the frames
  with a body; ``per_joint_mm`` (mean per Kinect joint); ``per_phase_mm`` (mean per phase);
* ``jitter_mm``: mean joint displacement per frame (median over frames) while the person
  stands still (frames whose true joints moved < 0.5 mm);
* ``detected_fraction``: frames with a body / frames;
* ``ms_per_frame_median``: the service's per-frame work (JPEG decode to published body and body
  index); ``detect_ms_median``: the landmark model alone; ``orientation_error_deg_median``
  (non-leaf joints); ``body_index_iou_mean`` against the renderer's body index.

Targets: mean joint error <= 40 mm, <= 33 ms per frame. The mapping's constants were fitted on
this same person (services/pose/kinect_map.py says how): the figures measure the pipeline on
the body it was tuned on, not a new person.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from .lib.options import positive_int
from .lib.output import add_json_flag, emit

DEVICE_PYTHON = Path(__file__).resolve().parents[1] / ".venv-device" / "bin" / "python"


def add_arguments(p):
    p.add_argument("--session", default="default", choices=("default", "quick", "back_first"),
                   help="synthetic session (default: default)")
    p.add_argument("--frames", type=non_negative_int, default=0, help="use only the first N frames (0 = all)")
    p.add_argument("--width-px", type=int, default=480, help="colour width for the landmark model (default 480, the pose service's)")
    p.add_argument("--threads", type=positive_int, default=1, help="CPU threads of the landmark model (default 1, the pose service's)")
    p.add_argument("--cache-dir", default="", help="where the rendered recording is kept (default ~/.cache/bodycast/bench-pose)")
    p.add_argument("--worker", nargs=2, metavar=("RECORDING", "OUT"), help=argparse.SUPPRESS)
    add_json_flag(p)


def non_negative_int(s: str) -> int:
    v = int(s)
    if v < 0:
        raise ValueError(f"expected 0 or more, got {v}")
    return v


# ---------------------------------------------------------------- the recording (main env)
def recording(session: str, cache_dir: str) -> str:
    """The cached recording of ``session`` (rendered when missing or stale)."""
    from services.sensor.cache import synthetic_code_hash
    from services.sensor.publish import record
    from services.sensor.synthetic import SyntheticSource

    folder = Path(cache_dir or os.path.join(os.path.expanduser("~"), ".cache", "bodycast", "bench-pose"))
    folder.mkdir(parents=True, exist_ok=True)
    path = str(folder / f"pose-{session}.mcap")
    imp = {"depth_noise": True, "flying_pixels": True, "joint_jitter": False, "inferred_joints": False}
    settings = {"bench": "pose", "session": session, "imperfections": imp, "color_jpeg": True,
                "jpeg_quality": 90, "code": synthetic_code_hash()}
    src = SyntheticSource(session=session, imperfections=imp)
    record(src, path, settings, color_jpeg=True, jpeg_quality=90, progress=sys.stderr.isatty())
    return path


# ---------------------------------------------------------------- the worker (device env)
def work(path: str, out: str, width_px: int, limit: int = 0, threads: int = 1) -> None:
    """Run the pose pipeline over ``path``; write per-frame results to ``out`` (.npz)."""
    from services.pose.body import PoseTracker
    from services.pose.landmarks import Detector
    from services.pose.recording import color_of
    from services.pose.segment import Segmenter

    cal: list = []
    det = Detector(width_px, threads=threads)
    tracker = seg = None
    rows = {k: [] for k in ("seq", "pos", "rot", "state", "truth_pos", "truth_rot", "ms", "detect_ms", "iou")}
    for f in _frames_raw(path, cal):
        if limit and len(rows["seq"]) >= limit:
            break
        if tracker is None:
            tracker, seg = PoseTracker(cal[0]), Segmenter(cal[0].depth)
        t0 = time.perf_counter()
        img = color_of(f["color"], width_px)
        lm = det.detect(img, (int(f["color"]["width_px"]), int(f["color"]["height_px"])))
        body = tracker.update(f["stamp"], lm, f["depth"])
        mask = seg.mask(f["depth"], body["position_m"], body["tracking_state"]) if body else None
        rows["ms"].append((time.perf_counter() - t0) * 1000)
        rows["detect_ms"].append(lm.seconds * 1000 if lm else np.nan)
        tb = f["bodies"][0]
        rows["seq"].append(f["seq"])
        rows["truth_pos"].append(tb["position_m"])
        rows["truth_rot"].append(tb["orientation_xyzw"])
        nan = np.full((25, 3), np.nan, np.float32)
        rows["pos"].append(body["position_m"] if body else nan)
        rows["rot"].append(body["orientation_xyzw"] if body else np.full((25, 4), np.nan, np.float32))
        rows["state"].append(body["tracking_state"] if body else np.zeros(25, np.uint8))
        if mask is not None and f["body_index"] is not None:
            t, m = f["body_index"] == 0, mask == 0
            rows["iou"].append((t & m).sum() / max((t | m).sum(), 1))
        else:
            rows["iou"].append(np.nan)
    np.savez(out, **{k: np.asarray(v) for k, v in rows.items()})


def _frames_raw(path: str, cal: list):
    """Like services.pose.recording.frames, colour left encoded (the worker times its decode)."""
    from bodycast import codec, mcapio
    from bodycast.camera import Calibration

    pending: dict = {}
    for rec in mcapio.read(path, ["sensor.calibration", "sensor.color", "sensor.depth", "sensor.bodies",
                                  "sensor.body_index"]):
        m = codec.decode(rec.parts, rec.topic)
        if rec.topic == "sensor.calibration":
            cal.append(Calibration.from_msg(m.fields))
            continue
        seq = int(m.header["seq"])
        pending.setdefault(seq, {"seq": seq, "stamp": int(m.header["stamp_ns"]), "body_index": None})
        key = {"sensor.color": "color", "sensor.depth": "depth", "sensor.bodies": "bodies", "sensor.body_index": "body_index"}[rec.topic]
        slot = pending[seq]
        slot[key] = (m.fields if key == "color" else m.fields["depth_mm"] if key == "depth"
                     else list(m.fields["bodies"]) if key == "bodies" else m.fields["body_index"])
        for s in sorted(k for k in pending if k < seq):
            yield pending.pop(s)
    for s in sorted(pending):
        yield pending.pop(s)


# ---------------------------------------------------------------- metrics (main env)
def metrics(r: dict, session: str) -> dict:
    from bodycast.rotations import rotation_error_deg
    from bodycast.skeleton import JOINTS, LEAVES
    from services.sensor.synthetic import motion

    pos, truth = r["pos"].astype(np.float64), r["truth_pos"].astype(np.float64)
    found = np.isfinite(pos).all((1, 2))
    err = np.linalg.norm(pos - truth, axis=2) * 1000  # (F, 25) mm
    e = err[found]
    t_s = (r["seq"] - r["seq"][0]) / 30.0
    per_phase: dict = {}
    for name, t0, t1, _ in motion.phases(session):
        sel = found & (t_s >= t0) & (t_s < t1)
        if sel.any():
            per_phase.setdefault(name, []).append(err[sel])
    per_phase = {k: round(float(np.concatenate(v).mean()), 1) for k, v in per_phase.items()}
    moved = np.r_[np.inf, np.linalg.norm(np.diff(truth, axis=0), axis=2).mean(1) * 1000]
    still = (moved < 0.5) & found & np.r_[False, found[:-1]]
    jit = np.linalg.norm(np.diff(pos, axis=0), axis=2).mean(1) * 1000
    jit = jit[still[1:]]
    nonleaf = [j for j in range(25) if j not in LEAVES]
    rot_err = rotation_error_deg(r["rot"][found][:, nonleaf].astype(np.float64), r["truth_rot"][found][:, nonleaf].astype(np.float64))
    ms = np.asarray(r["ms"])
    return {
        "session": session, "frames": int(len(found)),
        "mean_joint_error_mm": round(float(e.mean()), 1) if e.size else None,
        "p95_joint_error_mm": round(float(np.percentile(e, 95)), 1) if e.size else None,
        "per_joint_mm": {j: round(float(v), 1) for j, v in zip(JOINTS, e.mean(0))} if e.size else {},
        "per_phase_mm": per_phase,
        "jitter_mm": round(float(np.median(jit)), 2) if jit.size else None,
        "still_frames": int(still.sum()),
        "detected_fraction": round(float(found.mean()), 3),
        "ms_per_frame_median": round(float(np.median(ms[5:] if len(ms) > 10 else ms)), 1),
        "ms_per_frame_p90": round(float(np.percentile(ms[5:] if len(ms) > 10 else ms, 90)), 1),
        "detect_ms_median": round(float(np.nanmedian(r["detect_ms"])), 1),
        "orientation_error_deg_median": round(float(np.median(rot_err)), 1) if rot_err.size else None,
        "body_index_iou_mean": round(float(np.nanmean(r["iou"])), 3) if np.isfinite(r["iou"]).any() else None,
        "model": "mediapipe 0.10.21 pose_landmark_full (model_complexity=1)",
        "targets": {"mean_joint_error_mm": 40, "ms_per_frame": 33},
    }


def _mediapipe_here() -> bool:
    import importlib.util
    return importlib.util.find_spec("mediapipe") is not None


def run(args) -> int:
    if args.worker:
        work(args.worker[0], args.worker[1], args.width_px, args.frames, args.threads)
        return 0
    path = recording(args.session, args.cache_dir)
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "pose.npz")
        if _mediapipe_here():
            work(path, out, args.width_px, args.frames, args.threads)
        else:
            if not DEVICE_PYTHON.exists():
                raise SystemExit(f"bodycast bench pose: needs the device environment {DEVICE_PYTHON.parent.parent} "
                                 "(mediapipe, numpy < 2): run scripts/setup.sh")
            cmd = [str(DEVICE_PYTHON), "-m", "benchmarks.pose", "--worker", path, out, "--width-px", str(args.width_px),
                   "--frames", str(args.frames or 0), "--threads", str(args.threads)]
            res = subprocess.run(cmd, capture_output=True, text=True, cwd=Path(__file__).resolve().parents[1])
            if res.returncode != 0:
                tail = " ".join(res.stderr.strip().splitlines()[-3:])
                raise SystemExit(f"bodycast bench pose: the pose worker failed: {tail}")
        r = dict(np.load(out))
    result = metrics(r, args.session)
    result["width_px"], result["threads"] = args.width_px, args.threads
    return emit(result, args.json)


def main(argv=None) -> int:
    """``python -m benchmarks.pose`` (the worker, in the device environment)."""
    p = argparse.ArgumentParser(prog="benchmarks.pose")
    add_arguments(p)
    return run(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
