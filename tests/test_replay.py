"""record -> replay -> record with the real commands: byte-identical payloads, every message once
and in order, latched messages delivered past --start and to late joiners, --paused / SIGUSR1,
--loop and --rate. How closely the replay keeps the recorded timing is measured, not asserted
here: ``bodycast bench replay`` (benchmarks/replay.py; target p99 <= 2 ms at 30 Hz)."""
from __future__ import annotations

import signal
import time

import numpy as np
import pytest

import helpers_bus as h
from bodycast import codec, mcapio, registry
from bodycast.bus import Bus

OFF_A = h.port_offset()  # the original system
OFF_B = OFF_A + 150  # the replayed one
TOPICS = ["sensor.bodies", "sensor.calibration"]
SECONDS = 4.0


def endpoint(topic: str, offset: int) -> str:
    return f"tcp://127.0.0.1:{registry.load().topic(topic).port + offset}"


def stop(proc, sig=signal.SIGTERM):
    if proc.poll() is None:
        proc.send_signal(sig)
    _, err = proc.communicate(timeout=15)
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    return err


@pytest.fixture(scope="module")
def original(tmp_path_factory):
    """A 4 s, 30 Hz recording made by `bodycast record` from a live publisher."""
    path = str(tmp_path_factory.mktemp("replay") / "a.mcap")
    bus = Bus("sensor")
    pubs = {t: bus.publisher(t, endpoint=endpoint(t, OFF_A)) for t in TOPICS}
    pubs["sensor.calibration"].send_parts(h.encoded("sensor.calibration"))
    proc = h.start(["record", "-o", path, "--topics", *TOPICS], OFF_A)
    try:
        h.wait_subscribers(bus, pubs["sensor.bodies"])
        h.wait_subscribers(bus, pubs["sensor.calibration"])
        t0 = time.monotonic()
        for i in range(int(SECONDS * 30)):
            h.sleep_until(t0 + i / 30, bus)
            pubs["sensor.bodies"].send_parts(h.encoded("sensor.bodies", seq=i))
        h.sleep_until(time.monotonic() + 0.3, bus)
    finally:
        stop(proc)
        bus.close()
    recs = list(mcapio.read(path))
    assert sum(r.topic == "sensor.bodies" for r in recs) == int(SECONDS * 30)
    return path, recs


def listen(bus, proc, until=None, timeout_s=20.0) -> list:
    """Poll ``bus`` while ``proc`` runs (or until ``until(msgs)``); returns the messages."""
    msgs = []
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and proc.poll() is None and not (until and until(msgs)):
        msgs += bus.poll(20)
    msgs += bus.poll(50)
    return msgs


def test_replay_is_byte_identical_and_delivers_every_message_in_order(original, tmp_path):
    path, recs = original
    out = str(tmp_path / "b.mcap")
    rec_b = h.start(["record", "-o", out, "--topics", *TOPICS], OFF_B)
    rep = None
    bus = Bus("viewer")
    try:
        h.wait_healthy("record", OFF_B)  # recorder B up (and done importing) before the replay starts
        for t in TOPICS:
            bus.subscribe(t, endpoint=endpoint(t, OFF_B))
        rep = h.start(["replay", path, "--wait-subscribers", "2"], OFF_B)
        msgs = listen(bus, rep)
    finally:
        bus.close()
        if rep is not None:
            print(stop(rep).splitlines()[-1])
        time.sleep(0.2)
        stop(rec_b)
    # payloads byte-identical after record -> replay -> record
    again = list(mcapio.read(out))
    for t in TOPICS:
        assert [r.parts for r in again if r.topic == t] == [r.parts for r in recs if r.topic == t], t
    assert any(m.topic == "sensor.calibration" for m in msgs)
    body = [m for m in msgs if m.topic == "sensor.bodies"]  # every one, once, in the recorded order
    assert [m.header["seq"] for m in body] == [codec.decode(r.parts).header["seq"] for r in recs if r.topic == "sensor.bodies"]


