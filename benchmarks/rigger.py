"""``bodycast bench rigger``: time to build the body model from a capture, and its fidelity.

The capture is made by the real pipeline: the synthetic sensor's ``quick`` session (MakeHuman
person, scanning pose) at the middle of its front and back phases, each frame turned into a view
by the segmenter's ViewBuilder (the back one mirrored as the segmenter's capture does). The
model is built ``--repeat`` times (first run included in ``runs_s``); fidelity is measured
against the sensor's ground-truth mesh in the front frame.
"""
from __future__ import annotations

import argparse
import functools
import sys
import time

import numpy as np

from bodycast.surface_distance import surface_error

from .lib.options import positive_int
from .lib.output import add_json_flag, emit


@functools.lru_cache(maxsize=4)
def synthetic_capture(imperfections: bool = False, seed: int = 0, session: str = "quick") -> tuple[dict, np.ndarray, np.ndarray]:
    """(scan_capture field map, ground-truth vertices (N, 3) float32 metres in the front frame,
    ground-truth faces (F, 3) int32) from the synthetic sensor and the segmenter's view builder."""
    from services.sensor.synthetic import SyntheticSource

    src = SyntheticSource(session=session, imperfections=imperfections, truth=True, seed=seed)
    cap, front = capture_views(src)
    return cap, np.asarray(front.truth["vertices_m"], np.float32), np.asarray(src.faces, np.int32)


def capture_views(src) -> tuple[dict, object]:
    """(scan_capture field map, the front SensorFrame (truth with faces)) of a SyntheticSource
    made with ``truth=True``: its frames at the middle of the front and back phases, each turned
    into a view by the segmenter and chosen by the operator's manual capture."""
    from services.segmenter.pairing import FrameSet
    from services.segmenter.pipeline import Params, Segmenter

    seg = Segmenter(Params(auto_capture=False), src.calibration)
    cap, front = None, None
    for name in ("front", "back"):  # the operator's manual capture: `bodycast capture front|back`
        t0, t1 = next((a, b) for n, a, b, _ in src.phases if n == name)
        fr = src.frame_at(0.5 * (t0 + t1), truth_faces=True)
        out = seg.process(FrameSet(seq=fr.seq, stamp_ns=fr.stamp_ns, bodies=fr.bodies, color_bgr=fr.color_bgr,
                                   depth_mm=fr.depth_mm, body_index=fr.body_index))
        if out.reject:
            raise RuntimeError(f"segmenter rejected the {name} frame: {out.reject}")
        reply, c = seg.command(name)
        if not reply.get("ok"):
            raise RuntimeError(f"segmenter refused '{name}': {reply}")
        cap = c or cap
        if name == "front":
            front = fr
    if cap is None:
        raise RuntimeError("segmenter gave no capture")
    return cap, front


def add_arguments(p: argparse.ArgumentParser):
    add_json_flag(p)
    p.add_argument("--repeat", type=positive_int, default=3, help="builds to time")
    p.add_argument("--method", default="skin", choices=("skin", "cages", "template"))
    p.add_argument("--imperfections", action="store_true", help="sensor noise, flying pixels, joint jitter on")
    p.add_argument("--poisson-depth", type=positive_int, default=8, help="screened Poisson reconstruction depth")


def run(args) -> int:
    from bodycast import codec
    from services.rigger.build import Params, build_model

    t = time.perf_counter()
    print("bench rigger: making the synthetic capture ...", file=sys.stderr)
    cap, gv, gf = synthetic_capture(bool(args.imperfections))
    prep = time.perf_counter() - t
    params = Params(method=args.method, poisson_depth=args.poisson_depth)
    runs, cpus, model, rep = [], [], None, None
    for k in range(args.repeat):
        t, c = time.perf_counter(), time.process_time()
        model, rep = build_model(cap, params)
        runs.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
        print(f"bench rigger: build {k + 1}/{args.repeat}: {runs[-1]:.2f} s", file=sys.stderr)
    msg = model.to_msg()
    nbytes = sum(len(memoryview(x).cast("B")) for x in codec.encode(codec.make_header("body_model", 1, 0), msg))
    out = {"bench": "rigger", "method": args.method, "imperfections": bool(args.imperfections),
           "build_s_median": round(float(np.median(runs)), 3), "build_s_min": round(float(np.min(runs)), 3),
           "cpu_s_median": round(float(np.median(cpus)), 3), "runs_s": [round(r, 3) for r in runs],
           "stages_s": rep.timings_s, "target_s": 3.0, "capture_prep_s": round(prep, 2),
           "vertices": rep.vertices, "faces": rep.faces, "surface_vertices": rep.surface_vertices,
           "boundary_length_m": round(rep.boundary_length_m, 4), "joint_rmse_m": round(rep.joint_rmse_m, 5),
           "fit_rmse_m": round(rep.fit_rmse_m, 5),
           "icp_rmse_m": None if not np.isfinite(rep.icp_rmse_m) else round(rep.icp_rmse_m, 5),
           "silhouette_rmse_m": None if not np.isfinite(rep.silhouette_rmse_m) else round(rep.silhouette_rmse_m, 5),
           "icp_pairs": rep.icp_pairs, "texture_bytes": len(model.texture_jpeg), "seen_fraction": round(rep.seen_fraction, 4),
           "scan_body_bytes": nbytes,
           **surface_error(model.vertices_m, model.faces, gv, gf)}
    return emit(out, args.json)
