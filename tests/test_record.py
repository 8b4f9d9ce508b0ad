"""``bodycast record`` as a subprocess against a real publisher: SIGTERM finishes the file, health
answers, --duration ends it, SIGKILL leaves a file ``bodycast info`` reads as truncated."""
from __future__ import annotations

import json
import signal
import time

import pytest

import helpers_bus as h
from bodycast import mcapio, registry
from bodycast.bus import Bus

OFFSET = h.port_offset()


def endpoint(topic: str) -> str:
    return f"tcp://127.0.0.1:{registry.load().topic(topic).port + OFFSET}"


@pytest.fixture
def sensor():
    bus = Bus("sensor")
    pubs = {t: bus.publisher(t, endpoint=endpoint(t)) for t in ("sensor.bodies", "sensor.calibration")}
    yield bus, pubs
    bus.close()


def publish(bus, pub, n: int, rate_hz: float = 30.0) -> list[list[bytes]]:
    sent = []
    t0 = time.monotonic()
    for i in range(n):
        h.sleep_until(t0 + i / rate_hz, bus)
        parts = h.encoded(pub.name, seq=i)
        pub.send_parts(parts)
        sent.append([memoryview(p).tobytes() for p in parts])
    return sent


def test_record_sigterm_finishes_file_with_every_message(sensor, tmp_path):
    bus, pubs = sensor
    out = tmp_path / "rec.mcap"
    calib = h.encoded("sensor.calibration")
    pubs["sensor.calibration"].send_parts(calib)  # latched: sent before the recorder exists
    proc = h.start(["record", "-o", str(out), "--topics", "sensor.bodies", "sensor.calibration"], OFFSET)
    try:
        h.wait_subscribers(bus, pubs["sensor.bodies"])
        h.wait_subscribers(bus, pubs["sensor.calibration"])
        sent = publish(bus, pubs["sensor.bodies"], 45)
        end = time.monotonic() + 0.3
        while time.monotonic() < end:
            bus.poll(20)
        st = h.run(["health", "record", "--json"], OFFSET)
        assert st.returncode == 0, st.stdout + st.stderr
        health = json.loads(st.stdout)
        assert health["service"] == "record" and health["messages"] == 46
    finally:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    summary = [ln for ln in err.splitlines() if ln.startswith("record: ")][-1]
    assert "46 messages" in summary and "sensor.bodies 45 msgs" in summary and "sensor.calibration 1 msgs" in summary
    res = mcapio.ReadResult()
    recs = list(mcapio.read(str(out), result=res))
    assert not res.truncated
    bodies = [r for r in recs if r.topic == "sensor.bodies"]
    assert [r.parts for r in bodies] == sent
    cal = [r for r in recs if r.topic == "sensor.calibration"]
    assert len(cal) == 1 and cal[0].parts == [memoryview(p).tobytes() for p in calib] and cal[0].latched
    for r in bodies:  # log_time = receive wall time, publish_time = header stamp
        assert 0 <= r.log_time_ns - r.publish_time_ns < 1e9


def test_sigint_also_finishes_the_file(tmp_path):
    out = tmp_path / "int.mcap"
    proc = h.start(["record", "-o", str(out), "--topics", "net.skeleton"], OFFSET)
    try:
        h.wait_healthy("record", OFFSET)
    finally:
        proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=10)
    assert proc.returncode == 0 and "Traceback" not in err
    res = mcapio.ReadResult()
    assert list(mcapio.read(str(out), result=res)) == [] and not res.truncated


def test_record_duration_and_unknown_topic(tmp_path):
    t = time.monotonic()
    r = h.run(["record", "-o", str(tmp_path / "d.mcap"), "--duration", "0.5"], OFFSET)
    # --duration ends it: 0.5 s plus a cold start, which a busy 2-core machine stretches to seconds
    assert r.returncode == 0 and time.monotonic() - t < 25
    assert "record: 0 messages" in r.stderr
    info = h.run(["info", str(tmp_path / "d.mcap"), "--json"], OFFSET)
    assert json.loads(info.stdout)["truncated"] is False
    r = h.run(["record", "-o", str(tmp_path / "x.mcap"), "--topics", "no.such"], OFFSET)
    assert r.returncode == 2 and "unknown topic" in r.stderr


