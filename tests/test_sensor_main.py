"""`bodycast sensor`: live publishing to a real subscriber, cached MCAP recording, settings table."""
import json
import os
import re
import time
from pathlib import Path

import numpy as np
import pytest

from bodycast import codec, mcapio
from bodycast.bus import Bus
from bodycast.config import markdown_table
from helpers_bus import port_offset, run, start, wait_healthy

from services.sensor import main as sensor_main

TOPICS = ["sensor.calibration", "sensor.color", "sensor.depth", "sensor.body_index", "sensor.bodies", "sensor.truth"]
ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def offset(tmp_path_factory):
    off = port_offset()
    new = {"BODYCAST_PORT_OFFSET": str(off), "BODYCAST_SENSOR_CACHE_DIR": str(tmp_path_factory.mktemp("sensor-cache"))}
    old = {k: os.environ.get(k) for k in new}
    os.environ.update(new)
    yield off
    for k, v in old.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


def _health(offset):
    try:
        return wait_healthy("sensor", offset, timeout_s=2)
    except TimeoutError:
        return {}


def test_live_synthetic_publishes_every_topic_at_30_hz(offset):
    # JPEG colour: 6 MB raw frames at 30 Hz through two Python processes do not fit a loaded 2-core box
    p = start(["sensor", "--source", "synthetic", "--session", "quick", "--loop", "--truth", "--color-jpeg"], offset)
    bus = Bus("test")
    try:
        for t in TOPICS:
            bus.subscribe(t)
        got = {t: [] for t in TOPICS}
        # first pass: rendered live (as fast as this machine allows) while the frame cache fills;
        # then the loop replays the cache at exactly 30 Hz
        end = time.monotonic() + 60
        first = None
        while time.monotonic() < end:
            for m in bus.poll(50):
                got[m.topic].append(m)
                if m.topic == "sensor.depth" and first is None:
                    first = time.monotonic()
            if first and time.monotonic() - first > 2 and _health(offset).get("from_cache"):
                break
        assert first is not None, p.stderr.read() if p.poll() is not None else "no depth frames"
        assert len(got["sensor.calibration"]) == 1  # latched, once
        cal = got["sensor.calibration"][0]
        assert cal["source"] == "synthetic" and abs(cal["depth"]["fx_px"] - 365.5) < 1
        first_pass = {t: len(v) for t, v in got.items()}
        assert all(n > 10 for t, n in first_pass.items() if t != "sensor.calibration"), first_pass
        got = {t: [] for t in TOPICS[1:]}
        got["sensor.calibration"] = ["seen"]
        t0 = time.monotonic()
        while time.monotonic() - t0 < 3.0:
            for m in bus.poll(50):
                got[m.topic].append(m)
        health = wait_healthy("sensor", offset)
        assert health["ok"] and health["source"] == "synthetic" and health["from_cache"]
    finally:
        p.terminate()
        p.wait(10)
        bus.close()
    for t in TOPICS[1:]:
        ms = got[t]
        assert len(ms) > 20, (t, len(ms))
        dt = np.diff([m.header["stamp_ns"] for m in ms]) / 1e9
        assert abs(np.median(dt) - 1 / 30) < 0.002, (t, np.median(dt))  # 30 Hz stamps
        span = (ms[-1].recv_wall_ns - ms[0].recv_wall_ns) / 1e9
        # paced at ~30 Hz, not sent as fast as the cache reads (hundreds of Hz); the lower bound is
        # a busy machine's slack (a loaded renderer falls behind), the rate itself is the sensor bench's
        assert 15 < (len(ms) - 1) / span < 40, (t, len(ms), span)
    # every topic of one instant shares seq and stamp
    by_seq = {}
    for t in TOPICS[1:]:
        for m in got[t]:
            by_seq.setdefault(m.header["seq"], {})[t] = m.header["stamp_ns"]
    full = [d for d in by_seq.values() if len(d) == 5]
    assert len(full) > 10 and all(len(set(d.values())) == 1 for d in full)
    c = got["sensor.color"][-1]
    import cv2
    img = cv2.imdecode(np.frombuffer(c["jpeg"], np.uint8), cv2.IMREAD_COLOR)
    assert c["encoding"] == "jpeg" and img.shape == (1080, 1920, 3) and (c["width_px"], c["height_px"]) == (1920, 1080)
    d = got["sensor.depth"][-1]["depth_mm"]
    bi = got["sensor.body_index"][-1]["body_index"]
    assert d.shape == (424, 512) and (bi == 0).sum() > 5000
    assert got["sensor.truth"][-1]["vertices_m"].shape[1] == 3


