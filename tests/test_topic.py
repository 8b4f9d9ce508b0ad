"""``bodycast topic list|hz|bw|echo`` against a live publisher: 20 kB messages at 50 Hz on
sensor.truth plus a latched calibration. hz and bw agree with the truth (within 5 % over 3 s: the
error is the receive delay of a window's end messages, which a busy 2-core machine stretches to tens
of ms; an idle one agrees within 1 %)."""
from __future__ import annotations

import json
import threading
import time

import numpy as np
import pytest

import helpers_bus as h
from bodycast import codec, registry
from bodycast.bus import Bus

OFFSET = h.port_offset()
RATE_HZ = 50.0
VERTS = 1666  # (1666, 3) float32 = 19,992 bytes of array: a ~20 kB message


class Sensor(threading.Thread):
    """Publishes on its own Bus (used only from this thread) until stopped; records the truth."""

    def __init__(self):
        super().__init__(daemon=True)
        self.stop = threading.Event()
        self.ready = threading.Event()
        self.sizes: list[int] = []
        self.times: list[float] = []

    def run(self):
        bus = Bus("sensor")
        ep = lambda t: f"tcp://127.0.0.1:{registry.load().topic(t).port + OFFSET}"  # noqa: E731
        cal = bus.publisher("sensor.calibration", endpoint=ep("sensor.calibration"))
        truth = bus.publisher("sensor.truth", endpoint=ep("sensor.truth"))
        cal.publish(h.sample("calibration"), seq=0, frame_id="kinect_camera")
        verts = np.random.default_rng(5).random((VERTS, 3), dtype=np.float32)
        self.ready.set()
        t0 = time.monotonic()
        i = 0
        while not self.stop.is_set():
            h.sleep_until(t0 + i / RATE_HZ, bus)
            hdr = codec.make_header("truth", i, time.time_ns(), "kinect_camera")
            self.sizes.append(truth.send_parts(codec.encode(hdr, {"vertices_m": verts, "phase": "idle", "facing": "towards"})))
            self.times.append(time.monotonic())
            i += 1
        bus.close()


@pytest.fixture(scope="module")
def sensor():
    s = Sensor()
    s.start()
    assert s.ready.wait(10)
    yield s
    s.stop.set()
    s.join(5)


def test_hz_and_bw_agree_with_the_truth(sensor):
    hz = h.start(["topic", "hz", "sensor.truth", "--count", "4", "--json"], OFFSET)
    bw = h.start(["topic", "bw", "sensor.truth", "--duration", "4", "--json"], OFFSET)
    try:
        out_hz, err_hz = hz.communicate(timeout=30)
        out_bw, err_bw = bw.communicate(timeout=30)
    finally:
        for p in (hz, bw):
            if p.poll() is None:
                p.kill()
    assert hz.returncode == 0 and bw.returncode == 0, err_hz + err_bw
    w_hz = [json.loads(ln) for ln in out_hz.splitlines()]
    w_bw = [json.loads(ln) for ln in out_bw.splitlines()]
    assert len(w_hz) == 4 and len(w_bw) == 4
    # truth from the publisher's own send times and serialized sizes
    t = np.array(sensor.times)
    true_rate = (len(t) - 1) / (t[-1] - t[0])
    true_size = float(np.mean(sensor.sizes))
    assert abs(true_rate - RATE_HZ) / RATE_HZ < 0.03
    # the first window starts while connecting; over the other three (3 s) within 5 %, each
    # window within 15 % (one window's figure moves with the receive delay of its end messages:
    # 50 ms of scheduling on a busy machine is 5 % of a 1 s window)
    hz_all = sum(w["intervals"] for w in w_hz[1:]) / sum(w["span_s"] for w in w_hz[1:])
    bw_all = sum(w["bytes_per_s"] * w["span_s"] for w in w_bw[1:]) / sum(w["span_s"] for w in w_bw[1:])
    assert hz_all == pytest.approx(true_rate, rel=0.05)
    assert bw_all == pytest.approx(true_rate * true_size, rel=0.05)
    for w in w_hz[1:]:
        assert w["rate_hz"] == pytest.approx(true_rate, rel=0.15), w
    for w in w_bw[1:]:
        assert w["bytes_per_s"] == pytest.approx(true_rate * true_size, rel=0.15), w
        assert w["mean_bytes"] == pytest.approx(true_size, rel=0.001)
    print(f"truth {true_rate:.3f} Hz x {true_size:.0f} B = {true_rate * true_size:.0f} B/s; "
          f"hz {hz_all:.3f} ({[w['rate_hz'] for w in w_hz]}); bw {bw_all:.0f} ({[w['bytes_per_s'] for w in w_bw]})")


