"""bodycast rigger: entry point (reads config, wires the bus, loops). Work lives in sibling modules.

Subscribes scan.capture (latched), builds the body model in a worker thread (build.py) and
publishes it on scan.body (latched): a new capture gives a new model with a new scan_id. A capture
no model can be built from (a view missing, views of different people, failed alignment...) is
a logged error and a counted drop (``bodycast health rigger``), never a model.
"""
from __future__ import annotations

import logging
from concurrent.futures import Future, ThreadPoolExecutor

from bodycast.config import COMMON, Setting, add_flags, load
from bodycast.log import event
from bodycast.service import Runtime

from .align import CaptureError
from .build import Params, build_model

SETTINGS = [
    *COMMON,
    Setting("method", "skin", "skinning method: skin (bone-heat weights, 4 influences) or cages (the thesis's 21 rigid parts + linking meshes)"),
    Setting("poisson_depth", 8, "screened Poisson octree depth (8: ~9 mm cells, ~30k vertices; 7: coarser and faster)", int),
    Setting("trim_m", 0.06, "drop Poisson surface farther than this from any observed point (where also sparsely supported), metres", float),
    Setting("silhouette", True, "refine the skeleton alignment by the views' outlines (each view's rim on the other camera's silhouette)", bool),
    Setting("max_sil_rmse_m", 0.02, "reject the capture when the outline residual of the alignment exceeds this (RMS, metres)", float),
    Setting("icp", True, "refine the skeleton alignment by point-to-plane ICP on the surface both views see", bool),
    Setting("max_joint_rmse_m", 0.08, "reject the capture when the skeletons fit worse than this (RMS, metres)", float),
    Setting("max_icp_rmse_m", 0.015, "reject the capture when the ICP residual exceeds this (metres)", float),
    Setting("max_bone_diff", 0.2, "reject the capture when the views' bone lengths differ by more than this (median relative)", float),
    Setting("atlas_px", 1024, "texture atlas width in pixels (height is half)", int),
    Setting("jpeg_quality", 90, "JPEG quality of the atlas", int),
    Setting("heat_voxel_m", 0.02, "grid of the decimated copy the bone-heat weights are solved on, metres (0 = the full mesh)", float),
]


def add_arguments(p):
    add_flags(p, SETTINGS)


def params_from(cfg) -> Params:
    if cfg.method not in ("skin", "cages"):
        raise SystemExit(f"bodycast rigger: --method must be skin or cages, not {cfg.method!r}")
    return Params(method=cfg.method, poisson_depth=cfg.poisson_depth, trim_m=cfg.trim_m, icp=cfg.icp,
                  silhouette=cfg.silhouette, max_sil_rmse_m=cfg.max_sil_rmse_m,
                  max_joint_rmse_m=cfg.max_joint_rmse_m, max_icp_rmse_m=cfg.max_icp_rmse_m,
                  max_bone_diff=cfg.max_bone_diff, atlas_px=cfg.atlas_px, jpeg_quality=cfg.jpeg_quality,
                  heat_voxel_m=cfg.heat_voxel_m)


def run(args) -> int:
    cfg = load(SETTINGS, args)
    params = params_from(cfg)
    stats = {"models": 0, "failed": 0, "last_build_s": None, "last_scan_id": None, "last_error": None, "building": False}
    rt = Runtime("rigger", cfg, status=lambda: dict(stats, method=params.method))
    log, bus = rt.log, rt.bus
    bus.subscribe("scan.capture")
    pub = bus.publisher("scan.body")
    pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="rigger-build")
    job: Future | None = None
    job_capture = None
    pending = None  # the newest capture that arrived while a build was running
    try:
        while rt.running:
            for m in bus.poll(50 if job else 200):
                if m.topic == "scan.capture":
                    pending = m
            if job is None and pending is not None:
                job_capture, pending = pending, None
                stats["building"] = True
                event(log, logging.INFO, "building body model", capture_id=job_capture.fields.get("capture_id"),
                      method=params.method)
                job = pool.submit(build_model, job_capture.fields, params)
            if job is not None and job.done():
                cid = job_capture.fields.get("capture_id")
                stats["building"] = False
                try:
                    model, rep = job.result()
                except CaptureError as e:
                    stats["failed"] += 1
                    stats["last_error"] = str(e)
                    bus.drops.drop("scan.capture", e.reason, e.detail)
                    event(log, logging.ERROR, f"no body model from capture {cid}: {e.detail}", reason=e.reason,
                          capture_id=cid)
                except Exception as e:  # a bug or an input nobody foresaw: count it, keep running
                    stats["failed"] += 1
                    stats["last_error"] = f"{type(e).__name__}: {e}"
                    bus.drops.drop("scan.capture", "build_error", f"{type(e).__name__}: {e}")
                    log.exception("body model build failed", extra={"fields": {"capture_id": cid}})
                else:
                    n = pub.publish(model.to_msg(), seq=model.scan_id, stamp_ns=job_capture.header["stamp_ns"],
                                    frame_id="front")
                    stats["models"] += 1
                    stats["last_build_s"] = round(rep.timings_s["total"], 3)
                    stats["last_scan_id"] = model.scan_id
                    event(log, logging.INFO, "scan.body published", scan_id=model.scan_id, capture_id=cid,
                          bytes=n, **rep.as_dict())
                job = None
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        rt.close()
    return 0
