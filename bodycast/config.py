"""Service configuration: environment variables, overridden by CLI flags.

Each service declares its settings once, namespaced by the service (:func:`scoped`): setting
``source`` of the sensor is ``BODYCAST_SENSOR_SOURCE`` and ``--source``, so one name never means
two things in two services. The settings every service shares (:data:`COMMON`: bind address,
hosts, port offset, log level) have no service in their name (``BODYCAST_BIND``). Allowed values
are declared with the setting (``choices``) and checked on load, the default included.
:func:`add_flags` turns settings into argparse flags and :func:`load` resolves them
(flag > env > default). Each service README holds the table :func:`markdown_table` prints
(``bodycast config SERVICE``); a test keeps them in step.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any, Callable


@dataclass(frozen=True)
class Setting:
    name: str  # python name; env BODYCAST_[<SCOPE>_]<NAME>, flag --name-with-dashes
    default: Any
    doc: str
    type: Callable = str
    choices: tuple = ()  # allowed values (empty: any value of the type)
    scope: str = ""  # the service that owns the setting; empty for COMMON

    @property
    def env(self) -> str:
        prefix = f"{self.scope.upper()}_" if self.scope else ""
        return f"BODYCAST_{prefix}{self.name.upper()}"

    @property
    def flag(self) -> str:
        return "--" + self.name.replace("_", "-")


def scoped(service: str, settings: list[Setting]) -> list[Setting]:
    """The same settings owned by ``service`` (their variables become BODYCAST_<SERVICE>_<NAME>)."""
    return [dataclasses.replace(s, scope=service) for s in settings]


def _check(s: Setting, value, source: str):
    if s.choices and value not in s.choices:
        raise ValueError(f"{source}={value!r}: choose from {', '.join(map(str, s.choices))}")
    return value


def boolean(raw: str) -> bool:
    """'1'/'true'/'yes'/'on' -> True, '0'/'false'/'no'/'off'/'' -> False (any case); else ValueError
    (argparse turns it into a usage error when used as a ``type``)."""
    v = raw.strip().lower()
    if v in ("1", "true", "yes", "on"):
        return True
    if v in ("0", "false", "no", "off", ""):
        return False
    raise ValueError(f"{raw!r}: expected true/false")


def _parse(s: Setting, raw: str):
    if s.type is bool:
        try:
            return boolean(raw)
        except ValueError:
            raise ValueError(f"{s.env}={raw!r}: expected true/false") from None
    try:
        return s.type(raw)
    except ValueError as e:
        raise ValueError(f"{s.env}={raw!r}: {e}") from None


def add_flags(parser: argparse.ArgumentParser, settings: list[Setting]) -> None:
    for s in settings:
        allowed = f"; one of {', '.join(map(str, s.choices))}" if s.choices else ""
        if s.type is bool:
            parser.add_argument(s.flag, dest=s.name, default=None, action=argparse.BooleanOptionalAction,
                                help=f"{s.doc} (env {s.env}, default {s.default})")
        else:
            parser.add_argument(s.flag, dest=s.name, default=None, type=str,
                                help=f"{s.doc} (env {s.env}, default {s.default}{allowed})")


def load(settings: list[Setting], args: argparse.Namespace | None = None, env=None) -> SimpleNamespace:
    env = os.environ if env is None else env
    out = {}
    for s in settings:
        v = getattr(args, s.name, None) if args is not None else None
        if v is not None:
            out[s.name] = _check(s, v if isinstance(v, bool) else _parse(s, v), s.flag)
        elif s.env in env:
            out[s.name] = _check(s, _parse(s, env[s.env]), s.env)
        else:
            out[s.name] = _check(s, s.default, f"default of {s.env}")
    return SimpleNamespace(**out)


def markdown_table(settings: list[Setting]) -> str:
    rows = ["| variable | flag | default | meaning |", "| --- | --- | --- | --- |"]
    for s in settings:
        allowed = f" (one of {', '.join(f'`{c}`' for c in s.choices)})" if s.choices else ""
        rows.append(f"| `{s.env}` | `{s.flag}` | `{s.default}` | {s.doc}{allowed} |")
    return "\n".join(rows)


# Settings every service understands (the bus and health endpoints; see bodycast.registry).
COMMON = [
    Setting("bind", "127.0.0.1", "address publishers bind on (0.0.0.0 inside containers)"),
    Setting("host", "127.0.0.1", "host to reach other services' topics on (BODYCAST_HOST_<SERVICE> per service)"),
    Setting("port_offset", 0, "added to every registry port (parallel systems on one host)", int),
    Setting("log_level", "info", "debug, info, warning or error"),
]


def settings_from(cls, docs: dict[str, str], choices: dict[str, tuple] | None = None) -> list[Setting]:
    """One Setting per field of the dataclass ``cls`` named in ``docs`` (in that order), with the
    field's default and that default's type: a knob's default is written once, in its dataclass."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    out = []
    for name, doc in docs.items():
        default = fields[name].default
        if default is dataclasses.MISSING:
            raise TypeError(f"{cls.__name__}.{name} has no plain default to declare a setting from")
        out.append(Setting(name, default, doc, type(default), tuple((choices or {}).get(name, ()))))
    return out


def fill(cls, cfg, **extra):
    """``cls(**fields)`` from the settings in ``cfg`` named like ``cls``'s fields, plus ``extra``."""
    kw = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cls) if hasattr(cfg, f.name)}
    kw.update(extra)
    return cls(**kw)
