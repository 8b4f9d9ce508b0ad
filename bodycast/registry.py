"""The topic registry (schemas/topics.toml): endpoints, rates, latching, size limits.

Read once per process. Endpoint resolution lets one file serve loopback, compose networks and
two hosts: a publisher binds ``tcp://{BODYCAST_BIND}:{port}`` and a subscriber connects to
``tcp://{BODYCAST_HOST_<PUBLISHER>}:{port}`` (both default to 127.0.0.1). ``BODYCAST_PORT_OFFSET``
shifts every port, so tests and parallel systems on one host never collide. A topic with an
``alt_port`` has a second endpoint on that port carrying the same frames (:func:`alt_endpoint`;
``two_paths`` in :mod:`bodycast.bus`).
"""
from __future__ import annotations

import dataclasses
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
    stand_in: str = ""  # a service that may publish it instead of `publisher`, same port and host
    on_demand: bool = False  # built only while a consumer subscribes (taps only watch: bodycast.latch)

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


@functools.cache
def load(path: str | None = None) -> Registry:
    p = path or str(schemas_dir() / "topics.toml")
    with open(p, "rb") as f:
        raw = tomllib.load(f)
    topics = {name: Topic(name=name, **spec) for name, spec in raw.get("topics", {}).items()}
    return Registry(topics=topics, services=raw.get("services", {}))


@dataclass(frozen=True)
class Network:
    """Where this process binds its topics and where it finds each publisher's.

    Built from the environment (:meth:`from_env`: ``BODYCAST_BIND``, ``BODYCAST_HOST``,
    ``BODYCAST_HOST_<PUBLISHER>``, ``BODYCAST_PORT_OFFSET``, ``BODYCAST_HEALTH_BIND``) and then from a
    service's resolved settings (:meth:`configured`), so a flag never has to be written back into
    ``os.environ`` to take effect."""
    bind: str = "127.0.0.1"
    host: str = "127.0.0.1"
    port_offset: int = 0
    health_bind: str = "127.0.0.1"
    hosts: tuple[tuple[str, str], ...] = ()  # (publisher service, host): per-publisher overrides

    @classmethod
    def from_env(cls, env=None) -> "Network":
        env = os.environ if env is None else env
        hosts = tuple(sorted((k[len("BODYCAST_HOST_"):].lower(), v) for k, v in env.items()
                             if k.startswith("BODYCAST_HOST_") and v))
        return cls(bind=env.get("BODYCAST_BIND", "127.0.0.1"), host=env.get("BODYCAST_HOST", "127.0.0.1"),
                   port_offset=int(env.get("BODYCAST_PORT_OFFSET", "0") or 0),
                   health_bind=env.get("BODYCAST_HEALTH_BIND", "127.0.0.1"), hosts=hosts)

    def configured(self, cfg) -> "Network":
        """The same network with ``cfg``'s ``bind``, ``host`` and ``port_offset`` where it has them
        (a service's settings: flag > env > default, already resolved)."""
        kw = {k: getattr(cfg, k) for k in ("bind", "host", "port_offset") if hasattr(cfg, k)}
        return dataclasses.replace(self, **kw)

    def host_of(self, service: str) -> str:
        """The host a publisher ``service`` is reached on (its override, else ``host``)."""
        return dict(self.hosts).get(service, self.host)


def _net(net: Network | None) -> Network:
    return net if net is not None else Network.from_env()


def port_offset(net: Network | None = None) -> int:
    return _net(net).port_offset


def bind_endpoint(topic: Topic, net: Network | None = None) -> str:
    n = _net(net)
    return f"tcp://{n.bind}:{topic.port + n.port_offset}"


def connect_endpoint(topic: Topic, net: Network | None = None) -> str:
    n = _net(net)
    return f"tcp://{n.host_of(topic.publisher)}:{topic.port + n.port_offset}"


def alt_endpoint(topic: Topic, endpoint: str) -> str:
    """``endpoint`` (``tcp://host:port``, this topic's bind or connect endpoint, offsets
    included) -> the same host on the topic's second port (``port + alt_port - topic.port``).
    ValueError for a topic without an ``alt_port``."""
    if not topic.alt_port:
        raise ValueError(f"topic {topic.name!r} has no alt_port: it has one path")
    head, port = endpoint.rsplit(":", 1)
    return f"{head}:{int(port) + topic.alt_port - topic.port}"


def service_endpoint(service: str, key: str, bind: bool = False, net: Network | None = None) -> str:
    """Endpoint of a service's own socket (``key``: ``health_port`` or ``control_port`` in the
    registry's [services] table): bound on ``health_bind`` (loopback unless configured: these
    endpoints are not for the network), reached on the service's host."""
    n = _net(net)
    port = int(load().services[service][key]) + n.port_offset
    return f"tcp://{n.health_bind if bind else n.host_of(service)}:{port}"


def health_endpoint(service: str, bind: bool = False, net: Network | None = None) -> str:
    return service_endpoint(service, "health_port", bind, net)
