"""The bodycast command: every subcommand listed with a description, each one's --help works, and
bad input (a malformed file, a missing file, a bad value) is one line on stderr and exit 2."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from bodycast.cli import COMMANDS

BIN = [sys.executable, "-m", "bodycast.cli"]


def test_help_lists_every_subcommand_with_a_description():
    out = subprocess.run(BIN + ["--help"], capture_output=True, text=True, check=True).stdout
    for name, (_, desc) in COMMANDS.items():
        assert f"  {name}" in out and desc in out
        assert len(desc) > 15


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_subcommand_help(name):
    r = subprocess.run(BIN + [name, "--help"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr[-2000:]
    assert f"bodycast {name}" in r.stdout


def test_unknown_command_is_a_clear_error():
    r = subprocess.run(BIN + ["frobnicate"], capture_output=True, text=True)
    assert r.returncode == 2 and "unknown command" in r.stderr


@pytest.fixture(scope="module")
def bad(tmp_path_factory) -> dict:
    """Files that exist but hold the wrong thing."""
    d = tmp_path_factory.mktemp("bad")
    (d / "bodies.json").write_text('{"not": "a list of kinectron body records"}')
    (d / "rec.mcap").write_bytes(b"garbage, not an MCAP file")
    (d / "text.csv").write_text("1,2,3\n")
    return {k: str(d / n) for k, n in (("skeleton", "bodies.json"), ("mcap", "rec.mcap"), ("csv", "text.csv"))} \
        | {"out": str(d / "x.glb")}


# every benchmark, and commands that read files: bad input -> one line on stderr, exit 2
BAD_INPUT = {
    "bench skeleton": ["bench", "skeleton", "--input", "{skeleton}"],
    "bench skeleton csv": ["bench", "skeleton", "--input", "{csv}"],
    "bench skeleton missing": ["bench", "skeleton", "--input", "/no/such/file.json"],
    "bench latency": ["bench", "latency", "--input", "{skeleton}"],
    "bench fanout": ["bench", "fanout", "--input", "{csv}", "--frames", "10"],
    "bench fanout plot": ["bench", "fanout", "--plot", "{mcap}"],
    "bench link": ["bench", "link", "--loss", "2"],
    "bench sensor": ["bench", "sensor", "--frames", "0"],
    "bench sensor session": ["bench", "sensor", "--session", "nope"],
    "bench segmenter": ["bench", "segmenter", "--frames", "many"],
    "bench rigger": ["bench", "rigger", "--repeat", "0"],
    "bench fidelity": ["bench", "fidelity", "--frames", "0"],
    "bench fidelity person": ["bench", "fidelity", "--person", "{mcap}"],
    "bench viewer": ["bench", "viewer", "--size", "12x"],
    "bench glass": ["bench", "glass", "--frames", "0"],
    "bench glass size": ["bench", "glass", "--size", "12x"],
    "bench web": ["bench", "web", "--browsers", "0"],
    "bench scan": ["bench", "scan", "--runs", "0"],
    "bench baselines": ["bench", "baselines", "--input", "{skeleton}"],
    "bench report": ["bench", "report", "--out", "{mcap}"],
    "bench unknown": ["bench", "nope"],
    "bench pose": ["bench", "pose", "--frames", "-1"],
    "bench fuzz": ["bench", "fuzz", "--count", "0"],
    "sensor realsense": ["sensor", "--source", "realsense", "--input", "{mcap}"],
    "sensor k4a": ["sensor", "--source", "k4a", "--input", "{mcap}"],
    "pose": ["pose", "--width-px", "many"],
    "info": ["info", "{mcap}"],
    "info missing": ["info", "/no/such/file.mcap"],
    "replay": ["replay", "{mcap}"],
    "sensor": ["sensor", "--source", "skeleton-file", "--input", "{skeleton}"],
    "export": ["export", "--input", "{mcap}", "{out}"],
    "flag": ["info", "--no-such-flag"],
}


def _bad_input_cases():
    from benchmarks import BENCHES
    cases = dict(BAD_INPUT)
    if "replay" in BENCHES:
        cases["bench replay"] = ["bench", "replay", "--input", "{mcap}"]
    missing = set(BENCHES) - {argv[1] for argv in cases.values() if argv[0] == "bench"}
    assert not missing, f"no bad-input case for bench {missing}"
    return cases


@pytest.mark.parametrize("case", sorted(_bad_input_cases()))
def test_bad_input_is_one_line_and_exit_2(case, bad, tmp_path):
    argv = [a.format(**bad) for a in _bad_input_cases()[case]]
    env = {k: v for k, v in os.environ.items() if k != "BODYCAST_DEBUG"}
    env["BODYCAST_PORT_OFFSET"] = str(40000 + os.getpid() % 1000)  # never a running pipeline's ports
    r = subprocess.run(BIN + argv, capture_output=True, text=True, timeout=120, cwd=tmp_path, env=env)
    err = r.stderr.strip().splitlines()
    assert r.returncode == 2, (argv, r.returncode, r.stderr[-2000:])
    assert "Traceback" not in r.stderr, r.stderr[-2000:]
    assert len(err) == 1 and err[0].startswith("bodycast "), r.stderr[-2000:]


def test_debug_mode_shows_the_traceback(bad):
    r = subprocess.run(BIN + ["bench", "skeleton", "--input", bad["skeleton"]], capture_output=True, text=True, timeout=60,
                       env={**os.environ, "BODYCAST_DEBUG": "1"})
    assert r.returncode != 0 and "Traceback" in r.stderr


def test_config_knows_every_service():
    from bodycast.cli.config import SERVICES
    root = Path(__file__).resolve().parent.parent
    assert set(SERVICES) == {p.parent.name for p in (root / "services").glob("*/main.py")}
