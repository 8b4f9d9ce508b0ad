"""bodycast segmenter: entry point (reads config, wires the bus, loops). Work lives in sibling modules."""
from __future__ import annotations

from bodycast.config import COMMON, add_flags, load

SETTINGS = [*COMMON]


def add_arguments(p):
    add_flags(p, SETTINGS)


def run(args) -> int:
    raise SystemExit("bodycast segmenter: not built yet")