def test_hz_text_output(sensor):
    r = h.run(["topic", "hz", "sensor.truth", "--window", "0.5", "--count", "2"], OFFSET)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert len(lines) == 2 and lines[1].startswith("sensor.truth: average rate ")
    assert float(lines[1].split()[3]) == pytest.approx(RATE_HZ, rel=0.25)  # a 0.5 s window: a busy machine's jitter


def test_list_shows_live_topics_and_rates(sensor):
    r = h.run(["topic", "list", "--json", "--probe", "1.0"], OFFSET)
    assert r.returncode == 0, r.stderr
    rows = {x["topic"]: x for x in json.loads(r.stdout)}
    assert set(rows) == set(registry.load().topics)
    assert rows["sensor.truth"]["live"] and rows["sensor.truth"]["measured_hz"] == pytest.approx(RATE_HZ, rel=0.25)
    assert rows["sensor.calibration"]["live"] and rows["sensor.calibration"]["latched"]  # latched value on connect
    assert not rows["scan.body"]["live"]
    assert rows["sensor.truth"]["endpoint"].endswith(f":{5606 + OFFSET}")
    assert rows["sensor.truth"]["publisher"] == "sensor" and rows["sensor.truth"]["rate_hz"] == 30
    text = h.run(["topic", "list", "--probe", "0.5"], OFFSET).stdout
    assert any(ln.startswith("sensor.truth") and " yes " in ln for ln in text.splitlines())


def test_echo_once(sensor):
    r = h.run(["topic", "echo", "sensor.calibration", "--once"], OFFSET)
    assert r.returncode == 0, r.stderr
    assert "schema: 'calibration'" in r.stdout and "source: 'synthetic'" in r.stdout
    assert "depth_to_color_rotation: ndarray float64 (3, 3) min 0.0 max 1.0" in r.stdout
    r = h.run(["topic", "echo", "sensor.truth", "--once"], OFFSET)
    assert r.returncode == 0
    assert f"vertices_m: ndarray float32 ({VERTS}, 3)" in r.stdout
    r = h.run(["topic", "echo", "scan.body", "--once", "--timeout", "0.5"], OFFSET)
    assert r.returncode == 1 and "no scan.body message" in r.stderr
    r = h.run(["topic", "hz", "no.such.topic", "--count", "1"], OFFSET)
    assert r.returncode == 2


def test_hz_only_watches_an_on_demand_topic_unless_asked():
    """``topic hz scan.view`` subscribes as a watcher (the producer sees no consumer: it would not
    mesh for it) and still measures what flows; ``--demand`` subscribes as a consumer."""
    bus = Bus("segmenter")
    pub = bus.publisher("scan.view", endpoint=f"tcp://127.0.0.1:{registry.load().topic('scan.view').port + OFFSET}")
    try:
        for demand, want in (([], (0, 1)), (["--demand"], (1, 0))):
            p = h.start(["topic", "hz", "scan.view", "--window", "0.5", "--duration", "60", "--json", *demand], OFFSET)
            try:
                h.wait_subscribers(bus, pub, timeout_s=30)  # a cold start on a busy machine takes seconds
                assert (pub.consumers, pub.watchers) == want
                t0 = time.monotonic()
                for i in range(20):
                    h.sleep_until(t0 + i / 20, bus)
                    pub.publish(h.sample("scan_view"), seq=i)
                h.sleep_until(time.monotonic() + 1.2, bus)  # two more windows: the last messages are counted
            finally:
                p.terminate()
                out, err = p.communicate(timeout=20)
            assert sum(json.loads(ln)["messages"] for ln in out.splitlines()) == 20, out + err
            assert ("built on demand and this only watches" in err) == (not demand), err
            end = time.monotonic() + 10
            while pub.subscribers:
                assert time.monotonic() < end, "hz's unsubscribe never came"
                bus.poll(20)
    finally:
        bus.close()
