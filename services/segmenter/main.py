"""bodycast segmenter: entry point (reads config, wires the bus, loops). Work lives in sibling modules.

Subscribes sensor.depth, sensor.body_index, sensor.color, sensor.bodies (paired by seq,
pairing.py) and sensor.calibration (latched); publishes scan.view per frame and scan.capture
(latched) when a front and a back view are chosen (automatically or by ``bodycast capture``,
answered on the control socket, control.py; outputs.py publishes). It meshes only while
something needs a view (activity.py: a capture pending, or a scan.view consumer; a tap only
watches) and idles otherwise; health says which and why (``state``, ``state_why``). Frames
without a view are counted in the health report under ``drops`` -> ``scan.view`` -> reason (pipeline.py lists them).
"""
from __future__ import annotations

import logging
import time

from bodycast.config import COMMON, Setting, add_flags, fill, load, scoped, settings_from
from bodycast.service import Runtime

from . import control
from .activity import IDLE, Activity
from .facing import FacingParams
from .outputs import Outputs
from .pairing import TOPICS, Pairer
from .pipeline import Params, Segmenter
from .selector import SelectorParams

SETTINGS = [
    *COMMON,
    *scoped("segmenter", [
        *settings_from(Params, {
            "body_number": "body to scan (0-5); -1 follows the tracked body with most tracked joints",
            "mask_rule": "mask cleaning: opencv (opening + closing) or thesis (4-empty / 3-filled neighbours)",
            "mask_kernel_px": "elliptical kernel size of the opening and closing, pixels",
            "mask_open_iters": "erosions then dilations (opening) removing specks and thin bridges",
            "mask_close_iters": "dilations then erosions (closing) filling pin holes",
            "depth_gate_m": "keep body pixels within this of the joints' depth range, metres (0 = off)",
            "jump_rel": "drop triangles whose depth span exceeds this fraction of their depth",
            "min_valid_px": "fewest valid body pixels for a view",
            "occlusion_tol_rel": "colour z-buffer tolerance, fraction of depth",
            "texture_scale": "texture crop scale (1 = colour camera resolution)",
            "jpeg_quality": "texture JPEG quality",
            "color_reduce": "decode JPEG colour at 1/N size for the live views (several times faster); "
                            "captured views are rebuilt at full size",
            "face_cascade": "Haar cascade for the facing cue (name in cv2.data.haarcascades or a path; empty = off)",
            "face_every": "run the face detector every N frames, reusing its answer in between",
            "auto_capture": "choose the front and back views automatically",
        }, choices={"mask_rule": ("opencv", "thesis"), "color_reduce": (1, 2, 4, 8)}),
        *settings_from(SelectorParams, {
            "still_s": "the scanning pose must be held still this long, seconds",
            "still_tol_m": "largest joint movement that still counts as still, metres",
            "stance_max_s": "a stance is decided this long after it starts, seconds",
        }),
        Setting("max_backlog", 3, "complete frames waiting beyond this are dropped (reason backlog), oldest first", int),
    ]),
]


def add_arguments(p):
    add_flags(p, SETTINGS)


def params_from(cfg) -> Params:
    """The pipeline's knobs from the resolved settings (their defaults live in the dataclasses)."""
    return fill(Params, cfg, selector=fill(SelectorParams, cfg), facing=FacingParams())


def run(args) -> int:
    cfg = load(SETTINGS, args)
    seg: Segmenter | None = None
    activity = Activity()
    rt = Runtime("segmenter", cfg, status=lambda: {"segmenter": seg.summary() if seg else {},
                                                   **activity.status(time.monotonic())})
    log = logging.getLogger("segmenter")
    bus = rt.bus
    seg = Segmenter(params_from(cfg), on_reject=lambda reason, detail: bus.drops.drop("scan.view", reason, detail))
    pairer = Pairer(on_drop=lambda reason, detail: bus.drops.drop("sensor.*", reason, detail))
    for t in TOPICS:
        bus.subscribe(t)
    bus.subscribe("sensor.calibration")
    out = Outputs(bus, log)
    ctl = control.Server(bus.ctx, seg, out.capture, lambda: activity.state == IDLE, log, net=bus.net)
    bus.add_handler(ctl.sock, ctl.on_request)
    activity.update(seg, False, 0, time.monotonic())  # health has a state from the first answer on
    try:
        while rt.running:
            ready = []
            for m in bus.poll(100):
                if m.topic == "sensor.calibration":
                    out.calibration(seg, m)
                else:
                    ready.extend(pairer.add_message(m))
            if not activity.update(seg, ctl.waiting is not None, out.view.consumers, time.monotonic(),
                                   out.view.watchers):
                activity.skip(len(ready))  # nobody needs a view: pair (cheap), build nothing
                ready = []
            if len(ready) > cfg.max_backlog:
                for fs in ready[:-cfg.max_backlog]:
                    bus.drops.drop("scan.view", "backlog", f"seq {fs.seq}")
                ready = ready[-cfg.max_backlog:]
            fresh = False
            for fs in ready:
                fresh = out.frame(seg, fs) or fresh
            ctl.after_frames(fresh, time.monotonic())
    finally:
        rt.close()
    return 0
