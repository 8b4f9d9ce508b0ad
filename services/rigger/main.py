"""bodycast rigger: entry point (reads config, wires the bus, loops). Work lives in sibling modules.

Subscribes scan.capture (latched), builds the body model (build.py) in a worker process started
once (isolated.py; a native crash there is a counted ``build_crashed`` drop and a new worker, never
a dead service), waited on by a latest-wins thread so health keeps answering, and publishes it on
scan.body (latched): a new capture gives a new model with a new scan_id. A capture no model can be built from (a view missing, views of different people, failed alignment...) is
a logged error and a counted drop (``bodycast health rigger``), never a model.
"""
from __future__ import annotations

import logging

from bodycast.config import COMMON, add_flags, fill, load, scoped, settings_from
from bodycast.latest import LatestWins
from bodycast.log import event
from bodycast.service import Runtime

from .errors import CaptureError
from .build import Params
from .isolated import IsolatedBuilder, WorkerError

SETTINGS = [
    *COMMON,
    *scoped("rigger", settings_from(Params, {
        "method": "skinning method: skin (bone-heat weights, 4 influences), cages (the thesis's 21 rigid parts + linking meshes) or template (the parametric MakeHuman body fitted to the views; the front view alone is enough)",
        "poisson_depth": "screened Poisson octree depth (8: ~9 mm cells, ~30k vertices; 7: coarser and faster)",
        "trim_m": "drop Poisson surface farther than this from any observed point (where also sparsely supported), metres",
        "silhouette": "refine the skeleton alignment by the views' outlines (each view's rim on the other camera's silhouette)",
        "max_sil_rmse_m": "reject the capture when the outline residual of the alignment exceeds this (RMS, metres)",
        "icp": "refine the skeleton alignment by point-to-plane ICP on the surface both views see",
        "max_joint_rmse_m": "reject the capture when the skeletons fit worse than this (RMS, metres)",
        "max_icp_rmse_m": "reject the capture when the ICP residual exceeds this (metres)",
        "max_bone_diff": "reject the capture when the views' bone lengths differ by more than this (median relative)",
        "atlas_px": "texture atlas width in pixels (height is half)",
        "jpeg_quality": "JPEG quality of the atlas",
        "heat_voxel_m": "grid of the decimated copy the bone-heat weights are solved on, metres (0 = the full mesh)",
        "template_px": "side of the template method's square texture in its UV layout, pixels",
    }, choices={"method": ("skin", "cages", "template")})),
]


def add_arguments(p):
    add_flags(p, SETTINGS)


def params_from(cfg) -> Params:
    """The build's knobs from the resolved settings (their defaults live in ``Params``)."""
    return fill(Params, cfg)


def run(args) -> int:
    cfg = load(SETTINGS, args)
    params = params_from(cfg)
    if params.method == "template":  # read the template once, not on the first capture's clock
        from bodycast import template_body
        try:
            template_body.load()
        except template_body.TemplateMissing as e:  # every capture will be refused with this reason
            logging.getLogger("rigger").error(str(e))
    stats = {"models": 0, "failed": 0, "last_build_s": None, "last_scan_id": None, "last_error": None}
    log = logging.getLogger("rigger")  # the Runtime's logger
    # newest capture wins; every finished build is published (a newer capture then replaces it)
    builder = IsolatedBuilder(params)  # the worker process: open3d/scipy imported there once, now
    worker = LatestWins(lambda m: builder.build(m.fields), "rigger-build", skip_superseded=False,
                        on_start=lambda m: event(log, logging.INFO, "building body model",
                                                 capture_id=m.fields.get("capture_id"), method=params.method))
    rt = Runtime("rigger", cfg, status=lambda: dict(stats, building=worker.running, method=params.method,
                                                          worker_pid=builder.pid, worker_restarts=builder.restarts))
    bus = rt.bus
    bus.subscribe("scan.capture")
    pub = bus.publisher("scan.body")
    try:
        while rt.running:
            for m in bus.poll(50 if worker.busy else 200):
                if m.topic == "scan.capture":
                    worker.submit(m)
            for d in worker.ready():
                on_built(d, stats, bus, pub, log)
    finally:
        builder.close()  # ends a running build too (SIGTERM to the worker), so the thread returns
        worker.close(wait=True)
        rt.close()
    return 0


def on_built(d, stats: dict, bus, pub, log) -> None:
    """Publish a finished build (a :class:`bodycast.latest.Done` for one scan.capture message), or
    count and log why there is no model."""
    cid = d.item.fields.get("capture_id")
    e = d.error
    if isinstance(e, CaptureError):
        stats["failed"] += 1
        stats["last_error"] = str(e)
        bus.drops.drop("scan.capture", e.reason, e.detail)
        event(log, logging.ERROR, f"no body model from capture {cid}: {e.detail}", reason=e.reason, capture_id=cid)
    elif isinstance(e, WorkerError):  # an exception in the worker process, its traceback with it
        stats["failed"] += 1
        stats["last_error"] = str(e)
        bus.drops.drop("scan.capture", "build_error", str(e))
        event(log, logging.ERROR, f"body model build failed: {e}\n{e.remote_traceback}", capture_id=cid)
    elif e is not None:  # a bug or an input nobody foresaw: count it, keep running
        stats["failed"] += 1
        stats["last_error"] = f"{type(e).__name__}: {e}"
        bus.drops.drop("scan.capture", "build_error", f"{type(e).__name__}: {e}")
        log.error("body model build failed", exc_info=e, extra={"fields": {"capture_id": cid}})
    else:
        model, rep = d.result
        n = pub.publish(model.to_msg(), seq=model.scan_id, stamp_ns=d.item.header["stamp_ns"], frame_id="front")
        stats["models"] += 1
        stats["last_build_s"] = round(rep.timings_s["total"], 3)
        stats["last_scan_id"] = model.scan_id
        event(log, logging.INFO, "scan.body published", scan_id=model.scan_id, capture_id=cid, bytes=n,
              **rep.as_dict())