def test_record_is_cached_and_replayable(offset, tmp_path):
    out = tmp_path / "quick.mcap"
    args = ["sensor", "--source", "synthetic", "--session", "quick", "--fps", "3", "--record", str(out),
            "--no-imperfections"]
    r = run(args, offset, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "frames" in r.stderr  # progress on stderr
    meta = json.loads(Path(str(out) + ".settings.json").read_text())
    assert meta["frames"] == 12
    counts, seqs = {}, {}
    for rec in mcapio.read(str(out)):
        m = codec.decode(rec.parts, rec.topic)
        counts[rec.topic] = counts.get(rec.topic, 0) + 1
        seqs.setdefault(rec.topic, []).append(m.header["seq"])
        assert rec.publish_time_ns == m.header["stamp_ns"]
        if rec.topic == "sensor.color":
            assert m["encoding"] == "bgr8" and m["bgr8"].shape == (1080, 1920, 3)
    assert counts == {"sensor.calibration": 1, "sensor.color": 12, "sensor.depth": 12, "sensor.body_index": 12,
                      "sensor.bodies": 12}
    assert seqs["sensor.depth"] == list(range(12)) == seqs["sensor.bodies"]
    mtime = out.stat().st_mtime_ns
    t0 = time.monotonic()
    r2 = run(args, offset, timeout=60)
    assert r2.returncode == 0 and "kept" in r2.stderr
    # kept, not rebuilt (a rebuild renders for minutes); a cold CLI start on a busy machine takes seconds
    assert out.stat().st_mtime_ns == mtime and time.monotonic() - t0 < 30
    # other settings -> a new recording
    r3 = run(args[:-1] + ["--no-color"], offset, timeout=120)
    assert r3.returncode == 0 and "kept" not in r3.stderr and out.stat().st_mtime_ns != mtime


def test_bad_source_and_missing_input_are_clear_errors(offset, capsys):
    from bodycast.arguments import Parser

    def call(*argv):
        parser = Parser(prog="bodycast sensor")
        sensor_main.add_arguments(parser)
        return sensor_main.run(parser.parse_args(list(argv)))

    # values outside a setting's declared choices: a ValueError naming the flag and the choices
    # (the CLI prints it as one line, exit 2: the real command line below)
    with pytest.raises(ValueError, match=r"--source='nope': choose from synthetic, skeleton-file, k4a-recording"):
        call("--source", "nope")
    with pytest.raises(ValueError, match=r"--session='nope': choose from default, quick, back_first"):
        call("--session", "nope", "--record", "/tmp/never.mcap")
    assert call("--source", "skeleton-file") == 2
    assert "--input" in capsys.readouterr().err
    r = run(["sensor", "--source", "nope"], offset)
    assert r.returncode == 2 and "choose from" in r.stderr and "Traceback" not in r.stderr
    r = run(["sensor", "--person", "/nonexistent/person.glb"], offset)  # the real command line too
    assert r.returncode == 2 and "no such file" in r.stderr and "Traceback" not in r.stderr


def test_readme_holds_the_settings_table():
    readme = (ROOT / "services" / "sensor" / "README.md").read_text()
    assert markdown_table(sensor_main.SETTINGS) in readme


def test_session_choices_are_the_scripts():
    """The sensor's ``session`` setting offers exactly the synthetic scripts there are."""
    from services.sensor.main import SETTINGS
    from services.sensor.synthetic.motion import SESSIONS
    (session,) = [s for s in SETTINGS if s.name == "session"]
    assert set(session.choices) == set(SESSIONS)
