"""bodycast segmenter: entry point (reads config, wires the bus, loops). Work lives in sibling modules.

Subscribes sensor.depth, sensor.body_index, sensor.color, sensor.bodies (paired by seq,
pairing.py) and sensor.calibration (latched); publishes scan.view per frame and scan.capture
(latched) when a front and a back view are chosen (automatically or by ``bodycast capture``,
answered on the control socket, control.py). Frames without a view are counted in the health
report under ``drops`` -> ``scan.view`` -> reason (pipeline.py lists the reasons).
"""
from __future__ import annotations

import json
import logging

import zmq

from bodycast import log as logs
from bodycast.camera import Calibration
from bodycast.config import COMMON, Setting, add_flags, load
from bodycast.schema import Invalid
from bodycast.service import Runtime

from . import control
from .facing import FacingParams
from .pairing import TOPICS, Pairer
from .pipeline import Params, Segmenter
from .selector import SelectorParams

SETTINGS = [
    *COMMON,
    Setting("body_number", -1, "body to scan (0-5); -1 follows the tracked body with most tracked joints", int),
    Setting("mask_rule", "opencv", "mask cleaning: opencv (opening + closing) or thesis (4-empty / 3-filled neighbours)"),
    Setting("mask_kernel_px", 3, "elliptical kernel size of the opening and closing, pixels", int),
    Setting("mask_open_iters", 1, "erosions then dilations (opening) removing specks and thin bridges", int),
    Setting("mask_close_iters", 1, "dilations then erosions (closing) filling pin holes", int),
    Setting("depth_gate_m", 0.4, "keep body pixels within this of the joints' depth range, metres (0 = off)", float),
    Setting("jump_rel", 0.02, "drop triangles whose depth span exceeds this fraction of their depth", float),
    Setting("min_valid_px", 500, "fewest valid body pixels for a view", int),
    Setting("occlusion_tol_rel", 0.012, "colour z-buffer tolerance, fraction of depth", float),
    Setting("texture_scale", 1.0, "texture crop scale (1 = colour camera resolution)", float),
    Setting("jpeg_quality", 90, "texture JPEG quality", int),
    Setting("color_reduce", 2, "decode JPEG colour at 1/N size for the live views (1, 2, 4 or 8; several times "
            "faster); captured views are rebuilt at full size", int),
    Setting("face_cascade", "haarcascade_frontalface_default.xml",
            "Haar cascade for the facing cue (name in cv2.data.haarcascades or a path; empty = off)"),
    Setting("face_every", 3, "run the face detector every N frames, reusing its answer in between", int),
    Setting("still_s", 0.5, "the scanning pose must be held still this long, seconds", float),
    Setting("still_tol_m", 0.03, "largest joint movement that still counts as still, metres", float),
    Setting("stance_s", 1.0, "a stance is decided this long after it starts, seconds", float),
    Setting("auto_capture", True, "choose the front and back views automatically", bool),
    Setting("max_backlog", 3, "complete frames waiting beyond this are dropped (reason backlog), oldest first", int),
]


def add_arguments(p):
    add_flags(p, SETTINGS)


def params_from(cfg) -> Params:
    return Params(body_number=cfg.body_number, mask_rule=cfg.mask_rule, mask_kernel_px=cfg.mask_kernel_px,
                  mask_open_iters=cfg.mask_open_iters, mask_close_iters=cfg.mask_close_iters,
                  depth_gate_m=cfg.depth_gate_m, jump_rel=cfg.jump_rel, min_valid_px=cfg.min_valid_px,
                  occlusion_tol_rel=cfg.occlusion_tol_rel, texture_scale=cfg.texture_scale,
                  jpeg_quality=cfg.jpeg_quality, color_reduce=cfg.color_reduce, face_cascade=cfg.face_cascade,
                  face_every=cfg.face_every,
                  auto_capture=cfg.auto_capture,
                  selector=SelectorParams(still_s=cfg.still_s, still_tol_m=cfg.still_tol_m, stance_max_s=cfg.stance_s),
                  facing=FacingParams())


