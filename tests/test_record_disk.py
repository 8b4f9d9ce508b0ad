"""``bodycast record`` against a real full disk (a 2 MiB tmpfs) and split recordings: the file
holds every message of the chunks written before, finished (summary and footer) and read by
``bodycast info`` and ``bodycast replay``; exit 1 and one line. A series survives SIGKILL: every
closed part is complete, the open one reads as truncated."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import SeekingReader

import helpers_bus as h
from bodycast import codec, mcapio, registry
from bodycast.bus import Bus
from bodycast.record import byte_size

OFFSET = h.port_offset()
REPLAY_OFFSET = OFFSET + 150


def endpoint(topic: str, offset: int = OFFSET) -> str:
    return f"tcp://127.0.0.1:{registry.load().topic(topic).port + offset}"


@pytest.fixture
def small_disk(tmp_path):
    """A 2 MiB tmpfs mounted at tmp_path/disk (needs root: skipped otherwise)."""
    d = tmp_path / "disk"
    d.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(d)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        yield d
    finally:
        subprocess.run(["umount", "-l", str(d)], check=False)


@pytest.fixture
def sensor():
    bus = Bus("sensor")
    pubs = {t: h.publisher(bus, t, endpoint(t)) for t in ("sensor.bodies", "sensor.depth")}
    yield bus, pubs
    bus.close()


def frames(p) -> list[bytes]:
    return [memoryview(x).cast("B").tobytes() for x in p]


def has_summary(path) -> bool:
    with open(path, "rb") as f:
        s = SeekingReader(f, validate_crcs=True).get_summary()
    return s is not None and s.statistics is not None


def replayed(paths: list[str], topics: list[str]) -> list:
    """Every message ``bodycast replay PATHS`` sends, as a subscriber receives them."""
    bus = Bus("viewer")
    for t in topics:
        bus.subscribe(t, endpoint=endpoint(t, REPLAY_OFFSET), hwm=10_000)
    rep = h.start(["replay", *paths, "--rate", "4", "--settle", "0.1", "--wait-subscribers", "1"], REPLAY_OFFSET)
    msgs = []
    try:
        end = time.monotonic() + 60
        while time.monotonic() < end and rep.poll() is None:
            msgs += bus.poll(20)
        msgs += bus.poll(200)
    finally:
        if rep.poll() is None:
            rep.send_signal(signal.SIGTERM)
        _, err = rep.communicate(timeout=15)
        bus.close()
    assert rep.returncode == 0 and "Traceback" not in err, err
    return msgs


# ---------------------------------------------------------------- the writer alone
def test_writer_on_a_full_disk_finishes_the_file_with_every_whole_chunk(small_disk):
    path = small_disk / "w.mcap"
    rng = np.random.default_rng(1)
    w = mcapio.Writer(str(path), flush_interval_s=0.0)  # a chunk per message: the cut falls anywhere
    assert (small_disk / ".w.mcap.reserve").exists()
    sent = []
    with pytest.raises(mcapio.WriteStopped) as e:
        for i in range(10_000):
            parts = h.encoded("sensor.depth", seq=i, rng=rng)
            w.write("sensor.depth", parts, 1_800_000_000_000_000_000 + i * 33_000_000)
            sent.append(frames(parts))
    msg = str(e.value)
    assert e.value.finished and msg.startswith("disk full after ") and "\n" not in msg, msg
    n = e.value.messages
    assert 0 < n == len(sent)  # a chunk per message: every accepted message reached the disk
    res = mcapio.ReadResult()
    got = [r.parts for r in mcapio.read(str(path), result=res)]
    assert not res.truncated and got == sent[:n]
    assert has_summary(path) and not (small_disk / ".w.mcap.reserve").exists()
    assert os.path.getsize(path) == e.value.file_bytes
    with pytest.raises(ValueError):
        w.write("sensor.depth", sent[0], 0)  # closed: no more messages
    w.close()  # a no-op once stopped


def test_writer_on_a_disk_already_full_leaves_no_broken_file(small_disk):
    filler = small_disk / "filler"
    with open(filler, "wb") as f:
        with pytest.raises(OSError):
            while True:
                f.write(b"\xff" * 65536)
                f.flush()
    with pytest.raises(OSError) as e:  # WriteStopped, or the reserve's own ENOSPC
        mcapio.Writer(str(small_disk / "late.mcap"))
    assert "\n" not in str(e.value)
    assert not (small_disk / "late.mcap").exists() and not (small_disk / ".late.mcap.reserve").exists()


# ---------------------------------------------------------------- bodycast record
def test_record_on_a_full_disk_says_so_in_one_line_and_info_and_replay_read_the_file(small_disk, sensor):
    bus, pubs = sensor
    out = small_disk / "full.mcap"
    rng = np.random.default_rng(2)
    proc = h.start(["record", "-o", str(out), "--topics", "sensor.depth", "--flush-interval", "0.05"], OFFSET)
    sent = []
    try:
        h.wait_subscribers(bus, pubs["sensor.depth"])
        t0 = time.monotonic()
        for i in range(200):  # 200 x 434 kB of noise: far more than 2 MiB
            if proc.poll() is not None:
                break
            h.sleep_until(t0 + i / 15, bus)
            parts = h.encoded("sensor.depth", seq=i, rng=rng)
            pubs["sensor.depth"].send_parts(parts)
            sent.append(frames(parts))
        _, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1, err
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    print(last)
    assert last.startswith("record: disk full after ") and last.endswith("the file is finished and readable"), err
    assert str(out) in last
    n = int(last.split()[4])
    assert n > 0
    assert not (small_disk / ".full.mcap.reserve").exists()
    j = json.loads(h.run(["info", str(out), "--json"], OFFSET).stdout)
    assert j["messages"] == n and not j["truncated"] and has_summary(out)
    got = [r.parts for r in mcapio.read(str(out))]
    assert got == sent[:n]  # every message before the failure, in order, byte-identical
    msgs = replayed([str(out)], ["sensor.depth"])
    assert [m.header["seq"] for m in msgs] == list(range(n))


def test_sigkill_during_a_split_recording_leaves_every_closed_part_complete(sensor, tmp_path):
    bus, pubs = sensor
    out = tmp_path / "series" / "rec.mcap"
    proc = h.start(["record", "-o", str(out), "--topics", "sensor.bodies", "--split-size", "8K",
                    "--flush-interval", "0.2"], OFFSET)
    try:
        h.wait_subscribers(bus, pubs["sensor.bodies"])
        t0 = time.monotonic()
        for i in range(120):  # 4 s at 30 Hz, 1.8 kB each: ~25 parts of 8 KiB
            h.sleep_until(t0 + i / 30, bus)
            pubs["sensor.bodies"].send_parts(h.encoded("sensor.bodies", seq=i))
    finally:
        proc.kill()
        proc.wait(timeout=10)
    parts = sorted(str(p) for p in out.parent.glob("rec_*.mcap"))
    assert len(parts) >= 5 and parts[0].endswith("rec_0000.mcap")
    assert mcapio.series([str(out.parent)]) == parts == mcapio.series([parts[0]])
    seqs = []
    for p in parts[:-1]:  # closed parts: finished, with a summary, nothing lost
        res = mcapio.ReadResult()
        seqs += [codec.decode(r.parts).header["seq"] for r in mcapio.read(p, result=res)]
        assert not res.truncated and has_summary(p), p
        assert os.path.getsize(p) < 8 * 1024 + 4096  # one message and the summary past the size at most
    assert seqs == list(range(len(seqs))) and seqs
    r = h.run(["info", str(out.parent)], OFFSET)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert f"files:     {len(parts)} " in r.stdout
    j = json.loads(h.run(["info", parts[0], "--json"], OFFSET).stdout)  # the first file finds the rest
    assert len(j["files"]) == len(parts) and j["messages"] >= len(seqs)
    assert all(not f["truncated"] for f in j["files"][:-1])
    msgs = replayed([str(out.parent)], ["sensor.bodies"])
    assert [m.header["seq"] for m in msgs] == list(range(j["messages"]))


def test_split_duration_then_sigterm_finishes_every_part(sensor, tmp_path):
    bus, pubs = sensor
    out = tmp_path / "d.mcap"
    proc = h.start(["record", "-o", str(out), "--topics", "sensor.bodies", "--split-duration", "0.5"], OFFSET)
    try:
        h.wait_subscribers(bus, pubs["sensor.bodies"])
        t0 = time.monotonic()
        for i in range(60):
            h.sleep_until(t0 + i / 30, bus)
            pubs["sensor.bodies"].send_parts(h.encoded("sensor.bodies", seq=i))
        h.sleep_until(time.monotonic() + 0.3, bus)
    finally:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=10)
    assert proc.returncode == 0 and "Traceback" not in err, err
    parts = mcapio.series([str(tmp_path / "d_0000.mcap")])
    assert len(parts) >= 3 and not out.exists()
    assert "files)" in err.strip().splitlines()[-1]
    assert all(has_summary(p) for p in parts)
    assert not list(tmp_path.glob(".*.reserve"))
    s = h.run(["info", *parts, "--json"], OFFSET)
    j = json.loads(s.stdout)
    assert j["messages"] == 60 and not j["truncated"]


def test_sizes_names_and_series_lookup(tmp_path):
    assert byte_size("0") == 0 and byte_size("2000000") == 2_000_000
    assert byte_size("500K") == 500 * 1024 and byte_size("100M") == 100 << 20 and byte_size("2GiB") == 2 << 30
    for bad in ("", "ten", "12X", "100", "-5M", "nan"):
        with pytest.raises(ValueError):
            byte_size(bad)
    assert mcapio.part_path("out/rec.mcap", 3) == str(Path("out/rec_0003.mcap"))
    assert mcapio.part_path("rec", 12345) == "rec_12345.mcap"
    for i in range(3):
        with mcapio.Writer(mcapio.part_path(str(tmp_path / "s.mcap"), i)) as w:
            w.write("sensor.bodies", h.encoded("sensor.bodies", seq=i), 1_800_000_000_000_000_000 + i)
    first = str(tmp_path / "s_0000.mcap")
    assert len(mcapio.series([first])) == 3 and mcapio.series([str(tmp_path / "s_0001.mcap")]) == [str(tmp_path / "s_0001.mcap")]
    with pytest.raises(FileNotFoundError):
        mcapio.series([str(tmp_path / "none.mcap"), first])
    (tmp_path / "empty").mkdir()
    r = h.run(["info", str(tmp_path / "empty")], OFFSET)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "no .mcap files" in r.stderr
    r = h.run(["record", "-o", str(tmp_path / "x.mcap"), "--split-size", "lots"], OFFSET)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "--split-size" in r.stderr
