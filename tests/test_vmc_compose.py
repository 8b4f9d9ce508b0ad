"""The compose options of bodycast vmc (docker-compose.yml, checked without a Docker Engine as
tests/test_compose.py does the others): profile ``vmc`` starts ``vmc-send`` beside a receiver,
``vmc-receive`` starts the VMC input with the streamer; both are read-only, healthchecked,
non-root, and their image holds python-osc and every package the service imports."""
from __future__ import annotations

import pytest

from test_compose import BEHIND_FLAG, DIST, DEVICE_ONLY, IMAGE_REQUIREMENTS, ROOT, _pins, _stages, _starts, resolved, third_party

DIST_VMC = {**DIST, "pythonosc": "python-osc"}


@pytest.mark.parametrize("profiles, services", [
    ("vmc", {"vmc-send"}),
    ("receiver,vmc", {"viewer", "vmc-send"}),
    ("vmc-receive", {"vmc-receive", "streamer"}),
])
def test_each_vmc_profile_starts_its_services(profiles, services):
    assert set(resolved(profiles)["services"]) == services


def test_the_vmc_services_are_like_every_other_and_their_image_holds_python_osc():
    svcs = resolved("vmc,vmc-receive")["services"]
    stages = _stages()
    for name in ("vmc-send", "vmc-receive"):
        svc = svcs[name]
        assert svc["command"] == ["vmc"] and svc["read_only"] is True and svc["tmpfs"] == ["/tmp"], name
        assert svc["healthcheck"]["test"][-2:] == ["health", "vmc"], name
        assert [(v["type"], v["target"]) for v in svc["volumes"]] == [("volume", "/data")], name
        target = svc["build"]["target"]
        assert stages[target][-1] == "USER 10001:10001"
        have = set().union(*(_pins(ROOT / "requirements" / f"{r}.txt") for r in IMAGE_REQUIREMENTS[target]))
        assert "python-osc" in have
        need = third_party([*_starts(svc["command"]), "bodycast.cli.health"]) - DEVICE_ONLY
        assert ("vmc", "pythonosc") not in BEHIND_FLAG
        missing = {m for m in need if DIST_VMC.get(m, m).lower().replace("_", "-") not in have}
        assert not missing, f"{name} (image {target}) imports {sorted(missing)}, which its image lacks"
    env = svcs["vmc-send"]["environment"]
    assert env["BODYCAST_VMC_SEND"] == "host.docker.internal:39539"
    rx = svcs["vmc-receive"]
    assert rx["environment"]["BODYCAST_VMC_RECEIVE"] == "39539"
    assert rx["environment"]["BODYCAST_VMC_RECEIVE_BIND"] == "0.0.0.0"
    assert [(p["target"], p["protocol"], p.get("host_ip")) for p in rx["ports"]] == [(39539, "udp", "127.0.0.1")]
    assert "sensor" in rx["networks"]["default"]["aliases"]  # answers at the sensor's name
