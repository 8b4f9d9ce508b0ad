"""The topic registry (schemas/topics.toml): endpoints, rates, latching, size limits.

Read once per process. Endpoint resolution lets one file serve loopback, compose networks and
two hosts: a publisher binds ``tcp://{BODYCAST_BIND}:{port}`` and a subscriber connects to
``tcp://{BODYCAST_HOST_<PUBLISHER>}:{port}`` (both default to 127.0.0.1). ``BODYCAST_PORT_OFFSET``
shifts every port, so tests and parallel systems on one host never collide.
"""
from __future__ import annotations

import functools
import os
import tomllib
from dataclasses import dataclass

from .paths import schemas_dir


@dataclass(frozen=True)
class Topic:
    name: str
    schema: str
    publisher: str
    rate_hz: float
    latched: bool
    port: int
    max_bytes: int
    doc: str = ""
    alt_port: int = 0  # a second endpoint carrying the same frames (0 = none)

    @property
    def endpoint(self) -> str:
        """The default endpoint, as written in the registry (loopback)."""
        return f"tcp://127.0.0.1:{self.port}"


@dataclass(frozen=True)
class Registry:
    topics: dict[str, Topic]
    services: dict[str, dict]

    def topic(self, name: str) -> Topic:
        try:
            return self.topics[name]
        except KeyError:
            raise KeyError(f"unknown topic {name!r}; known: {', '.join(sorted(self.topics))}") from None

    def published_by(self, service: str) -> list[Topic]:
        return [t for t in self.topics.values() if t.publisher == service]


@functools.cache
def load(path: str | None = None) -> Registry:
    p = path or str(schemas_dir() / "topics.toml")
    with open(p, "rb") as f:
        raw = tomllib.load(f)
    topics = {name: Topic(name=name, **spec) for name, spec in raw.get("topics", {}).items()}
    return Registry(topics=topics, services=raw.get("services", {}))


def port_offset() -> int:
    return int(os.environ.get("BODYCAST_PORT_OFFSET", "0"))


def bind_endpoint(topic: Topic) -> str:
    host = os.environ.get("BODYCAST_BIND", "127.0.0.1")
    return f"tcp://{host}:{topic.port + port_offset()}"


def connect_endpoint(topic: Topic) -> str:
    host = os.environ.get(f"BODYCAST_HOST_{topic.publisher.upper()}", os.environ.get("BODYCAST_HOST", "127.0.0.1"))
    return f"tcp://{host}:{topic.port + port_offset()}"


def health_endpoint(service: str, bind: bool = False) -> str:
    reg = load()
    port = int(reg.services[service]["health_port"]) + port_offset()
    if bind:
        host = os.environ.get("BODYCAST_HEALTH_BIND", "127.0.0.1")
    else:
        host = os.environ.get(f"BODYCAST_HOST_{service.upper()}", os.environ.get("BODYCAST_HOST", "127.0.0.1"))
    return f"tcp://{host}:{port}"
