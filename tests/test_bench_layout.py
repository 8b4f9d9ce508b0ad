"""benchmarks/: commands apart from what they share, and how busy the machine was recorded one way.

Every module at the top of ``benchmarks/`` is a ``bodycast bench NAME`` command and every command
is one; the shared parts live in ``benchmarks/lib/`` and never import a command. Every result a
benchmark prints carries ``load_avg_1m`` (and ``cpus``), read by the one function that reads the
load average (:func:`benchmarks.lib.machine.load`).
"""
from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

from helpers_imports import imports

from benchmarks import BENCHES
from benchmarks.lib.machine import load
from benchmarks.lib.output import emit

ROOT = Path(__file__).resolve().parent.parent
BENCH = ROOT / "benchmarks"


def test_the_top_of_benchmarks_holds_the_commands_only():
    tops = {p.stem for p in BENCH.glob("*.py") if p.name != "__init__.py"}
    tops |= {p.name for p in BENCH.iterdir() if (p / "__init__.py").is_file() and p.name != "lib"}
    assert tops == set(BENCHES), f"not a command: {sorted(tops - set(BENCHES))}; no module: {sorted(set(BENCHES) - tops)}"


def test_the_shared_parts_never_import_a_command():
    for p in sorted((BENCH / "lib").rglob("*.py")):
        for m in imports(p):
            parts = m.split(".")
            if parts[0] == "benchmarks" and len(parts) > 1:
                assert parts[1] == "lib", f"{p.relative_to(ROOT)}: imports {m}"


def test_one_function_reads_the_load_average():
    readers = []
    for p in sorted(BENCH.rglob("*.py")):
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.Attribute) and node.attr == "getloadavg":
                readers.append(p.relative_to(ROOT).as_posix())
    assert readers == ["benchmarks/lib/machine.py"]
    for p in sorted(BENCH.rglob("*.py")):  # the spellings the benchmarks once used
        text = p.read_text()
        assert "load_avg_1min" not in text and "load_average" not in text, p.relative_to(ROOT)


def test_every_printed_result_carries_the_load(capsys):
    assert emit({"p50_ms": 1.0}, True) == 0
    j = json.loads(capsys.readouterr().out)
    assert set(j) == {"p50_ms", "cpus", "load_avg_1m"} and j["load_avg_1m"] >= 0 and j["cpus"] >= 1
    emit({"load_avg_1m": 9.5}, False)  # one a benchmark recorded itself (during its run) is kept
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ["load_avg_1m", "9.5"] and lines[1].split()[0] == "cpus"
    assert set(load()) == {"cpus", "load_avg_1m"}


def test_a_bench_run_end_to_end_prints_the_load():
    r = subprocess.run([sys.executable, "-m", "bodycast.cli", "bench", "sensor", "--frames", "3", "--json"],
                       capture_output=True, text=True, timeout=240, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    j = json.loads(r.stdout.strip().splitlines()[-1])
    assert j["load_avg_1m"] >= 0 and j["cpus"] >= 1


def test_bench_help_lists_every_benchmark_with_its_line():
    r = subprocess.run([sys.executable, "-m", "bodycast.cli", "bench", "--help"], capture_output=True, text=True,
                       timeout=60, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    for name, what in BENCHES.items():
        assert any(line.split()[:1] == [name] and what.split()[0] in line for line in lines if line.strip()), name
