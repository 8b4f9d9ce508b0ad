"""bodycast sensor: publish Kinect-v2-style streams from a synthetic person, skeleton files or
Azure Kinect recordings.

    bodycast sensor [--source synthetic|skeleton-file|k4a-recording] [--input FILE] [--loop]
                    [--record FILE.mcap] [--truth] [--session default|quick|back_first] ...

Live: publishes ``sensor.calibration`` once (latched) and, per frame, every topic the frame has
(sensor.color, sensor.depth, sensor.body_index, sensor.bodies, sensor.truth), all with the same
seq and stamp_ns, paced by the frames' timing at real time (stamps re-based on the wall clock).
``--record FILE.mcap`` renders the source as fast as it can into an MCAP file instead (progress
on stderr); a file already made from the same settings is kept (``FILE.mcap.settings.json``).
``bodycast replay FILE.mcap`` then plays it at 30 fps.
"""
from __future__ import annotations

import gc
import logging
import os
import sys
import time

from bodycast import log as logs
from bodycast.config import COMMON, Setting, add_flags, load

DESCRIPTION = __doc__
SOURCES = ("synthetic", "skeleton-file", "k4a-recording")

SETTINGS = [
    *COMMON,
    Setting("source", "synthetic", "where frames come from: synthetic, skeleton-file or k4a-recording"),
    Setting("input", "", "input file for skeleton-file (.skeleton, kinectron .json, LabanotationSuite .csv) and k4a-recording (.mkv)"),
    Setting("record", "", "render into this MCAP file as fast as possible instead of publishing (cached by settings)"),
    Setting("loop", False, "start over at the end of the source (live publishing)", bool),
    Setting("color_jpeg", False, "publish sensor.color as JPEG instead of raw bgr8", bool),
    Setting("jpeg_quality", 90, "JPEG quality of sensor.color when color_jpeg is on", int),
    Setting("session", "default", "synthetic script: default (30 s), quick (4 s front/turn/back) or back_first"),
    Setting("fps", 30.0, "synthetic frame rate", float),
    Setting("seed", 0, "synthetic noise seed", int),
    Setting("imperfections", True, "synthetic sensor imperfections on (each one below can be switched off)", bool),
    Setting("depth_noise", True, "synthetic depth noise growing with distance, mm quantization", bool),
    Setting("flying_pixels", True, "synthetic flying pixels on silhouette edges", bool),
    Setting("joint_jitter", True, "synthetic joint position jitter (3 mm)", bool),
    Setting("inferred_joints", True, "synthetic: occluded joints reported as inferred (state 1)", bool),
    Setting("truth", False, "synthetic: publish ground truth (posed mesh) on sensor.truth", bool),
    Setting("person", "", "synthetic person: a skinned glTF 2.0 file (.glb/.gltf); empty = the MakeHuman body"),
    Setting("joint_map", "", "JSON file mapping Kinect joint names to the glTF person's node names"),
    Setting("gait", "bvh", "synthetic walking legs: bvh (CMU walk retargeted) or procedural"),
    Setting("distance", 2.1, "synthetic: metres from the camera to the person", float),
    Setting("color", True, "synthetic: render sensor.color (off = depth, body index and skeleton only)", bool),
    Setting("cache", True, "synthetic live: keep the rendered frames in a cache recording and replay it (exact 30 Hz after the first pass)", bool),
    Setting("cache_dir", "", "folder of the synthetic frame cache (empty = ~/.cache/bodycast/sensor)"),
]


def add_arguments(p):
    add_flags(p, SETTINGS)


def _imperfections(cfg) -> dict:
    on = cfg.imperfections
    return {"depth_noise": on and cfg.depth_noise, "flying_pixels": on and cfg.flying_pixels,
            "joint_jitter": on and cfg.joint_jitter, "inferred_joints": on and cfg.inferred_joints}


def content_settings(cfg) -> dict:
    """The settings that change what a recording holds (its cache key)."""
    d = {"source": cfg.source, "input": cfg.input, "color_jpeg": cfg.color_jpeg}
    if cfg.color_jpeg:
        d["jpeg_quality"] = cfg.jpeg_quality
    if cfg.source == "synthetic":
        d["code"] = _synthetic_code_hash()
        d.update(session=cfg.session, fps=cfg.fps, seed=cfg.seed, truth=cfg.truth, person=cfg.person,
                 joint_map=cfg.joint_map, gait=cfg.gait, distance=cfg.distance, color=cfg.color,
                 imperfections=_imperfections(cfg))
    return d