def test_start_past_latched_message_still_delivers_it_and_late_joiners_get_it(original):
    path, recs = original
    t0 = recs[0].log_time_ns
    bus = Bus("viewer")
    late = Bus("late")
    bus.subscribe("sensor.bodies", endpoint=endpoint("sensor.bodies", OFF_B))
    bus.subscribe("sensor.calibration", endpoint=endpoint("sensor.calibration", OFF_B))
    rep = h.start(["replay", path, "--start", "2.5", "--settle", "0.1", "--wait-subscribers", "1"], OFF_B)
    try:
        msgs = listen(bus, rep, until=lambda ms: {m.topic for m in ms} == set(TOPICS))
        # the latched calibration (recorded at 0 s) is sent first; it travels on its own connection,
        # so it may arrive just after the first bodies message
        cal = [m for m in msgs if m.topic == "sensor.calibration"]
        assert len(cal) == 1 and cal[0].fields["source"] == "synthetic"
        first = next(m for m in msgs if m.topic == "sensor.bodies")
        assert first.transport["seq"] == 1
        first_rec = next(r for r in recs if r.topic == "sensor.bodies" and r.log_time_ns - t0 >= 2.5e9)
        assert first.header["seq"] == codec.decode(first_rec.parts).header["seq"]  # skipped what came before 2.5 s
        # a subscriber joining mid-replay gets the latched calibration from the replaying publisher
        late.subscribe("sensor.calibration", endpoint=endpoint("sensor.calibration", OFF_B))
        got = []
        end = time.monotonic() + 5
        while not got and time.monotonic() < end and rep.poll() is None:
            got = late.poll(20)
            bus.poll(0)
        assert got and got[0].fields["source"] == "synthetic"
    finally:
        stop(rep)
        late.close()
        bus.close()


def test_paused_resumes_on_sigusr1_and_loop_repeats(original):
    path, _ = original
    bus = Bus("viewer")
    bus.subscribe("sensor.bodies", endpoint=endpoint("sensor.bodies", OFF_B))
    rep = h.start(["replay", path, "--paused", "--loop", "--start", "3.4", "--settle", "0.1",
                   "--topics", "sensor.bodies"], OFF_B)
    try:
        end = time.monotonic() + 15
        while not h.wait_healthy("replay", OFF_B).get("subscribers", {}).get("sensor.bodies"):
            assert time.monotonic() < end
            time.sleep(0.05)
        quiet = listen(bus, rep, timeout_s=1.0)
        assert quiet == [] and rep.poll() is None  # connected, but paused: nothing sent

        rep.send_signal(signal.SIGUSR1)

        def wrapped(ms):
            seqs = [m.header["seq"] for m in ms]
            return any(b < a for a, b in zip(seqs, seqs[1:]))
        msgs = listen(bus, rep, until=wrapped, timeout_s=10)
        assert wrapped(msgs), [m.header["seq"] for m in msgs]  # the loop started over
    finally:
        err = stop(rep)
        bus.close()
    assert "paused" in err and "resumed" in err


def test_loop_takes_a_value_as_compose_passes_it():
    import argparse

    from bodycast import replay
    p = argparse.ArgumentParser()
    replay.add_arguments(p)
    assert [p.parse_args(a).loop for a in (["f"], ["f", "--loop"], ["f", "--loop", "false"], ["f", "--loop", "on"])] \
        == [False, True, False, True]
    with pytest.raises(SystemExit):
        p.parse_args(["f", "--loop", "maybe"])


def test_rate_scales_the_timing(original):
    path, recs = original
    bus = Bus("viewer")
    bus.subscribe("sensor.bodies", endpoint=endpoint("sensor.bodies", OFF_B))
    rep = h.start(["replay", path, "--rate", "2", "--start", "2.8", "--settle", "0.1", "--wait-subscribers", "1",
                   "--topics", "sensor.bodies"], OFF_B)
    try:
        msgs = listen(bus, rep)
    finally:
        stop(rep)
        bus.close()
    got = np.diff([m.recv_wall_ns for m in msgs]) / 1e6
    want = np.diff([r.log_time_ns for r in recs if r.topic == "sensor.bodies"][-len(msgs):]) / 1e6 / 2
    assert len(msgs) >= 30
    assert np.median(got) == pytest.approx(np.median(want), abs=1.0)  # ~16.7 ms at twice the speed
    assert np.sum(got) == pytest.approx(np.sum(want), rel=0.05)


def test_replay_missing_or_bad_file(tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"nope")
    for p in (tmp_path / "missing.mcap", bad):
        r = h.run(["replay", str(p)], OFF_B)
        assert r.returncode == 2 and r.stderr.startswith("bodycast replay: ") and "Traceback" not in r.stderr
