"""The two-namespace link of the netns tests: :mod:`benchmarks.lib.netem` (the shaped veth pair, or the
user-space TUN emulator on kernels without ``sch_netem``) and :mod:`benchmarks.link` (the whole
stream over it), where ``bodycast bench link`` uses them too; this module only names them for the
tests and gives the skip."""
from __future__ import annotations

import pytest

from benchmarks.link import run_link, summarise
from benchmarks.lib.netem import TwoHosts, can_make_namespaces

__all__ = ["run_link", "summarise", "TwoHosts", "can_make_namespaces", "skip_without_namespaces"]


def skip_without_namespaces() -> None:
    why = can_make_namespaces()
    if why:
        pytest.skip(f"two-host test needs network namespaces: {why}")