def _synthetic_code_hash() -> str:
    """Hash of the code and calibration that shape synthetic frames: a change rebuilds caches."""
    import hashlib
    from pathlib import Path
    here = Path(__file__).resolve().parent
    root = here.parent.parent
    files = sorted((here / "synthetic").glob("*.py")) + sorted((here / "synthetic").glob("*.json"))
    files += [root / "bodycast" / "makehuman.py", root / "bodycast" / "camera.py", root / "bodycast" / "skinning.py",
              here / "publish.py"]
    h = hashlib.sha256()
    for f in files:
        if f.exists():
            h.update(f.name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def make_source(cfg, start_ns: int = 0):
    """The configured Source (imports only the one asked for). Raises ValueError / SourceError."""
    if cfg.source == "synthetic":
        from .synthetic import SyntheticSource
        return SyntheticSource(session=cfg.session, imperfections=_imperfections(cfg), truth=cfg.truth, fps=cfg.fps,
                               seed=cfg.seed, person=cfg.person or None, joint_map=cfg.joint_map or None,
                               distance_m=cfg.distance, start_ns=start_ns, gait=cfg.gait, color=cfg.color)
    if cfg.source in ("skeleton-file", "k4a-recording"):
        if not cfg.input:
            raise ValueError(f"--source {cfg.source} needs --input FILE")
        if cfg.source == "skeleton-file":
            from .skeleton_file import SkeletonFileSource
            return SkeletonFileSource(cfg.input)
        from .k4a import K4aSource
        return K4aSource(cfg.input)
    raise ValueError(f"unknown source {cfg.source!r} (choose from {', '.join(SOURCES)})")


def _source_errors():
    try:
        from .errors import SourceError
        return (SourceError, ValueError, FileNotFoundError)
    except ImportError:  # pragma: no cover
        return (ValueError, FileNotFoundError)


def run(args) -> int:
    cfg = load(SETTINGS, args)
    from bodycast.service import Runtime
    errors = _source_errors()
    if cfg.record:
        from .publish import cached, settings_hash
        if cached(cfg.record, settings_hash(content_settings(cfg))):
            print(f"sensor: {cfg.record} is up to date (made from the same settings): kept", file=sys.stderr)
            return 0
    try:
        source = make_source(cfg, start_ns=time.time_ns())
    except errors as e:
        print(f"bodycast sensor: {e}", file=sys.stderr)
        return 2
    rt = Runtime("sensor", cfg, status=lambda: dict(state))
    state = {"source": cfg.source, "frames": 0, "late_frames": 0, "passes": 0}
    try:
        if cfg.record:
            from .publish import record
            res = record(source, cfg.record, content_settings(cfg), cfg.color_jpeg, cfg.jpeg_quality,
                         running=lambda: rt.running)
            if res["cached"]:
                print(f"sensor: {cfg.record} is up to date ({res['frames']} frames, same settings): kept",
                      file=sys.stderr)
            return 130 if res.get("interrupted") else 0
        return publish_live(rt, source, cfg, state)
    except errors as e:
        print(f"bodycast sensor: {e}", file=sys.stderr)
        return 2
    finally:
        rt.close()


def cache_path(cfg) -> str | None:
    """Where the synthetic source keeps its rendered frames (None: no cache)."""
    if cfg.source != "synthetic" or not cfg.cache:
        return None
    from .publish import settings_hash
    base = cfg.cache_dir or os.path.join(os.path.expanduser("~"), ".cache", "bodycast", "sensor")
    return os.path.join(base, f"synthetic-{settings_hash(content_settings(cfg))}.mcap")


class Pacer:
    """Frame times (seconds from the pass start) -> real-time waits that service the bus. When
    the source falls more than 0.1 s behind, the clock moves (no bursts to catch up)."""

    def __init__(self, rt, state: dict):
        self.rt, self.state = rt, state
        self.mono0 = time.monotonic()
        self.wall0 = time.time_ns()
        self.offset_s = 0.0

    def stamp(self, rel_s: float) -> tuple[int, int]:
        """(wall-clock stamp ns, monotonic ns) of the instant rel_s is due, without waiting: a
        frame's messages are encoded before that instant and sent right at it."""
        return self.wall0 + int((self.offset_s + rel_s) * 1e9), int((self.mono0 + self.offset_s + rel_s) * 1e9)

    def wait(self, rel_s: float, coarse: bool = False) -> int:
        """Wait until rel_s is due; returns the wall-clock stamp (ns) of that instant. ``coarse``:
        up to a millisecond late, without polling busily through the last millisecond."""
        due = self.mono0 + self.offset_s + rel_s
        while self.rt.running:
            left = due - time.monotonic()
            if left <= 0:
                break
            self.rt.bus.poll(min(left, 0.05) * 1000 + (1 if coarse else 0))
        lag = time.monotonic() - due
        if lag > 0.1:
            self.state["late_frames"] += 1
            self.offset_s += lag
        return self.wall0 + int((self.offset_s + rel_s) * 1e9)

    def next_pass(self, last_rel_s: float, period_s: float) -> None:
        self.offset_s += last_rel_s + period_s


def publish_live(rt, source, cfg, state: dict, settle_s: float = 0.3) -> int:
    """Publish frames paced by their stamps at real time; returns the exit code.

    The synthetic source renders on the first pass (as fast as it can, up to real time) while
    writing its frames into a cache recording; later passes and later runs with the same
    settings replay that cache at the exact frame rate."""
    from bodycast import codec

    from .publish import FRAME_ID, RecordingWriter, cached, cached_frames, frame_messages, prefetch, settings_hash

    pubs = {}

    def pub(topic):
        if topic not in pubs:
            pubs[topic] = rt.bus.publisher(topic)
        return pubs[topic]

    # bind every topic this source will publish up front, so subscribers can connect during settle
    for t in ("sensor.calibration", "sensor.depth", "sensor.body_index", "sensor.bodies"):
        pub(t)
    if getattr(source, "color", True) is not False or source.name != "synthetic":
        pub("sensor.color")
    if getattr(source, "truth", False):
        pub("sensor.truth")
    if source.calibration is not None:
        pub("sensor.calibration").publish(source.calibration.to_msg(), 0, time.time_ns(), FRAME_ID)
    end = time.monotonic() + settle_s  # let subscribers connect
    while time.monotonic() < end and rt.running:
        rt.bus.poll(20)
    cpath = cache_path(cfg)
    chash = settings_hash(content_settings(cfg)) if cpath else None
    period = 1.0 / cfg.fps if source.name == "synthetic" and cfg.fps > 0 else 1 / 30
    pacer = Pacer(rt, state)
    seq = 0
    gc.freeze()  # start-up objects out of the collector's way (shorter GC pauses between frames)

    def encode(msgs, rel_s):
        """[(topic, fields, frame_id)] -> (stamp_ns, [(topic, parts)]): the frame's messages
        encoded and validated BEFORE the instant rel_s is due (stamp_ns = that instant), so that
        they leave right at it. sensor.bodies goes first (small, latency-critical)."""
        stamp, mono_ns = pacer.stamp(rel_s)
        out = []
        for topic, fields, fid in sorted(msgs, key=lambda m: m[0] != "sensor.bodies"):
            p = pub(topic)
            try:
                out.append((topic, codec.encode(codec.make_header(p.topic.schema, seq, stamp, fid, mono_ns), fields)))
            except Exception as e:  # a bad frame from a source: count and log, keep going
                rt.bus.drops.drop(topic, "invalid_frame", str(e)[:200])
                logs.event(rt.log, logging.WARNING, "sensor: frame not published", topic=topic, error=str(e))
        return stamp, out

    enc_s = [0.005]  # running mean of the encoding time

    def send_at(msgs, rel_s):
        """Wait until shortly before rel_s is due (not right after the previous frame, while the
        services downstream are busy with it), encode the frame's messages, wait until rel_s is
        due, send them."""
        pacer.wait(rel_s - min(0.5 * period, 0.002 + 2 * enc_s[0]), coarse=True)
        t0 = time.perf_counter()
        stamp, out = encode(msgs, rel_s)
        enc_s[0] += 0.2 * (time.perf_counter() - t0 - enc_s[0])
        if pacer.wait(rel_s) != stamp:  # the source fell behind and the clock moved: re-stamp
            stamp, out = encode(msgs, rel_s)
        for topic, parts in out:
            pub(topic).send_parts(parts)

    while rt.running:
        first, last_rel = None, 0.0
        if cpath and cached(cpath, chash):
            state["from_cache"] = True
            for stamp0, group in cached_frames(cpath):
                if not rt.running:
                    break
                first = stamp0 if first is None else first
                last_rel = (stamp0 - first) / 1e9
                send_at([(topic, m.fields, m.header["frame_id"]) for topic, m in group], last_rel)
                seq += 1
                state["frames"] = seq
        else:
            writer = None
            if cpath:
                try:
                    writer = RecordingWriter(cpath, content_settings(cfg), source.calibration)
                except OSError as e:
                    logs.event(rt.log, logging.WARNING, "sensor: no frame cache", error=str(e))
            complete = True
            try:
                for f in prefetch(source.frames()):
                    if not rt.running:
                        complete = False
                        break
                    first = f.stamp_ns if first is None else first
                    last_rel = (f.stamp_ns - first) / 1e9
                    msgs = frame_messages(f, cfg.color_jpeg, cfg.jpeg_quality)
                    send_at(msgs, last_rel)
                    if writer is not None:
                        enc = [(t, codec.encode(codec.make_header(_schema(t), f.seq, f.stamp_ns, fid), fl, validate=False))
                               for t, fl, fid in msgs]
                        writer.write(f, encoded=enc)
                    rt.bus.poll(0)
                    seq += 1
                    state["frames"] = seq
            except BaseException:
                if writer is not None:
                    writer.abort()
                raise
            if writer is not None:
                writer.finish() if complete else writer.abort()
        state["passes"] += 1
        if not cfg.loop:
            break
        pacer.next_pass(last_rel, period)
    # let the last messages leave and late subscribers fetch the latched calibration
    end = time.monotonic() + 0.2
    while time.monotonic() < end:
        rt.bus.poll(20)
    return 0


def _schema(topic: str) -> str:
    from bodycast import registry
    return registry.load().topic(topic).schema