def run(args) -> int:
    cfg = load(SETTINGS, args)
    seg: Segmenter | None = None
    rt = Runtime("segmenter", cfg, status=lambda: {"segmenter": seg.summary() if seg else {}})
    log = logging.getLogger("segmenter")
    bus = rt.bus
    seg = Segmenter(params_from(cfg), on_reject=lambda reason, detail: bus.drops.drop("scan.view", reason, detail))
    pairer = Pairer(on_drop=lambda reason, detail: bus.drops.drop("sensor.*", reason, detail))
    for t in TOPICS:
        bus.subscribe(t)
    bus.subscribe("sensor.calibration")
    pub_view = bus.publisher("scan.view")
    pub_cap = bus.publisher("scan.capture")

    ctl = bus.ctx.socket(zmq.REP)
    ctl.setsockopt(zmq.LINGER, 0)
    ctl.bind(control.endpoint(bind=True))

    def publish_capture(cap: dict, frame_id: str, seq: int, stamp_ns: int) -> None:
        try:
            n = pub_cap.publish(cap, seq=seq, stamp_ns=stamp_ns, frame_id=frame_id)
        except Invalid as e:  # a bug, not bad input: say so loudly, keep running
            log.error("scan.capture failed validation: %s", e)
            return
        logs.event(log, logging.INFO, "published scan.capture", capture_id=cap["capture_id"], mode=cap["mode"],
                   front_seq=cap["front"]["seq"], back_seq=cap["back"]["seq"], bytes=n)

    last = {"frame_id": "kinect_camera", "seq": 0, "stamp_ns": 0}

    def on_control():
        try:
            raw = ctl.recv(zmq.NOBLOCK)
        except zmq.Again:
            return
        cmd = control.parse(raw)
        if cmd is None:
            reply, cap = {"ok": False, "error": "expected JSON {\"cmd\": \"front|back|reset|status\"}"}, None
        else:
            reply, cap = seg.command(cmd)
        if cap is not None:
            publish_capture(cap, last["frame_id"], last["seq"], last["stamp_ns"])
        ctl.send(json.dumps(reply, default=str).encode())
        logs.event(log, logging.INFO, f"control {cmd}", ok=reply.get("ok"))

    bus.add_handler(ctl, on_control)

    try:
        while rt.running:
            ready = []
            for m in bus.poll(100):
                if m.topic == "sensor.calibration":
                    try:
                        seg.set_calibration(Calibration.from_msg(m.fields))
                        logs.event(log, logging.INFO, "calibration received", source=m.fields["source"])
                    except (KeyError, ValueError) as e:
                        bus.drops.drop("sensor.calibration", "bad_calibration", str(e))
                    continue
                ready.extend(pairer.add_message(m))
            if len(ready) > cfg.max_backlog:
                for fs in ready[:-cfg.max_backlog]:
                    bus.drops.drop("scan.view", "backlog", f"seq {fs.seq}")
                ready = ready[-cfg.max_backlog:]
            for fs in ready:
                try:
                    out = seg.process(fs)
                except Exception as e:  # a bug on some input: count and log it, keep the service up
                    log.exception("segmenter failed on seq %s", fs.seq)
                    bus.drops.drop("scan.view", "internal_error", f"seq {fs.seq}: {type(e).__name__}: {e}")
                    continue
                last.update(frame_id=fs.frame_id, seq=fs.seq, stamp_ns=fs.stamp_ns)
                if out.scan_view is not None:
                    try:
                        pub_view.publish(out.scan_view, seq=fs.seq, stamp_ns=fs.stamp_ns, frame_id=fs.frame_id)
                    except Invalid as e:
                        bus.drops.drop("scan.view", "invalid_view", str(e))
                if out.stance is not None:
                    logs.event(log, logging.INFO, "stance", facing=out.stance.facing, score=round(out.stance.score, 3),
                               seq=out.stance.best.seq, frames=out.stance.frames)
                if out.capture is not None:
                    publish_capture(out.capture, fs.frame_id, fs.seq, fs.stamp_ns)
    finally:
        rt.close()
    return 0
