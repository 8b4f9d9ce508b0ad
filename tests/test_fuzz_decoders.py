"""Every decoder of outside bytes, fuzzed at a small count (``benchmarks/fuzz.py``; the full run,
10^5 inputs each, is ``bodycast bench fuzz``): 0 crashes, 0 hangs, every rejection a counted
ReasonError whose message is one bounded line that does not echo the input."""
from __future__ import annotations

import json
import subprocess
import sys

import msgpack
import pytest

import helpers_bus as h
from benchmarks import fuzz

COUNTS = {"skeleton": 2000, "scan": 2000, "envelope": 2000, "mcap": 800}


@pytest.mark.parametrize("name", fuzz.TARGETS)
def test_decoder_answers_every_input_with_a_result_or_a_counted_reason(name):
    r = fuzz.fuzz(name, COUNTS[name], seed=11)
    print(name, fuzz.summary(name, r))
    assert r["crashes"] == [] and r["hangs"] == [] and r["bad_messages"] == []
    assert r["inputs"] == COUNTS[name] == r["accepted"] + sum(r["rejected"].values())
    assert r["accepted"] > 0 and len(r["rejected"]) >= 3  # seeds decode; mutations reach several checks
    assert r["worst_ms"] < r["limit_ms"]


@pytest.mark.parametrize("name", fuzz.TARGETS)
def test_inputs_are_drawn_from_the_seed_and_index(name, tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a, b = fuzz.Target(name, 3, str(tmp_path / "a")), fuzz.Target(name, 3, str(tmp_path / "b"))
    idx = range(0, 400, 7)
    assert [a.make(i) for i in idx] == [b.make(i) for i in idx]  # a failure is replayed from its index
    assert a.make(1) != a.make(2)


def test_the_message_check_catches_echoes_long_and_multiline_messages():
    data = [b"\x00\x01secret-token-value\xff"]
    assert fuzz.message_problem("bad_payload: truncated", data) == ""
    assert fuzz.message_problem("bad_payload: 'secret-token'", data) == "echoes the input"
    assert fuzz.message_problem("unknown_schema: no schema 'secret-t'", data, b"secret-t") == ""  # the format's own name
    assert fuzz.message_problem("two\nlines", data) == "several lines"
    assert fuzz.message_problem("x" * (fuzz.MAX_MESSAGE + 1), data).endswith("characters")


def test_length_fields_are_found_where_the_formats_put_them():
    b = msgpack.packb({"draco": b"\x01" * 300, "tex": b"\x02" * 70000, "v": 1, "list": list(range(20))}, use_bin_type=True)
    fields = fuzz._msgpack_lengths(b)
    assert [(b[o - 1], w) for o, w in fields] == [(0xC5, 2), (0xC6, 4), (0xDC, 2)]  # bin16, bin32, array16


def test_mcap_record_lengths(tmp_path):
    seed = fuzz._mcap_seeds(str(tmp_path))[0]
    fields = fuzz._mcap_lengths(seed)
    assert fields and all(w in (4, 8) for _, w, _ in fields)
    first = fields[0][0]
    assert seed[first - 1] == 0x01  # the header record's opcode, its length after it


def test_bench_fuzz_cli_prints_the_figures_per_decoder():
    r = subprocess.run([sys.executable, "-m", "bodycast.cli", "bench", "fuzz", "--count", "60", "--only", "envelope",
                        "skeleton", "--json"], capture_output=True, text=True, timeout=300, env=h.env(0))
    assert r.returncode == 0, r.stderr
    j = json.loads(r.stdout)
    assert j["ok"] and set(j["targets"]) == {"envelope", "skeleton"}
    for t in j["targets"].values():
        assert t["inputs"] == 60 and t["crashes"] == t["hangs"] == 0
        assert set(t) >= {"accepted", "rejected_by_reason", "worst_ms"}
