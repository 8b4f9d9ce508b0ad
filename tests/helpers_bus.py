"""Test helpers: realistic field maps for every message schema, port offsets, CLI subprocesses.

Realistic means the sizes and dtypes real services send: 25-joint bodies, 512x424 depth,
small meshes with out-of-band arrays, calibration with inline arrays.
"""
from __future__ import annotations

import os
import random
import subprocess
import time
from pathlib import Path

import numpy as np

from bodycast import codec, registry

ROOT = Path(__file__).resolve().parent.parent
BODYCAST = str(ROOT / ".venv" / "bin" / "bodycast")


def port_offset() -> int:
    """A random port offset in 1000..23950 for one test module (topic ports are 5601..5709). Every
    port stays below the ephemeral range (32768+; the relay test adds up to 1950), where the OS may
    have handed the port to another connection's local end and a bind fails "Address in use"."""
    return random.Random(os.getpid() * 7919 + time.time_ns()).randrange(1000, 24000, 150)


def body(rng: np.random.Generator, number: int = 0) -> dict:
    """One tracked Kinect v2 body: (25, 3) float32 metres camera space, (25, 4) xyzw quaternions."""
    q = rng.normal(size=(25, 4)).astype(np.float32)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    pos = (rng.normal(scale=0.3, size=(25, 3)) + [0, 0, 2.5]).astype(np.float32)
    return {"tracking_id": int(rng.integers(1, 1 << 40)), "body_number": number, "position_m": pos,
            "orientation_xyzw": q, "tracking_state": rng.integers(0, 3, 25).astype(np.uint8),
            "has_orientation": True}


def mesh(rng: np.random.Generator, n: int = 800) -> dict:
    """A small triangle soup: (n, 3) float32 vertices (metres), (n//3*?, 3) int32 faces, uv, normals."""
    v = rng.normal(size=(n, 3)).astype(np.float32)
    f = rng.integers(0, n, (2 * n, 3)).astype(np.int32)
    nrm = v / np.linalg.norm(v, axis=1, keepdims=True)
    return {"vertices_m": v, "faces": f, "normals": nrm.astype(np.float32),
            "uv": rng.random((n, 2), dtype=np.float32), "texture_jpeg": b"\xff\xd8" + rng.bytes(3000),
            "boundary": rng.integers(0, 2, n).astype(np.uint8)}


def view(rng: np.random.Generator) -> dict:
    return {"seq": 7, "stamp_ns": time.time_ns(), "mesh": mesh(rng), "body": body(rng), "facing": "towards",
            "valid_px": 41000, "holes": 3, "motion_m": 0.004, "sharpness": 12.5}


def _intr(w, h, f):
    return {"width_px": w, "height_px": h, "fx_px": f, "fy_px": f, "cx_px": w / 2, "cy_px": h / 2,
            "distortion": np.array([0.09, -0.27, 0.0, 0.0, 0.09])}


def sample(schema: str, rng: np.random.Generator | None = None) -> dict:
    """Valid fields for ``schema`` (any message schema in schemas/)."""
    rng = rng or np.random.default_rng(0)
    if schema == "bodies":
        return {"bodies": [body(rng, 0), body(rng, 3)]}
    if schema == "depth_image":
        return {"width_px": 512, "height_px": 424, "depth_mm": rng.integers(0, 8000, (424, 512)).astype(np.uint16)}
    if schema == "body_index_image":
        return {"width_px": 512, "height_px": 424, "body_index": rng.integers(0, 256, (424, 512)).astype(np.uint8)}
    if schema == "color_image":
        return {"width_px": 320, "height_px": 180, "encoding": "bgr8",
                "bgr8": rng.integers(0, 256, (180, 320, 3)).astype(np.uint8)}
    if schema == "calibration":
        return {"source": "synthetic", "axes": "kinect: +X sensor left, +Y up, +Z forward, metres",
                "depth": _intr(512, 424, 365.0), "color": _intr(1920, 1080, 1081.4),
                "depth_to_color_rotation": np.eye(3), "depth_to_color_translation_m": np.array([-0.052, 0.0, 0.0])}
    if schema == "truth":
        m = mesh(rng, 500)
        return {"vertices_m": m["vertices_m"], "faces": m["faces"], "phase": "walk", "facing": "side"}
    if schema == "scan_view":
        return {"view": view(rng), "scan_pose": True}
    if schema == "scan_capture":
        return {"capture_id": 1, "mode": "auto", "front": view(rng), "back": view(rng)}
    if schema == "body_model":
        m = mesh(rng, 600)
        return {"scan_id": 2, "method": "skin", "mesh": m, "joints_m": rng.random((25, 3), dtype=np.float32),
                "bind_rotation_xyzw": np.tile(np.array([0, 0, 0, 1], np.float32), (25, 1)),
                "parents": np.arange(-1, 24, dtype=np.int8),
                "skin_joints": rng.integers(0, 25, (600, 4)).astype(np.uint8),
                "skin_weights": np.full((600, 4), 0.25, np.float32), "build_s": 2.5}
    if schema == "net_scan":
        return {"scan_id": 2, "codec": "draco+jpeg", "payload": rng.bytes(20000), "raw_bytes": 200000}
    if schema == "net_skeleton":
        return {"payload": rng.bytes(70)}
    raise KeyError(schema)


