"""bodycast pose: a Kinect-v2-style skeleton from any RGB-D camera's colour and depth.

Subscribes sensor.color, sensor.depth (paired by seq, pairing.py) and sensor.calibration
(latched); publishes sensor.bodies (and sensor.body_index, unless ``--no-body-index``) with the
depth frame's seq and stamp, in the existing schemas, so the services downstream work unchanged.
It stands in for the sensor's own body tracking on the same topics and ports (the registry's
``stand_in`` on those topics): run the sensor without bodies (a camera source, or
``--source synthetic --no-bodies``). Needs the device-and-pose environment (.venv-device,
mediapipe); the ``bodycast`` command switches to it by itself.

Per frame (body.py): landmarks (landmarks.py) -> lifted with depth (lift.py) -> inside the body,
occlusions fixed by bone length (kinect_map.py, limbs.py) -> 25 Kinect joints, states -> One
Euro filter (one_euro.py) -> orientations (orient.py); body_index from depth around the skeleton
(segment.py). When it falls behind, the newest frame wins (older ones are counted, not queued).
"""
from __future__ import annotations

import collections
import logging
import time

import numpy as np
import zmq

from bodycast import log as logs
from bodycast.camera import Calibration
from bodycast.config import COMMON, Setting, add_flags, fill, load, scoped, settings_from

from .body import TrackerSettings

SETTINGS = [
    *COMMON,
    *scoped("pose", [
        Setting("width_px", 480, "colour is scaled to this width before landmark detection (0 = full size; "
                "the model itself sees 256x256)", int),
        Setting("min_confidence", 0.5, "the landmark model's detection / tracking confidence, 0-1", float),
        Setting("threads", 1, "CPU threads of the landmark model (2: faster while another core is free, "
                "stalls of up to a second while it is busy)", int),
        *settings_from(TrackerSettings, {
            "min_visibility": "landmarks the model sees with less confidence than this are inferred",
            "min_cutoff_hz": "One Euro filter: cut-off frequency while still, Hz (lower = less jitter, more lag)",
            "beta": "One Euro filter: cut-off rise per metre per second of joint speed",
            "lost_s": "a person lost for this long gets a new tracking id, seconds",
            "jump_m": "a SpineBase jump larger than this between two frames is another person (new id), metres",
            "patch_px": "radius of the depth patch read around each landmark, depth pixels",
        }),
        Setting("body_index", True, "publish sensor.body_index (depth-only segmentation around the skeleton); "
                "off when the sensor publishes its own", bool),
    ]),
]

_BOUND_HINT = ("is already published on this host (the sensor tracks bodies itself: run it with --no-bodies, "
               "or another pose service runs)")


def add_arguments(p):
    add_flags(p, SETTINGS)


def _publisher(bus, topic):
    try:
        return bus.publisher(topic)
    except zmq.ZMQError as e:
        if e.errno == zmq.EADDRINUSE:
            raise SystemExit(f"bodycast pose: {topic} {_BOUND_HINT}") from None
        raise


def run(args) -> int:
    cfg = load(SETTINGS, args)
    from bodycast.service import Runtime

    from .body import PoseTracker
    from .landmarks import Detector
    from .pairing import ColorDepth
    from .recording import color_of
    from .segment import Segmenter

    state = {"frames": 0, "bodies": 0, "no_body": 0, "ms_per_frame_median": None, "detect_ms_median": None}
    times, det_times = collections.deque(maxlen=300), collections.deque(maxlen=300)
    tracker: PoseTracker | None = None
    rt = Runtime("pose", cfg, status=lambda: {**state, "rejected": dict(tracker.rejected) if tracker else {}})
    log = logging.getLogger("pose")
    try:
        bus = rt.bus
        pub_bodies = _publisher(bus, "sensor.bodies")
        pub_index = _publisher(bus, "sensor.body_index") if cfg.body_index else None
        for t in ("sensor.color", "sensor.depth"):  # newest wins: a backlog would only add latency
            bus.subscribe(t, latest_only=True)
        bus.subscribe("sensor.calibration")
        detector = Detector(cfg.width_px, cfg.min_confidence, cfg.threads)
        settings = fill(TrackerSettings, cfg)
        pairs = ColorDepth()
        cal: Calibration | None = None
        seg: Segmenter | None = None
        while rt.running:
            newest = None
            for m in bus.poll(50):
                if m.topic == "sensor.calibration":
                    cal = Calibration.from_msg(m.fields)
                    tracker, seg = PoseTracker(cal, settings), Segmenter(cal.depth)
                    logs.event(log, logging.INFO, "pose: calibration", source=cal.source)
                elif m.topic in ("sensor.color", "sensor.depth"):
                    newest = pairs.put(m.topic, m.header, m.fields) or newest
            state["dropped_behind"] = pairs.dropped
            if newest is None or tracker is None:
                continue
            t0 = time.perf_counter()
            img = color_of(newest.color, cfg.width_px)
            depth = newest.depth["depth_mm"]
            if img is None:
                bus.drops.drop("sensor.color", "undecodable", f"seq {newest.seq}")
                continue
            lm = detector.detect(img, (int(newest.color["width_px"]), int(newest.color["height_px"])))
            body = tracker.update(newest.stamp_ns, lm, depth)
            pub_bodies.publish({"bodies": [body] if body else []}, newest.seq, newest.stamp_ns, newest.frame_id)
            if pub_index is not None:
                mask = (seg.mask(depth, body["position_m"], body["tracking_state"]) if body
                        else np.full(depth.shape, 255, np.uint8))
                pub_index.publish({"width_px": int(mask.shape[1]), "height_px": int(mask.shape[0]), "body_index": mask},
                                  newest.seq, newest.stamp_ns, newest.frame_id)
            state["frames"] += 1
            state["bodies" if body else "no_body"] += 1
            times.append(time.perf_counter() - t0)
            if lm is not None:
                det_times.append(lm.seconds)
            state["ms_per_frame_median"] = round(1000 * float(np.median(times)), 2)
            state["detect_ms_median"] = round(1000 * float(np.median(det_times)), 2) if det_times else None
        return 0
    finally:
        rt.close()
