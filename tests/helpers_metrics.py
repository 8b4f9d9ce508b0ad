"""Test helpers for ``bodycast tap --prometheus``: a free port, a started tap, its /metrics scraped."""
from __future__ import annotations

import socket
import subprocess
import time
import urllib.request

import pytest
from prometheus_client.parser import text_string_to_metric_families

import helpers_bus as hb


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def scrape(port: int) -> dict:
    """{(name, frozenset(labels)): value} of every sample."""
    text = urllib.request.urlopen(f"http://127.0.0.1:{port}/metrics", timeout=5).read().decode()
    return {(s.name, frozenset(s.labels.items())): s.value
            for fam in text_string_to_metric_families(text) for s in fam.samples}


def val(m: dict, name: str, **labels):
    return m.get((name, frozenset(labels.items())))


def start_tap(args: list[str], offset: int, timeout_s: float = 30.0) -> tuple[subprocess.Popen, int]:
    """``bodycast tap --prometheus PORT ARGS`` started and serving /metrics: (process, PORT)."""
    port = free_port()
    proc = hb.start(["tap", "--prometheus", str(port), *args], offset)
    end = time.monotonic() + timeout_s  # a cold start imports prometheus_client, numpy, zmq: seconds on a busy machine
    while True:
        try:
            scrape(port)
            return proc, port
        except OSError:
            if time.monotonic() > end or proc.poll() is not None:
                proc.kill()
                pytest.fail(f"tap did not serve /metrics: {proc.communicate()[1][-2000:]}")
            time.sleep(0.1)


def stop(proc: subprocess.Popen) -> str:
    """SIGTERM, wait; the tap's stderr (it must have exited 0 without a traceback)."""
    proc.terminate()
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == 0 and "Traceback" not in err, err[-3000:]
    return err
