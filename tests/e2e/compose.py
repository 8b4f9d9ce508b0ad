"""Two compose projects ("hosts") on this Docker Engine, driven from the outside: the helpers the
container end-to-end test (test_two_hosts.py) uses. Real ``docker compose`` / ``docker-compose``
calls, real containers; nothing here is mocked."""
from __future__ import annotations

import json
import os
import shlex
import shutil
import subprocess
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def compose_command() -> list[str]:
    """``BODYCAST_COMPOSE`` (e.g. ``docker-compose``), else the v2 plugin when it answers, else 1.29."""
    if os.environ.get("BODYCAST_COMPOSE"):
        return shlex.split(os.environ["BODYCAST_COMPOSE"])
    if subprocess.run(["docker", "compose", "version"], capture_output=True).returncode == 0:
        return ["docker", "compose"]
    if shutil.which("docker-compose"):
        return ["docker-compose"]
    raise RuntimeError("neither `docker compose` nor docker-compose is installed")


def docker(*args, timeout=120, check=True) -> subprocess.CompletedProcess:
    r = subprocess.run(["docker", *args], capture_output=True, text=True, timeout=timeout)
    if check and r.returncode != 0:
        raise RuntimeError(f"docker {' '.join(args[:3])} ... -> {r.returncode}: {r.stderr[-1500:]}")
    return r


def log(msg: str) -> None:
    print(f"[e2e {time.strftime('%H:%M:%S')}] {msg}", flush=True)


class Project:
    """One compose project: ``name``, the profiles it runs (None: the committed .env's), the
    environment it is started with, the compose tool (``cmd``; default :func:`compose_command`)."""

    def __init__(self, name: str, profiles: list[str] | None, env: dict[str, str], cmd: list[str] | None = None):
        self.name, self.profiles = name, profiles
        self.env = {k: v for k, v in os.environ.items() if not k.startswith(("COMPOSE_", "BODYCAST_"))}
        self.env.update({"COMPOSE_PROFILES": ",".join(profiles)} if profiles is not None else {}, **env)
        self.cmd = [*(cmd or compose_command()), "-p", name]

    def run(self, *args, timeout=300, check=True) -> subprocess.CompletedProcess:
        r = subprocess.run([*self.cmd, *args], capture_output=True, text=True, env=self.env, cwd=ROOT,
                           timeout=timeout)
        if check and r.returncode != 0:
            raise RuntimeError(f"{' '.join(self.cmd[-4:])} {' '.join(args)} -> {r.returncode}: {r.stderr[-2000:]}")
        return r

    def up(self, *services: str) -> None:
        self.run("up", "-d", "--no-build", *services)

    def container(self, service: str) -> str:
        """The container id of ``service`` (running or exited)."""
        r = docker("ps", "-aq", "--filter", f"label=com.docker.compose.project={self.name}",
                   "--filter", f"label=com.docker.compose.service={service}")
        ids = r.stdout.split()
        if not ids:
            raise RuntimeError(f"{self.name}: no container for {service}")
        return ids[0]

    def health(self, service: str) -> str:
        """Docker's health status: starting, healthy, unhealthy (or 'exited', 'none')."""
        fmt = "{{if .State.Health}}{{.State.Health.Status}}{{else}}none{{end}} {{.State.Status}}"
        h, state = docker("inspect", "-f", fmt, self.container(service)).stdout.split()
        return h if state == "running" else state

    def status(self, service: str, name: str | None = None) -> dict:
        """``bodycast health NAME --json`` inside the container ({} when it does not answer)."""
        name = name or service
        r = docker("exec", self.container(service), "env", f"BODYCAST_HOST_{name.upper()}=127.0.0.1",
                   "bodycast", "health", name, "--json", check=False, timeout=30)
        try:
            return json.loads(r.stdout) if r.stdout.strip() else {}
        except json.JSONDecodeError:
            return {}

    def network(self) -> str:
        return f"{self.name}_default"

    def logs(self, path: Path) -> None:
        path.write_text(self.run("logs", "--no-color", check=False, timeout=60).stdout)

    def down(self) -> None:
        self.run("down", "-v", "--remove-orphans", "--timeout", "5", check=False, timeout=120)

    def leftovers(self) -> list[str]:
        """Containers, networks and volumes of this project still on the engine."""
        f = ["--filter", f"label=com.docker.compose.project={self.name}"]
        out = [f"container {c}" for c in docker("ps", "-aq", *f).stdout.split()]
        out += [f"network {n}" for n in docker("network", "ls", "-q", *f).stdout.split()]
        out += [f"volume {v}" for v in docker("volume", "ls", "-q", *f).stdout.split()]
        return out


def wait_for(what: str, check, timeout_s: float, every_s: float = 1.0, on_timeout=None):
    """Poll ``check()`` until it returns something truthy (returned); RuntimeError after ``timeout_s``."""
    t0 = time.monotonic()
    while True:
        v = check()
        if v:
            return v
        if time.monotonic() - t0 > timeout_s:
            detail = on_timeout() if on_timeout else ""
            raise RuntimeError(f"timed out after {timeout_s:.0f} s waiting for {what}{': ' + detail if detail else ''}")
        time.sleep(every_s)
