"""record -> replay -> record with the real commands: byte-identical payloads, recorded timing
(p99 error <= 2 ms at 30 Hz), latched messages delivered past --start and to late joiners,
--paused / SIGUSR1 and --loop."""
from __future__ import annotations

import contextlib
import os
import signal
import time

import numpy as np
import pytest
import zmq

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


@contextlib.contextmanager
def realtime_receiver():
    """A Bus on its own zmq context whose threads (this one and libzmq's I/O thread, started by
    the first socket) run SCHED_FIFO: receive times then measure the replay, not the scheduler
    of a machine whose CPUs other work keeps busy."""
    prev = os.sched_getscheduler(0), os.sched_getparam(0)
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
    ctx = zmq.Context()
    bus = Bus("viewer", ctx=ctx)
    try:
        yield bus
    finally:
        bus.close()
        ctx.term()
        os.sched_setscheduler(0, *prev)


def steal_ticks() -> int:
    """CPU time the hypervisor took from this VM (the 'steal' column of /proc/stat)."""
    with open("/proc/stat") as f:
        return int(f.readline().split()[8])


def replay_and_measure(path, recs, out) -> tuple[float, int]:
    """One record -> replay -> record pass; checks payloads, returns (p99 timing error ms, steal)."""
    rec_b = h.start(["record", "-o", out, "--topics", *TOPICS], OFF_B)
    rep = None
    try:
        h.wait_healthy("record", OFF_B)  # recorder B up (and done importing) before the replay starts
        steal0 = steal_ticks()
        with realtime_receiver() as bus:
            for t in TOPICS:
                bus.subscribe(t, endpoint=endpoint(t, OFF_B))
            rep = h.start(["replay", path, "--realtime", "--wait-subscribers", "2"], OFF_B)
            msgs = listen(bus, rep)
        steal = steal_ticks() - steal0
    finally:
        if rep is not None:
            print(stop(rep).splitlines()[-1])
        time.sleep(0.2)
        stop(rec_b)
    # payloads byte-identical after record -> replay -> record
    again = list(mcapio.read(out))
    for t in TOPICS:
        assert [r.parts for r in again if r.topic == t] == [r.parts for r in recs if r.topic == t], t
    assert any(m.topic == "sensor.calibration" for m in msgs)
    # timing: when the replay sent each message (its transport stamp, taken just before the send)
    # against the recorded times, constant offset removed. Receive times here are printed too:
    # they add this VM's scheduling of the receiver, which is not the replay's doing.
    want = np.array([r.log_time_ns for r in recs if r.topic == "sensor.bodies"], dtype=np.int64)
    body = [m for m in msgs if m.topic == "sensor.bodies"]
    assert [m.header["seq"] for m in body] == list(range(len(want)))

    def p_err(got):
        d = (np.array(got, dtype=np.int64) - want).astype(np.float64)
        e = np.abs(d - np.median(d)) / 1e6
        return float(np.percentile(e, 50)), float(np.percentile(e, 99)), float(e.max())

    sent, recv = p_err([m.transport["wall_ns"] for m in body]), p_err([m.recv_wall_ns for m in body])
    print(f"replay timing error at 30 Hz, as sent: p50 {sent[0]:.3f} ms, p99 {sent[1]:.3f} ms, max {sent[2]:.3f} ms; "
          f"as received: p50 {recv[0]:.3f}, p99 {recv[1]:.3f}, max {recv[2]:.3f} ms "
          f"(hypervisor steal meanwhile: {steal * 10} ms)")
    assert recv[1] < 50.0  # delivered promptly as well (loose: receiver scheduling on a busy VM)
    return sent[1], steal


def test_replay_is_byte_identical_and_keeps_timing(original, tmp_path):
    """p99 <= 2 ms. This VM's 2 vCPUs are shared: when the hypervisor deschedules it (steal time)
    even SCHED_FIFO threads wake late, so a pass with steal > 0 that misses is run again (4 at most)."""
    path, recs = original
    for attempt in range(4):
        p99, steal = replay_and_measure(path, recs, str(tmp_path / f"b{attempt}.mcap"))
        if p99 <= 2.0 or steal == 0:
            break
    assert p99 <= 2.0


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
