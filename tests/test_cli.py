"""The bodycast command: every subcommand listed with a description, and each one's --help works."""
import subprocess
import sys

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
