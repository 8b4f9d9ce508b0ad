"""bodycast.mcapio: real MCAP files; byte-identical frames, metadata, truncation handling."""
from __future__ import annotations

import json
import os
import time

import numpy as np
import pytest
from mcap.reader import make_reader

import helpers_bus as h
from bodycast import mcapio

TOPICS = ["sensor.bodies", "sensor.calibration", "sensor.depth"]


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A finished file with 3 topics; returns (path, list of (topic, frames, log, pub))."""
    path = str(tmp_path_factory.mktemp("mcap") / "r.mcap")
    rng = np.random.default_rng(3)
    written = []
    with mcapio.Writer(path, chunk_size=256 * 1024) as w:
        for i in range(40):
            for t in TOPICS if i == 0 else ["sensor.bodies", "sensor.depth"]:
                parts = h.encoded(t, seq=i, rng=rng, stamp_ns=1_000 + i)
                frames = [memoryview(p).tobytes() for p in parts]
                log = 1_700_000_000_000_000_000 + i * 33_333_333
                w.write(t, parts, log, 1_000 + i)
                written.append((t, frames, log, 1_000 + i))
    return path, written


def test_round_trip_byte_identical(recording):
    path, written = recording
    res = mcapio.ReadResult()
    got = [(r.topic, r.parts, r.log_time_ns, r.publish_time_ns) for r in mcapio.read(path, result=res)]
    assert got == written
    assert not res.truncated and res.error == ""
    assert res.channels["sensor.calibration"] == {"latched": True, "schema": "bodycast.calibration"}
    only = list(mcapio.read(path, topics=["sensor.calibration"]))
    assert len(only) == 1 and only[0].latched


def test_mcap_metadata_schemas_and_compression(recording):
    path, _ = recording
    with open(path, "rb") as f:
        r = make_reader(f)
        summ = r.get_summary()
        header = r.get_header()
    assert header.profile == "bodycast"
    chans = {c.topic: c for c in summ.channels.values()}
    assert set(chans) == set(TOPICS)
    for t, c in chans.items():
        assert c.message_encoding == "msgpack"
        assert c.metadata["latched"] == ("true" if t == "sensor.calibration" else "false")
        assert c.metadata["schema_version"] == "1"
        s = summ.schemas[c.schema_id]
        assert s.encoding == "jsonschema"
        js = json.loads(s.data)
        assert js["$schema"].startswith("https://json-schema.org/") and "header" in js["required"]
    assert {ci.compression for ci in summ.chunk_indexes} == {"zstd"}
    assert len(summ.chunk_indexes) > 1
    assert summ.statistics.message_count == 81
    assert mcapio.channels(path) == {t: {"latched": t == "sensor.calibration", "schema": f"bodycast.{s}"}
                                     for t, s in [("sensor.bodies", "bodies"), ("sensor.calibration", "calibration"),
                                                  ("sensor.depth", "depth_image")]}


@pytest.mark.parametrize("keep", [0.3, 0.6, 0.97])
def test_truncated_file_reads_up_to_last_complete_chunk(recording, tmp_path, keep):
    path, written = recording
    data = open(path, "rb").read()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * keep)])
    res = mcapio.ReadResult()
    got = list(mcapio.read(str(cut), result=res))
    assert res.truncated and res.error
    assert 0 < len(got) < len(written)
    assert [(r.topic, r.parts) for r in got] == [(t, f) for t, f, _, _ in written[: len(got)]]
    assert set(mcapio.channels(str(cut))) <= set(TOPICS)  # no summary: found by scanning


def test_header_only_file_and_not_mcap(tmp_path):
    p = tmp_path / "empty.mcap"
    w = mcapio.Writer(str(p))
    w.flush()
    os.close(w._fd)  # as if killed before any chunk (no summary, no footer)
    res = mcapio.ReadResult()
    assert list(mcapio.read(str(p), result=res)) == [] and res.truncated
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all")
    with pytest.raises(ValueError, match="not an MCAP file"):
        list(mcapio.read(str(bad)))
    with pytest.raises(OSError):
        list(mcapio.read(str(tmp_path / "missing.mcap")))


def test_tick_flushes_a_quiet_writer(tmp_path):
    p = tmp_path / "tick.mcap"
    w = mcapio.Writer(str(p), flush_interval_s=0.05)
    w.write("net.skeleton", h.encoded("net.skeleton"), time.time_ns())
    size0 = p.stat().st_size
    w.tick()  # too early: nothing new on disk
    assert p.stat().st_size == size0
    time.sleep(0.06)
    w.tick()
    assert p.stat().st_size > size0
    res = mcapio.ReadResult()
    assert len(list(mcapio.read(str(p), result=res))) == 1 and res.truncated  # readable without the footer
    w.close()
    res = mcapio.ReadResult()
    assert len(list(mcapio.read(str(p), result=res))) == 1 and not res.truncated
