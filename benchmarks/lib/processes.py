"""The processes of a loopback benchmark: every stage its own ``python -m ...`` child on this host.

Children run from the repository root with it on ``PYTHONPATH`` (so ``bodycast``, ``services`` and
``benchmarks.lib.probe`` import from this checkout) and their own ``BODYCAST_PORT_OFFSET``, so a
benchmark never collides with a running pipeline or with another benchmark.
"""
from __future__ import annotations

import os
import subprocess
import sys

from bodycast import paths

PY = sys.executable


def loopback_env(port_offset: int) -> dict:
    """This process's environment with ``BODYCAST_PORT_OFFSET`` set, the checkout on PYTHONPATH and
    the children's log level at ``warning`` unless one is set."""
    e = dict(os.environ)
    e["BODYCAST_PORT_OFFSET"] = str(port_offset)
    e["PYTHONPATH"] = str(paths.ROOT) + os.pathsep + e.get("PYTHONPATH", "")
    e.setdefault("BODYCAST_LOG_LEVEL", "warning")
    return e


def spawn(args: list[str], env: dict, **kw) -> subprocess.Popen:
    """``python ARGS`` in the repository root (``args`` e.g. ``["-m", "bodycast.cli", "streamer"]``)."""
    return subprocess.Popen([PY, *args], env=env, cwd=str(paths.ROOT), **kw)


def stop(p: subprocess.Popen, timeout: float = 5.0) -> None:
    """SIGTERM, then SIGKILL after ``timeout`` seconds; waits for the child either way."""
    if p.poll() is None:
        p.terminate()
        try:
            p.wait(timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
