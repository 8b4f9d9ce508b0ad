"""Service configuration: env vars, flags overriding them, README tables in step."""
import argparse
from dataclasses import dataclass
import importlib
import re
from pathlib import Path

import pytest

from bodycast.config import COMMON, Setting, add_flags, fill, load, markdown_table, scoped, settings_from

ROOT = Path(__file__).resolve().parent.parent
SERVICES = sorted(p.parent.name for p in (ROOT / "services").glob("*/main.py"))  # every service folder


def settings_of(service: str):
    return importlib.import_module(f"services.{service}.main").SETTINGS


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


def test_scoped_settings_carry_the_service_in_their_variable():
    s = scoped("sensor", [Setting("loop", False, "loop", bool)])
    assert [x.env for x in s] == ["BODYCAST_SENSOR_LOOP"] and s[0].flag == "--loop"
    assert load(s, None, env={"BODYCAST_SENSOR_LOOP": "on", "BODYCAST_LOOP": "off"}).loop is True


def test_choices_are_checked_for_env_flags_and_defaults():
    s = scoped("viewer", [Setting("skinning", "dqs", "skinning", choices=("dqs", "lbs"))])
    assert load(s, None, env={"BODYCAST_VIEWER_SKINNING": "lbs"}).skinning == "lbs"
    with pytest.raises(ValueError, match=r"BODYCAST_VIEWER_SKINNING='x': choose from dqs, lbs"):
        load(s, None, env={"BODYCAST_VIEWER_SKINNING": "x"})
    p = argparse.ArgumentParser()
    add_flags(p, s)
    with pytest.raises(ValueError, match="--skinning='y'"):
        load(s, p.parse_args(["--skinning", "y"]), env={})
    with pytest.raises(ValueError, match="default of BODYCAST_X_MODE"):
        load(scoped("x", [Setting("mode", "c", "mode", choices=("a", "b"))]), None, env={})


def test_dataclass_defaults_are_written_once():
    @dataclass
    class Knobs:
        depth: int = 8
        trim_m: float = 0.06
        icp: bool = True
        internal: int = 3  # not a setting

    s = settings_from(Knobs, {"depth": "octree depth", "trim_m": "trim, metres", "icp": "refine"})
    assert [(x.name, x.default, x.type) for x in s] == [("depth", 8, int), ("trim_m", 0.06, float), ("icp", True, bool)]
    cfg = load(s, None, env={"BODYCAST_DEPTH": "7", "BODYCAST_ICP": "no"})
    assert fill(Knobs, cfg) == Knobs(depth=7, trim_m=0.06, icp=False, internal=3)


def test_no_setting_means_two_things():
    """Every service's own settings are namespaced: two services never share a variable except
    the COMMON ones (bind, hosts, port offset, log level)."""
    owner = {}
    for service in SERVICES:
        for s in settings_of(service):
            if s in COMMON:
                continue
            assert s.scope == service, f"{service}: {s.name} is not scoped to {service}"
            assert owner.setdefault(s.env, service) == service, f"{s.env}: {owner[s.env]} and {service}"


def test_nothing_writes_settings_into_the_environment():
    """Flags reach the bus through Runtime/Network, never by writing os.environ."""
    for p in [*(ROOT / "bodycast").rglob("*.py"), *(ROOT / "services").rglob("*.py")]:
        text = p.read_text()
        assert not re.search(r"os\.environ\[[^\]]+\]\s*=|os\.environ\.(update|setdefault)\(|os\.putenv\(", text), \
            f"{p.relative_to(ROOT)} writes os.environ"


def test_compose_uses_the_services_variable_names():
    """docker-compose.yml sets only variables some service (or the runtime) reads."""
    known = {s.env for service in SERVICES for s in settings_of(service)}
    from bodycast import record, tap
    known |= {s.env for s in [*tap.SETTINGS, *record.SETTINGS]}  # the tap and record profiles
    known |= {"BODYCAST_HEALTH_BIND"} | {f"BODYCAST_HOST_{svc.upper()}" for svc in SERVICES}
    compose = (ROOT / "docker-compose.yml").read_text()
    used = set(re.findall(r"^\s+(BODYCAST_[A-Z0-9_]+):", compose, re.M))
    assert used and used <= known, f"compose sets variables no service reads: {sorted(used - known)}"
