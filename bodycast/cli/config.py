"""``bodycast config SERVICE``: the service's settings table (what each service README holds)."""
from __future__ import annotations

import importlib

from bodycast.config import markdown_table

SERVICES = ("sensor", "segmenter", "rigger", "streamer", "relay", "viewer", "pose", "vmc")


def add_arguments(p):
    p.add_argument("service", choices=SERVICES)


def settings_of(service: str):
    return importlib.import_module(f"services.{service}.main").SETTINGS


def run(args) -> int:
    print(markdown_table(settings_of(args.service)))
    return 0
