"""`bodycast sensor` with the file sources, as a subprocess: --record into MCAP, live publishing
paced by the recorded timing (real sockets), and bad input -> exit 2 with FILE:LINE: field."""
from __future__ import annotations

import json
import time

import numpy as np
import pytest

import helpers_bus as h
from bodycast import codec, mcapio, registry
from bodycast.bus import Bus
from services.sensor.skeleton_source import SkeletonFileSource

from helpers_data import GESTURES, K4A_MKV, KINECTRON, data_path, needs_data

KINECTRON_JSON, GES01, MKV = data_path(KINECTRON), data_path(GESTURES[0]), data_path(K4A_MKV)
OFFSET = h.port_offset()


def _read(path):
    out = {}
    for rec in mcapio.read(str(path)):
        out.setdefault(rec.topic, []).append(codec.decode(rec.parts, rec.topic))
    return out


@needs_data(KINECTRON)
def test_record_kinectron_into_mcap(tmp_path):
    out = tmp_path / "k.mcap"
    r = h.run(["sensor", "--source", "skeleton-file", "--input", str(KINECTRON_JSON), "--record", str(out)], OFFSET, 60)
    assert r.returncode == 0, r.stderr
    msgs = _read(out)
    assert set(msgs) == {"sensor.calibration", "sensor.bodies"}
    assert msgs["sensor.calibration"][0].fields["source"] == "skeleton-file"
    bodies = msgs["sensor.bodies"]
    assert len(bodies) == 286
    assert [m.header["seq"] for m in bodies] == list(range(286))
    raw = json.loads(KINECTRON_JSON.read_text())
    assert [m.header["stamp_ns"] for m in bodies] == [rec["record_timestamp"] * 1_000_000 for rec in raw]
    ref = list(SkeletonFileSource(KINECTRON_JSON).frames())
    for k in (0, 143, 285):
        b = bodies[k].fields["bodies"][0]
        np.testing.assert_array_equal(b["position_m"], ref[k].bodies[0]["position_m"])
        assert b["tracking_id"] == 72057594037928243


@needs_data(K4A_MKV)
def test_record_k4a_into_mcap(tmp_path):
    out = tmp_path / "a.mcap"
    r = h.run(["sensor", "--source", "k4a-recording", "--input", str(MKV), "--record", str(out)], OFFSET, 60)
    assert r.returncode == 0, r.stderr
    msgs = _read(out)
    cal = msgs["sensor.calibration"][0].fields
    assert cal["source"] == "k4a-recording" and (cal["depth"]["width_px"], cal["color"]["width_px"]) == (640, 1280)
    assert len(cal["depth"]["distortion"]) == 8
    depth = msgs["sensor.depth"][0].fields["depth_mm"]
    color = msgs["sensor.color"][0]
    assert depth.shape == (576, 640) and 300 < np.median(depth[depth > 0]) < 2000
    assert (color.fields["width_px"], color.fields["height_px"]) == (1280, 720)
    assert color.header["seq"] == msgs["sensor.depth"][0].header["seq"] == 0
    assert color.header["stamp_ns"] == msgs["sensor.depth"][0].header["stamp_ns"]


@needs_data(GESTURES[0])
def test_live_csv_paced_at_recorded_timing(tmp_path):
    """Live publishing over real sockets: every frame arrives, in order, spaced like the file."""
    src = SkeletonFileSource(GES01)
    reg = registry.load()
    bus = Bus("test-sensor-cli")
    ep = {t: f"tcp://127.0.0.1:{reg.topic(t).port + OFFSET}" for t in ("sensor.bodies", "sensor.calibration")}
    bus.subscribe("sensor.bodies", endpoint=ep["sensor.bodies"])
    bus.subscribe("sensor.calibration", endpoint=ep["sensor.calibration"])
    p = h.start(["sensor", "--source", "skeleton-file", "--input", str(GES01)], OFFSET)
    got, cal, arrive = [], [], []
    try:
        end = time.monotonic() + 40
        while time.monotonic() < end:
            for m in bus.poll(50):
                if m.topic == "sensor.bodies":
                    got.append(m)
                    arrive.append(time.monotonic())
                else:
                    cal.append(m)
            if p.poll() is not None and not bus.poll(200):
                break
        rc = p.wait(timeout=10)
    finally:
        if p.poll() is None:
            p.kill()
        bus.close()
    assert rc == 0, p.stderr.read()
    assert cal and cal[0].fields["source"] == "skeleton-file"
    assert len(got) >= src.frame_count - 2, (len(got), src.frame_count)  # sockets connect during the settle time
    seqs = [m.header["seq"] for m in got]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    stamps = np.array([m.header["stamp_ns"] for m in got])
    rec = np.array([f.stamp_ns for f in src.frames()])[seqs]
    # stamps are re-based on the wall clock but keep the recorded spacing
    np.testing.assert_allclose(np.diff(stamps), np.diff(rec), atol=2e6)
    assert arrive[-1] - arrive[0] > 0.8 * (rec[-1] - rec[0]) / 1e9  # paced, not dumped
    b = got[10].fields["bodies"][0]
    assert b["has_orientation"] is False and not b["orientation_xyzw"].any()


@needs_data(GESTURES[0])
def test_bad_input_exits_2_with_file_line_field(tmp_path):
    bad = tmp_path / "bad.csv"
    lines = GES01.read_text().split("\n")
    lines[4] = lines[4].replace(",", ",x", 1)  # a letter in the first X value of line 5
    bad.write_text("\n".join(lines))
    r = h.run(["sensor", "--source", "skeleton-file", "--input", str(bad)], OFFSET, 60)
    assert r.returncode == 2
    assert f"{bad}:5: field joint 0 (SpineBase) X: not a number" in r.stderr
    assert "Traceback" not in r.stderr
    for args, text in ((["--source", "skeleton-file", "--input", str(tmp_path / "none.json")], "no such file"),
                       (["--source", "k4a-recording", "--input", str(GES01)], "not a k4a recording"),
                       (["--source", "skeleton-file"], "--input")):
        r = h.run(["sensor", *args], OFFSET, 60)
        assert r.returncode == 2 and text in r.stderr and "Traceback" not in r.stderr, r.stderr
