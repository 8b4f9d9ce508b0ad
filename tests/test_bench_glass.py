"""``bodycast bench glass``: sensor stamp -> the rendered frame that first shows the pose, through
real sensor, streamer, rigger and headless viewer processes. Checks that it runs, that its JSON
has the fields and that they hang together (parts of a whole, poses in order), never how fast:
the timings are the benchmark's to report. The frame-log summary is checked on made-up records."""
import json
import subprocess
import sys

import pytest

from benchmarks.glass import measured, summarise
from helpers_data import KINECTRON, needs_data
from helpers_netem import skip_without_namespaces

PARTS = ("network", "buffer", "render")
FIELDS = ("frames", "runs", "p50_ms", "p99_ms", "max_ms", "parts", "delay_ms", "jitter_ms", "unsure_arrivals",
          "poses_not_shown", "link", "size", "target_p99_ms", "meets_target", "load_avg_1m")


def _bench(tmp_path, *extra) -> dict:
    r = subprocess.run([sys.executable, "-m", "bodycast.cli", "bench", "glass", "--frames", "30", "--warmup-s", "1",
                        "--size", "320x180", "--json", *extra], capture_output=True, text=True, timeout=240, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def _check(out: dict) -> None:
    missing = [k for k in FIELDS if k not in out]
    assert not missing, missing
    assert out["frames"] == 30 and out["runs"] == 1 and out["size"] == "320x180"
    assert 0 < out["p50_ms"] <= out["p99_ms"] <= out["max_ms"]
    for p in PARTS:
        v = out["parts"][p]
        assert 0 <= v["p50_ms"] <= v["p99_ms"] <= v["max_ms"], (p, v)
    assert out["parts"]["render"]["p50_ms"] > 0  # a render happened for each measured pose
    assert 0 <= out["delay_ms"]["p50_ms"] <= out["delay_ms"]["max_ms"] <= 50.0  # the default ceiling
    assert out["poses_not_shown"] >= 0


@pytest.mark.slow
@needs_data(KINECTRON)
def test_loopback_run_has_the_fields(tmp_path):
    out = _bench(tmp_path)
    _check(out)
    assert out["link"] == "loopback" and out["target_p99_ms"] == pytest.approx(33.3)


@pytest.mark.slow
@pytest.mark.netns
@needs_data(KINECTRON)
def test_link_run_has_the_fields(tmp_path):
    skip_without_namespaces()
    out = _bench(tmp_path, "--link")
    _check(out)
    assert out["link"] != "loopback" and out["target_p99_ms"] == pytest.approx(60.0)
    assert (out["rate_mbit"], out["delay_ms_link"], out["loss"]) == (6.38, 20.0, 0.01)


def _rec(seq, stamp_ms, network, buffer, render, shown_s, scan_id=1):
    """A frame-log record (services.viewer.loops.FrameLog) with these parts, ms."""
    arrival = shown_s - (buffer + render) / 1e3
    return {"seq": seq, "stamp_ns": int(stamp_ms * 1e6), "recv_wall_ns": int((stamp_ms + network) * 1e6),
            "arrival_s": arrival, "applied_s": arrival + buffer / 1e3, "shown_s": shown_s,
            "shown_wall_ns": int((stamp_ms + network + buffer + render) * 1e6), "delay_ms": 3.0, "scan_id": scan_id}


def test_summary_of_a_frame_log():
    recs = [_rec(k, 1000 + 33 * k, 2.0, 3.0, 10.0 + (k == 7) * 20, 5 + k / 30) for k in range(12) if k != 5]
    recs.insert(0, _rec(99, 900, 1, 1, 1, 4.0, scan_id=None))  # before the body model: not a pose on screen
    m = measured(recs, frames=100, warmup_s=0.0)
    assert [r["seq"] for r in m] == [k for k in range(12) if k != 5]
    out = summarise(m)
    assert out["frames"] == 11 and out["poses_not_shown"] == 1
    assert out["p50_ms"] == pytest.approx(15.0, abs=1e-3) and out["max_ms"] == pytest.approx(35.0, abs=1e-3)
    assert out["parts"]["network"]["p50_ms"] == pytest.approx(2.0, abs=1e-3)
    assert out["parts"]["buffer"]["p50_ms"] == pytest.approx(3.0, abs=1e-3)
    assert out["parts"]["render"]["max_ms"] == pytest.approx(30.0, abs=1e-3)
    assert out["delay_ms"]["p50_ms"] == 3.0
    assert [r["seq"] for r in measured(recs, frames=3, warmup_s=0.1)] == [3, 4, 6]  # warm-up, then 3