def encoded(topic: str, seq: int = 0, rng=None, stamp_ns: int | None = None) -> list:
    """codec frames ``[body, *buffers]`` of a valid message for ``topic``."""
    t = registry.load().topic(topic)
    hdr = codec.make_header(t.schema, seq, time.time_ns() if stamp_ns is None else stamp_ns, "kinect_camera")
    return codec.encode(hdr, sample(t.schema, rng))


def env(offset: int) -> dict:
    e = dict(os.environ, BODYCAST_PORT_OFFSET=str(offset), BODYCAST_LOG_LEVEL="warning", PYTHONUNBUFFERED="1")
    return e


def start(args: list[str], offset: int, **kw) -> subprocess.Popen:
    """Start ``bodycast ARGS`` in the background with the module's port offset."""
    return subprocess.Popen([BODYCAST, *args], env=env(offset), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, **kw)


def run(args: list[str], offset: int, timeout: float = 30) -> subprocess.CompletedProcess:
    return subprocess.run([BODYCAST, *args], env=env(offset), capture_output=True, text=True, timeout=timeout)


def wait_subscribers(bus, pub, n: int = 1, timeout_s: float = 10.0) -> None:
    """Service the bus until ``pub`` has ``n`` subscribers (PUB/SUB drops what is sent before)."""
    end = time.monotonic() + timeout_s
    while pub.subscribers < n:
        if time.monotonic() > end:
            raise TimeoutError(f"{pub.name}: {pub.subscribers} subscribers after {timeout_s} s")
        bus.poll(20)


def sleep_until(t_mono: float, bus=None) -> None:
    """Precise wait (coarse sleep / bus poll, then spin the last millisecond)."""
    while (left := t_mono - time.monotonic()) > 0.002:
        if bus is not None:
            bus.poll((left - 0.0015) * 1000)
        else:
            time.sleep(left - 0.0015)
    while time.monotonic() < t_mono:
        pass



def wait_healthy(service: str, offset: int, timeout_s: float = 15.0) -> dict:
    """Wait until ``service`` (a subprocess at ``offset``) answers its health endpoint: it is up."""
    import json

    import zmq
    port = int(registry.load().services[service]["health_port"]) + offset
    ctx = zmq.Context.instance()
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        s = ctx.socket(zmq.REQ)
        s.setsockopt(zmq.LINGER, 0)
        s.connect(f"tcp://127.0.0.1:{port}")
        s.send(b"health")
        ok = s.poll(300)
        reply = json.loads(s.recv()) if ok else None
        s.close()
        if reply:
            return reply
    raise TimeoutError(f"{service} not healthy after {timeout_s} s")


def publisher(bus, topic: str, endpoint: str, timeout_s: float = 10.0):
    """``bus.publisher(topic, endpoint=endpoint)``, trying again while the port is still held: a
    socket closed a moment ago (the previous test's) frees its port in libzmq's I/O thread, soon
    but not at once."""
    import zmq
    end = time.monotonic() + timeout_s
    while True:
        try:
            return bus.publisher(topic, endpoint=endpoint)
        except zmq.ZMQError as e:
            if e.errno != zmq.EADDRINUSE or time.monotonic() > end:
                raise
            time.sleep(0.05)
