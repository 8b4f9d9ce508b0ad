"""Service runtime: health endpoint over a real socket, liveness from registry rates, SIGTERM."""
import os
import random
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from bodycast.service import Runtime, health_check


@pytest.fixture(autouse=True)
def _ports(monkeypatch):
    monkeypatch.setenv("BODYCAST_PORT_OFFSET", str(random.randint(20000, 30000)))


def test_health_answers_with_status_and_stale_inputs():
    import threading
    rt = Runtime("segmenter", health=True)
    rt.bus.subscribe("sensor.depth")
    # polls until stopped (at most ~20 s), so a slow health answer on a busy machine still finds it serving
    t = threading.Thread(target=lambda: [rt.bus.poll(20) for _ in range(1000) if rt.running])
    t.start()
    try:
        st = health_check("segmenter", timeout_s=10)
    finally:
        rt.stop()
        t.join()
        rt.close()
    assert st["service"] == "segmenter" and st["ok"] is True
    assert "sensor.depth" in st["stale_inputs"]  # subscribed, nothing arrived at 30 Hz


def test_health_check_of_a_missing_service_is_none():
    assert health_check("rigger", timeout_s=0.3) is None


def test_sigterm_ends_the_loop_and_runs_cleanup(tmp_path):
    flag = tmp_path / "flushed"
    code = textwrap.dedent(f"""
        from bodycast.service import Runtime
        rt = Runtime("rigger")
        print("ready", flush=True)
        while rt.running:
            rt.bus.poll(50)
        open({str(flag)!r}, "w").write("ok")
        rt.close()
    """)
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env=dict(os.environ))
    assert p.stdout.readline().strip() == "ready"
    assert health_check("rigger", timeout_s=10)["ok"]
    p.send_signal(signal.SIGTERM)
    assert p.wait(timeout=10) == 0
    assert flag.read_text() == "ok"
    assert '"rigger stopping"' in p.stderr.read()
