"""``bodycast info``: per-topic figures of a real MCAP file, truncated files, bad files."""
from __future__ import annotations

import json

import pytest

import helpers_bus as h
from bodycast import info, mcapio

OFFSET = h.port_offset()
T0 = 1_800_000_000_000_000_000


@pytest.fixture(scope="module")
def rec(tmp_path_factory):
    """2 s of 30 Hz bodies (61 messages), 10 Hz skeleton frames (21), one calibration."""
    path = tmp_path_factory.mktemp("info") / "r.mcap"
    with mcapio.Writer(str(path), chunk_size=32 * 1024) as w:
        w.write("sensor.calibration", h.encoded("sensor.calibration"), T0)
        for i in range(61):
            w.write("sensor.bodies", h.encoded("sensor.bodies", seq=i), T0 + i * 1_000_000_000 // 30)
        for i in range(21):
            w.write("net.skeleton", h.encoded("net.skeleton", seq=i), T0 + 5_000_000 + i * 100_000_000)
    return path


def test_summary_figures(rec):
    s = info.summarize(str(rec))
    assert not s["truncated"] and s["messages"] == 83
    b = s["topics"]["sensor.bodies"]
    assert b["messages"] == 61 and b["duration_s"] == pytest.approx(2.0, abs=1e-6)
    assert b["rate_hz"] == pytest.approx(30.0, rel=1e-3) and not b["latched"]
    assert s["topics"]["net.skeleton"]["rate_hz"] == pytest.approx(10.0, rel=1e-3)
    assert s["topics"]["sensor.calibration"]["latched"] and s["topics"]["sensor.calibration"]["messages"] == 1
    assert s["duration_s"] == pytest.approx(2.005, abs=1e-6)
    assert s["bytes"] == sum(sum(len(p) for p in r.parts) for r in mcapio.read(str(rec)))


def test_cli_text_and_json(rec):
    r = h.run(["info", str(rec)], OFFSET)
    assert r.returncode == 0
    line = next(ln for ln in r.stdout.splitlines() if ln.startswith("sensor.bodies"))
    assert line.split()[1] == "61" and float(line.split()[3]) == pytest.approx(30.0, rel=1e-3)
    assert "truncated" not in r.stdout
    j = json.loads(h.run(["info", str(rec), "--json"], OFFSET).stdout)
    assert j["topics"]["net.skeleton"]["messages"] == 21


def test_truncated_file_says_so(rec, tmp_path):
    data = rec.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    r = h.run(["info", str(cut)], OFFSET)
    assert r.returncode == 0 and "Traceback" not in r.stderr
    line = next(ln for ln in r.stdout.splitlines() if ln.startswith("truncated after "))
    n = int(line.split()[2])
    assert 0 < n < 83
    assert n == sum(1 for _ in mcapio.read(str(cut)))


@pytest.mark.parametrize("content", [None, b"", b"hello, not a recording", b"\x89MCAP0\r\n" + b"\xff" * 40])
def test_missing_or_bad_file_is_a_one_line_error(tmp_path, content):
    p = tmp_path / "x.mcap"
    if content is not None:
        p.write_bytes(content)
    r = h.run(["info", str(p)], OFFSET)
    if content is not None and content.startswith(b"\x89MCAP"):  # MCAP magic, garbage after: truncated
        assert r.returncode == 0 and "truncated after 0 messages" in r.stdout
    else:
        assert r.returncode == 2
        assert len(r.stderr.strip().splitlines()) == 1 and r.stderr.startswith("bodycast info: ")
    assert "Traceback" not in r.stderr
