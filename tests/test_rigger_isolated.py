"""The build runs in a worker process: a worker killed by a signal is a counted build_crashed drop
and a new worker, never a dead rigger. Real processes, real signals, the recorded capture."""
import os
import signal
import threading
import time

import pytest

from bodycast.bus import Bus
from bodycast.model import BodyModel
from services.rigger.build import Params
from services.rigger.errors import CaptureError
from services.rigger.isolated import IsolatedBuilder, WorkerCrashed, WorkerError

import helpers_bus as hb
from rigger_data import capture


def _front_only(cap):
    return {k: v for k, v in cap.items() if k != "back"}  # refused at once: view_missing


def _view_without_joints():
    n = 20_000
    return {"mesh": {"vertices_m": [0] * n, "faces": [0], "uv": [0] * n, "texture_jpeg": b"x"}, "body": {}}


def test_worker_refusals_and_exceptions_come_back_as_in_the_thread():
    cap, _, _ = capture(False)
    b = IsolatedBuilder(Params())
    try:
        with pytest.raises(CaptureError) as e:
            b.build(_front_only(cap))
        assert e.value.reason == "view_missing" and "back view is missing" in e.value.detail
        with pytest.raises(WorkerError) as e:
            b.build({"front": _view_without_joints()})  # nobody foresaw it: an exception in the worker
        assert str(e.value) == "KeyError: 'position_m'" and "Traceback" in e.value.remote_traceback
        assert b.restarts == 0
    finally:
        b.close()
    assert b._proc.exitcode is not None  # no orphan


def test_worker_killed_mid_build_is_build_crashed_and_a_new_worker_serves():
    cap, _, _ = capture(False)
    b = IsolatedBuilder(Params())
    try:
        with pytest.raises(CaptureError):
            b.build(_front_only(cap))  # the worker is up and has imported the build
        for attempt in range(5):  # a full build takes seconds; retry if the kill came after it
            pid, got = b.pid, {}
            t = threading.Thread(target=lambda: got.update(r=_call(b.build, cap)))
            t.start()
            time.sleep(0.3)  # the capture is sent and the build has begun
            os.kill(pid, signal.SIGKILL)
            t.join(120)
            assert not t.is_alive()
            if isinstance(got["r"], WorkerCrashed):
                break
        e = got["r"]
        assert isinstance(e, WorkerCrashed) and e.reason == "build_crashed", e
        assert "SIGKILL" in e.detail and str(pid) in e.detail
        assert b.restarts >= 1 and b.pid != pid  # more if an earlier kill came after its build
        with pytest.raises(CaptureError) as e2:  # the next capture goes to the new worker
            b.build(_front_only(cap))
        assert e2.value.reason == "view_missing"
    finally:
        b.close()


def _call(fn, *a):
    try:
        return fn(*a)
    except Exception as e:
        return e


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_rigger_survives_a_killed_worker_and_builds_the_next_capture(monkeypatch):
    off = hb.port_offset()
    monkeypatch.setenv("BODYCAST_PORT_OFFSET", str(off))
    cap, _, _ = capture(False)
    proc = hb.start(["rigger"], off)
    bus = Bus("test-segmenter")
    try:
        h = hb.wait_healthy("rigger", off, 30)
        first = h["worker_pid"]
        assert first and h["worker_restarts"] == 0 and _alive(first)
        pub = bus.publisher("scan.capture")
        bus.subscribe("scan.body")
        hb.wait_subscribers(bus, pub, 1)
        os.kill(first, signal.SIGKILL)  # the first build finds its worker dead
        pub.publish(dict(cap, capture_id=1), seq=1)
        end = time.monotonic() + 60
        while time.monotonic() < end:
            bus.poll(100)
            h = hb.wait_healthy("rigger", off)
            if h["failed"] >= 1 and not h["building"]:
                break
        assert h["drops"]["scan.capture"] == {"build_crashed": 1}, h
        assert "SIGKILL" in h["last_error"] and h["worker_restarts"] == 1
        second = h["worker_pid"]
        assert second != first and _alive(second) and proc.poll() is None
        pub.publish(dict(cap, capture_id=2), seq=2)  # a real build in the new worker
        msg = bus.recv("scan.body", 120)
        assert msg is not None
        m = BodyModel.from_msg(msg.fields)
        assert m.method == "skin" and len(m.vertices_m) > 10000 and msg.header["seq"] == m.scan_id
        h = hb.wait_healthy("rigger", off)
        assert h["models"] == 1 and h["worker_pid"] == second and h["last_build_s"] > 0
    finally:
        bus.close()
        proc.terminate()
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err[-2000:]
    assert "killed by SIGKILL" in err, err[-3000:]  # logged at error level (the tests run at warning)
    assert not _alive(second)  # SIGTERM ends the worker with the rigger: no orphan
