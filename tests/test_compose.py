"""docker-compose.yml and the Dockerfile, checked without a Docker Engine: both compose tools
accept the file, the committed .env starts the whole pipeline, each profile starts what its
README line says, every service is non-root, read-only and healthchecked, and each image holds
every package its services import (the image split of requirements/*.txt). The containers
themselves run in tests/e2e (CI's second stage)."""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess

import pytest

from helpers_imports import ROOT, third_party

COMPOSE = ROOT / "docker-compose.yml"
TOOLS = {"docker-compose 1.29": ["docker-compose"], "docker compose v2": ["docker", "compose"]}
SENDER = {"sensor", "segmenter", "rigger", "streamer"}


def tool(name: str) -> list[str]:
    cmd = TOOLS[name]
    if not shutil.which(cmd[0]) or subprocess.run([*cmd, "version"], capture_output=True).returncode != 0:
        pytest.skip(f"{name} is not installed (scripts/setup.sh installs the v2 plugin where Docker is)")
    return cmd


def config(name: str, profiles: str | None, *args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("COMPOSE_", "BODYCAST_"))}
    if profiles is not None:
        env["COMPOSE_PROFILES"] = profiles
    return subprocess.run([*tool(name), "-f", str(COMPOSE), "--project-directory", str(ROOT), "config", *args],
                          capture_output=True, text=True, env=env, cwd=ROOT, timeout=60)


def resolved(profiles: str | None = None) -> dict:
    """The file as Compose v2 resolves it (JSON), the services of ``profiles`` (None: .env's)."""
    r = config("docker compose v2", profiles, "--format", "json")
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


@pytest.mark.parametrize("name", TOOLS)
def test_both_compose_tools_accept_the_file(name):
    r = config(name, None, "-q")
    assert r.returncode == 0, r.stderr
    assert "obsolete" not in r.stderr and "WARN" not in r.stderr.upper(), r.stderr


def test_a_plain_up_starts_sender_and_receiver_together():
    """No flags: the committed .env's COMPOSE_PROFILES (a first try on one host)."""
    assert re.search(r"^COMPOSE_PROFILES=sender,receiver,web$", (ROOT / ".env").read_text(), re.M)
    assert set(resolved()["services"]) == SENDER | {"viewer", "viewer-web"}


@pytest.mark.parametrize("profiles, services", [
    ("sender", SENDER),
    ("receiver", {"viewer"}),
    ("replay", {"replay", "segmenter", "rigger", "streamer"}),  # the recording stands in for the sensor
    ("record", {"record"}),
    ("tap", {"tap"}),
    ("taps", {"tap-foxglove", "tap-rerun"}),
    ("sender,pose", SENDER | {"pose"}),
])
def test_each_profile_starts_its_services(profiles, services):
    assert set(resolved(profiles)["services"]) == services


def _all_services() -> dict:
    return resolved("sender,receiver,web,tap,taps,replay,record,pose")["services"]


def test_every_service_is_read_only_healthchecked_and_keeps_state_in_the_data_volume():
    for name, svc in _all_services().items():
        assert svc.get("read_only") is True, name
        assert svc.get("tmpfs") == ["/tmp"], name
        assert svc["healthcheck"]["test"][:2] == ["CMD", "env"], name
        mounts = [(v["type"], v.get("source"), v["target"]) for v in svc["volumes"]]
        assert mounts == [("volume", "data", "/data")], (name, mounts)
        assert svc["image"] == f"bodycast-{svc['build']['target']}:latest", name


def _stages() -> dict[str, list[str]]:
    """Dockerfile stage name -> its instruction lines."""
    stages, cur = {}, None
    for line in (ROOT / "Dockerfile").read_text().splitlines():
        m = re.match(r"FROM \S+ AS (\S+)", line)
        if m:
            cur = stages.setdefault(m.group(1), [])
        elif cur is not None and line and not line.startswith("#"):
            cur.append(line)
    return stages


def test_every_image_runs_as_the_bodycast_user_not_root():
    stages = _stages()
    targets = {svc["build"]["target"] for svc in _all_services().values()}
    for t in targets:
        assert t in stages, f"compose builds target {t}, which the Dockerfile lacks"
        assert stages[t][-1] == "USER 10001:10001", f"image {t} does not end as the bodycast user"


#: import name -> distribution, where they differ
DIST = {"cv2": "opencv-contrib-python-headless", "zmq": "pyzmq", "vtkmodules": "vtk", "rerun": "rerun-sdk",
        "foxglove": "foxglove-sdk", "pyk4a": "pyk4a-bundle"}
#: what each image installs (Dockerfile), beyond the base's Python
IMAGE_REQUIREMENTS = {"core": ["core"], "sensor": ["core", "sensor"], "rigger": ["core", "rigger"],
                      "viewer": ["core", "viewer"], "taps": ["core", "taps"]}
#: what the sensor image need not hold: the camera SDKs run in the device image (bodycast.cli DEVICE_SOURCES)
DEVICE_ONLY = {"pyk4a", "pyrealsense2", "pykinect2"}
#: packages a command imports only behind a flag: (command, package) -> the flag (the Prometheus
#: tap runs in the core image; tests/e2e runs it there)
BEHIND_FLAG = {("tap", "foxglove"): ("--foxglove",), ("tap", "rerun"): ("--rerun", "--rerun-save", "--rerun-connect")}


def _pins(path) -> set[str]:
    return {re.split(r"[=<>]", line)[0].strip().lower().replace("_", "-") for line in path.read_text().splitlines()
            if line.strip() and not line.startswith(("#", "-r"))}


def _starts(command: list[str]) -> list[str]:
    from bodycast.cli import COMMANDS
    mod = COMMANDS[command[0]][0]
    if mod.startswith("services."):  # a service: every module of its folder (lazy imports too)
        folder = ROOT / "services" / mod.split(".")[1]
        return [".".join(p.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__") for p in folder.rglob("*.py")]
    return [mod]


def test_each_image_holds_every_package_its_services_import():
    for name, svc in _all_services().items():
        target = svc["build"]["target"]
        if target == "device":  # requirements-device.txt: the whole environment, pinned (test_device_env)
            continue
        have = set().union(*(_pins(ROOT / "requirements" / f"{r}.txt") for r in IMAGE_REQUIREMENTS[target]))
        cmd = svc["command"]
        need = third_party([*_starts(cmd), "bodycast.cli.health"]) - DEVICE_ONLY
        need = {m for m in need if not ((cmd[0], m) in BEHIND_FLAG and not set(cmd) & set(BEHIND_FLAG[cmd[0], m]))}
        missing = {m for m in need if DIST.get(m, m).lower().replace("_", "-") not in have}
        assert not missing, f"{name} (image {target}) imports {sorted(missing)}, which its image lacks"


def test_the_requirements_file_is_the_union_of_the_image_files():
    listed = re.findall(r"^-r (requirements/\S+\.txt)$", (ROOT / "requirements.txt").read_text(), re.M)
    assert sorted(listed) == sorted(f"requirements/{p.name}" for p in (ROOT / "requirements").glob("*.txt"))
