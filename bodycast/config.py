"""Service configuration: environment variables ``BODYCAST_<NAME>``, overridden by CLI flags.

Each service declares a list of :class:`Setting`; :func:`add_flags` turns them into argparse
flags and :func:`load` resolves them (flag > env > default). Each service README holds the
table :func:`markdown_table` prints (``bodycast config SERVICE``); a test keeps them in step.
"""
from __future__ import annotations

import argparse
import os
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any, Callable


@dataclass(frozen=True)
class Setting:
    name: str  # python name; env BODYCAST_<NAME>, flag --name-with-dashes
    default: Any
    doc: str
    type: Callable = str

    @property
    def env(self) -> str:
        return f"BODYCAST_{self.name.upper()}"

    @property
    def flag(self) -> str:
        return "--" + self.name.replace("_", "-")


def _parse(s: Setting, raw: str):
    if s.type is bool:
        v = raw.strip().lower()
        if v in ("1", "true", "yes", "on"):
            return True
        if v in ("0", "false", "no", "off", ""):
            return False
        raise ValueError(f"{s.env}={raw!r}: expected true/false")
    try:
        return s.type(raw)
    except ValueError as e:
        raise ValueError(f"{s.env}={raw!r}: {e}") from None


def add_flags(parser: argparse.ArgumentParser, settings: list[Setting]) -> None:
    for s in settings:
        if s.type is bool:
            parser.add_argument(s.flag, dest=s.name, default=None, action=argparse.BooleanOptionalAction,
                                help=f"{s.doc} (env {s.env}, default {s.default})")
        else:
            parser.add_argument(s.flag, dest=s.name, default=None, type=str,
                                help=f"{s.doc} (env {s.env}, default {s.default})")


def load(settings: list[Setting], args: argparse.Namespace | None = None, env=None) -> SimpleNamespace:
    env = os.environ if env is None else env
    out = {}
    for s in settings:
        v = getattr(args, s.name, None) if args is not None else None
        if v is not None:
            out[s.name] = v if isinstance(v, bool) else _parse(s, v)
        elif s.env in env:
            out[s.name] = _parse(s, env[s.env])
        else:
            out[s.name] = s.default
    return SimpleNamespace(**out)


def markdown_table(settings: list[Setting]) -> str:
    rows = ["| variable | flag | default | meaning |", "| --- | --- | --- | --- |"]
    for s in settings:
        rows.append(f"| `{s.env}` | `{s.flag}` | `{s.default}` | {s.doc} |")
    return "\n".join(rows)


# Settings every service understands (the bus and health endpoints; see bodycast.registry).
COMMON = [
    Setting("bind", "127.0.0.1", "address publishers bind on (0.0.0.0 inside containers)"),
    Setting("host", "127.0.0.1", "host to reach other services' topics on (BODYCAST_HOST_<SERVICE> per service)"),
    Setting("port_offset", 0, "added to every registry port (parallel systems on one host)", int),
    Setting("log_level", "info", "debug, info, warning or error"),
]
