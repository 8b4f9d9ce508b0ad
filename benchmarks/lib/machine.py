"""The machine a figure was measured on: how busy it was (every benchmark), and for the report
its CPU, memory, OS, library versions and the commit.

Every benchmark's result carries :func:`load` (:func:`benchmarks.lib.output.emit` adds it), so a
figure measured beside other work says so under one key, ``load_avg_1m``; a benchmark that runs
several times records it per run the same way.
"""
from __future__ import annotations

import os
import platform
import subprocess
from importlib import metadata
from pathlib import Path

from bodycast import paths

#: the libraries whose speed shows in the figures (codecs, bus, geometry, the renderers)
VERSIONED = ("numpy", "pyzmq", "msgpack", "zstandard", "DracoPy", "open3d", "numba", "vtk", "opencv-contrib-python-headless")


def load() -> dict:
    """{"cpus": logical CPUs, "load_avg_1m": the 1-minute load average (runnable processes,
    this benchmark's own included), 2 decimals}."""
    return {"cpus": os.cpu_count(), "load_avg_1m": round(os.getloadavg()[0], 2)}


def versions() -> dict:
    """{distribution: installed version, or None when it is not installed} for :data:`VERSIONED`."""
    out = {}
    for name in VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def machine() -> dict:
    """:func:`load`, the CPU model (/proc/cpuinfo), memory (GiB), OS, Python and :func:`versions`."""
    model, mem_kb = platform.processor() or "unknown", None
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                mem_kb = int(line.split()[1])
    except OSError:  # not Linux: the platform's own answer, memory unknown
        pass
    return {**load(), "cpu_model": model, "memory_gib": round(mem_kb / 2**20, 1) if mem_kb else None,
            "os": platform.platform(), "python": platform.python_version(), "versions": versions()}


def commit() -> dict:
    """``git rev-parse HEAD`` of the checkout and whether the tree has uncommitted changes (None
    each outside a git checkout)."""
    def git(*a):
        return subprocess.run(["git", *a], cwd=paths.ROOT, capture_output=True, text=True, timeout=30)
    try:
        head = git("rev-parse", "HEAD")
        if head.returncode != 0:
            return {"commit": None, "dirty": None}
        return {"commit": head.stdout.strip(), "dirty": bool(git("status", "--porcelain").stdout.strip())}
    except (OSError, subprocess.TimeoutExpired):
        return {"commit": None, "dirty": None}
