"""Service configuration: env vars, flags overriding them, README tables in step."""
import argparse
import re
from pathlib import Path

import pytest

from bodycast.cli.config import SERVICES, settings_of
from bodycast.config import Setting, add_flags, load, markdown_table

ROOT = Path(__file__).resolve().parent.parent
S = [Setting("rate_hz", 30.0, "rate", float), Setting("loop", False, "loop", bool), Setting("name", "x", "name")]


def _args(argv):
    p = argparse.ArgumentParser()
    add_flags(p, S)
    return p.parse_args(argv)


def test_defaults_env_and_flags_in_that_order():
    assert load(S, _args([]), env={}).rate_hz == 30.0
    env = {"BODYCAST_RATE_HZ": "15", "BODYCAST_LOOP": "yes", "BODYCAST_NAME": "env"}
    c = load(S, _args([]), env=env)
    assert (c.rate_hz, c.loop, c.name) == (15.0, True, "env")
    c = load(S, _args(["--rate-hz", "5", "--no-loop", "--name", "flag"]), env=env)
    assert (c.rate_hz, c.loop, c.name) == (5.0, False, "flag")


def test_bad_values_name_the_variable():
    with pytest.raises(ValueError, match="BODYCAST_RATE_HZ"):
        load(S, None, env={"BODYCAST_RATE_HZ": "fast"})
    with pytest.raises(ValueError, match="BODYCAST_LOOP"):
        load(S, None, env={"BODYCAST_LOOP": "maybe"})


@pytest.mark.parametrize("service", SERVICES)
def test_service_readme_holds_its_settings_table(service):
    settings = settings_of(service)
    names = [s.env for s in settings]
    assert len(names) == len(set(names)), "a setting is declared twice"
    readme = (ROOT / "services" / service / "README.md").read_text()
    assert markdown_table(settings) in readme, f"services/{service}/README.md is out of date: paste `bodycast config {service}`"
    assert re.search(r"BODYCAST_BIND", readme)
