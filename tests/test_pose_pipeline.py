"""The whole pipeline with the skeleton from the pose service, as processes on loopback: the
synthetic sensor without its own skeleton (``--no-bodies``: colour and depth only), ``bodycast
pose`` publishing sensor.bodies and sensor.body_index in its place, segmenter, rigger and
streamer; a receiver (real subscriber sockets, as the viewer connects) gets the scan (net.scan)
and skeleton frames whose pose changes over time. Needs .venv-device (the pose command switches
there) and the demo person; checks behaviour, not speed."""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

import helpers_bus as h
import helpers_streamer as hs
from bodycast import scancodec, service, skelcodec
from bodycast.bus import Bus, receiver_hook

ROOT = Path(__file__).resolve().parent.parent
DEVICE_PY = ROOT / ".venv-device" / "bin" / "python"
pytestmark = pytest.mark.skipif(not DEVICE_PY.exists(), reason=f"{DEVICE_PY} missing (bodycast pose needs mediapipe there): "
                                                                "run scripts/setup.sh")
SENDER = ["streamer", "rigger", "segmenter", "pose"]  # receivers of each topic before its publisher
SCAN_TIMEOUT_S = 180  # first pass rendered live, the model locks on, two stances held, the model built


def _tail(log: Path) -> str:
    return log.read_text(errors="replace")[-1500:] if log.exists() else ""


@pytest.mark.slow
def test_a_scan_and_animated_skeleton_frames_from_colour_and_depth_alone(tmp_path, monkeypatch):
    from bodycast import makehuman
    makehuman.default_folder()  # the synthetic person: skipped (conftest) where set-up has not fetched it
    offset = h.port_offset()
    monkeypatch.setenv("BODYCAST_PORT_OFFSET", str(offset))  # this process's receiver and health checks
    monkeypatch.setenv("BODYCAST_SENSOR_CACHE_DIR", str(tmp_path / "sensor-cache"))  # inherited by the sensor
    env = {"BODYCAST_LOG_LEVEL": "warning"}
    procs: dict = {}
    rx = Bus("viewer", hook=receiver_hook())
    scans, frames, health, dead = [], [], {}, []
    dec = skelcodec.Decoder()
    try:
        for name in SENDER:
            procs[name] = hs.spawn_service(["bodycast.cli", name], env, tmp_path / f"{name}.err")
        for name in SENDER:
            hs.wait_healthy(name, procs[name], tmp_path / f"{name}.err", timeout_s=60)
        rx.subscribe("net.scan")
        rx.subscribe("net.skeleton")
        procs["sensor"] = hs.spawn_service(["bodycast.cli", "sensor", "--source", "synthetic", "--no-bodies", "--session",
                                            "default", "--color-jpeg", "--loop"], env, tmp_path / "sensor.err")
        end = time.monotonic() + SCAN_TIMEOUT_S
        after_scan = 0
        while time.monotonic() < end and not (scans and after_scan >= 60) and not dead:
            for m in rx.poll(50):
                if m.topic == "net.scan":
                    scans.append(m)
                elif m.topic == "net.skeleton":
                    d = dec.decode(m["payload"])
                    if d is not None and not d.get("gone"):
                        frames.append(d)
                        after_scan += bool(scans)
            dead = [n for n, p in procs.items() if p.poll() is not None]
        # a service busy with a frame on a loaded machine may take seconds to answer
        health = {n: service.health_check(n, timeout_s=5) or {} for n in ("sensor", "pose", "segmenter", "rigger")}
    finally:
        rx.close()
        for p in procs.values():
            hs.stop(p)
    why = f"exit codes { {n: p.returncode for n, p in procs.items()} }\nhealth {health}\nstderr tails " + str({n: _tail(tmp_path / f"{n}.err") for n in procs})
    assert not dead, f"{dead} exited\n{why}"
    # the sensor sent no skeleton: every body downstream is the pose service's
    assert health["sensor"].get("source") == "synthetic" and "sensor.bodies" not in health["sensor"]["published"], why
    assert health["pose"].get("published", {}).get("sensor.bodies", {}).get("sent", 0) > 30, why
    assert scans, f"no net.scan within {SCAN_TIMEOUT_S} s; {len(frames)} skeleton frames\n{why}"
    model = scancodec.decode(scans[-1]["codec"], scans[-1]["payload"], scans[-1]["scan_id"])
    assert len(model.vertices_m) > 5000 and len(model.faces) > 5000, why
    assert len(frames) >= 60, f"{len(frames)} skeleton frames\n{why}"
    # animated: poses that change over time (the person turns), not one frame repeated
    pos = np.stack([f["position_m"] for f in frames])  # (F, 25, 3)
    assert np.isfinite(pos).all()
    travel = np.linalg.norm(pos - pos[0], axis=2).max(0)  # per joint, metres
    assert np.median(travel) > 0.05 and len(np.unique(pos.round(3), axis=0)) > 30, travel
    stamps = [f["stamp_ns"] for f in frames]
    assert stamps == sorted(stamps)
