"""A ``BODYCAST_PORT_OFFSET`` whose ports are free now, for benchmarks that start whole pipelines.

Several benchmarks, tests and people may run pipelines on one host at once; a random offset
alone collides now and then (a child then dies with "Address already in use"). :func:`free_offset`
draws offsets until every registry port at that offset (topics, second paths, health and control
endpoints) can be bound on loopback; a clash that still happens in the moment between the check
and the children binding is :class:`PortClash`, which :func:`with_free_offset` retries.
"""
from __future__ import annotations

import random
import socket

from bodycast import registry

# offsets keep every port under the ephemeral range (32768+, where the kernel picks client ports)
LOW, HIGH, STEP = 1000, 26000, 300


class PortClash(RuntimeError):
    """A pipeline's process could not bind its ports (another system took them first)."""


def ports_at(offset: int) -> list[int]:
    """Every port a pipeline binds at ``offset``."""
    reg = registry.load()
    ports = [t.port for t in reg.topics.values()] + [t.alt_port for t in reg.topics.values() if t.alt_port]
    ports += [int(v) for s in reg.services.values() for k, v in s.items() if k.endswith("_port")]
    return sorted(p + offset for p in ports)


def _free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def free_offset(tries: int = 50, rng: random.Random | None = None) -> int:
    """An offset (``LOW``..``HIGH``) at which every pipeline port is free at this moment."""
    rng = rng or random.Random()
    for _ in range(tries):
        off = rng.randrange(LOW, HIGH, STEP)
        if all(_free(p) for p in ports_at(off)):
            return off
    raise PortClash(f"no free port offset found in {tries} tries")


def with_free_offset(fn, offset: int | None = None, attempts: int = 3):
    """``fn(offset)``, at ``offset`` or a free one, again at a new free one after a PortClash."""
    for k in range(attempts):
        try:
            return fn(offset if offset is not None and k == 0 else free_offset())
        except PortClash:
            if k == attempts - 1:
                raise