def test_sigkill_mid_recording_leaves_a_readable_truncated_file(sensor, tmp_path):
    bus, pubs = sensor
    out = tmp_path / "killed.mcap"
    proc = h.start(["record", "-o", str(out), "--topics", "sensor.bodies", "--flush-interval", "1"], OFFSET)
    try:
        h.wait_subscribers(bus, pubs["sensor.bodies"])
        publish(bus, pubs["sensor.bodies"], 90)  # 3 s at 30 Hz
    finally:
        proc.kill()
        proc.wait(timeout=10)
    r = h.run(["info", str(out)], OFFSET)
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stdout + r.stderr
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("truncated after ")]
    assert line, r.stdout
    n = int(line[0].split()[2])
    print(f"SIGKILL after 90 messages: info read {n}: {line[0]}")
    assert 30 <= n <= 90  # at most ~1 s (one flush interval) plus the chunk in progress lost
    j = json.loads(h.run(["info", str(out), "--json"], OFFSET).stdout)
    assert j["truncated"] and j["messages"] == n and j["topics"]["sensor.bodies"]["messages"] == n


def test_a_strftime_name_and_one_argument_of_topics_as_compose_passes_them(tmp_path):
    """The record profile: ``-o /data/recordings/session-%Y%m%d-%H%M%S.mcap`` (a restarted recorder
    writes a new file, folders made) and ``--topics "a b"`` from one variable."""
    from bodycast.record import output_path
    assert output_path("s-%Y%m%d.mcap", 0) == time.strftime("s-%Y%m%d.mcap", time.localtime(0))
    assert output_path("plain.mcap") == "plain.mcap"
    r = h.run(["record", "-o", str(tmp_path / "new" / "s-%Y.mcap"), "--topics", "sensor.bodies sensor.calibration",
               "--duration", "0.3"], OFFSET)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "new" / time.strftime("s-%Y.mcap")).exists()
    r = h.run(["record", "-o", str(tmp_path / "x.mcap"), "--topics", "sensor.bodies,no.such"], OFFSET)
    assert r.returncode == 2 and "'no.such'" in r.stderr


def _until(bus, cond, what: str, timeout_s: float = 30.0) -> None:
    end = time.monotonic() + timeout_s  # a cold `bodycast record` start takes seconds on a busy machine
    while not cond():
        assert time.monotonic() < end, what
        bus.poll(50)


def test_recording_everything_only_watches_an_on_demand_topic(tmp_path):
    """Recording every topic must not keep the segmenter meshing: scan.view (registry on_demand)
    is only watched, and it is still recorded as it flows; naming it asks for it (a consumer)."""
    bus = Bus("segmenter")
    pub = bus.publisher("scan.view", endpoint=endpoint("scan.view"))
    try:
        proc = h.start(["record", "-o", str(tmp_path / "all.mcap")], OFFSET)
        try:
            _until(bus, lambda: pub.subscribers == 1, "record never subscribed scan.view")
            assert (pub.consumers, pub.watchers) == (0, 1)
        finally:
            proc.send_signal(signal.SIGTERM)
            proc.communicate(timeout=30)
        _until(bus, lambda: pub.subscribers == 0, "record's unsubscribe never came")
        proc = h.start(["record", "-o", str(tmp_path / "view.mcap"), "--topics", "scan.view"], OFFSET)
        try:
            _until(bus, lambda: pub.subscribers == 1, "record --topics scan.view never subscribed")
            assert (pub.consumers, pub.watchers) == (1, 0)
        finally:
            proc.send_signal(signal.SIGTERM)
            proc.communicate(timeout=30)
    finally:
        bus.close()
