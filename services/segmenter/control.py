"""The segmenter's control endpoint: ZeroMQ REQ/REP, JSON both ways.

Request ``{"cmd": "front" | "back" | "reset" | "status"}``; reply ``{"ok": bool, ...}`` (see
:meth:`services.segmenter.pipeline.Segmenter.command`). The port is the registry's
``[services.segmenter] control_port`` (+ ``BODYCAST_PORT_OFFSET``); the service binds on
``BODYCAST_HEALTH_BIND`` (127.0.0.1), clients connect to ``BODYCAST_HOST_SEGMENTER`` or
``BODYCAST_HOST`` (127.0.0.1), like the health endpoint.
"""
from __future__ import annotations

import json
import os

import zmq

from bodycast import registry

COMMANDS = ("front", "back", "reset", "status")


def endpoint(bind: bool = False) -> str:
    port = int(registry.load().services["segmenter"]["control_port"]) + registry.port_offset()
    if bind:
        host = os.environ.get("BODYCAST_HEALTH_BIND", "127.0.0.1")
    else:
        host = os.environ.get("BODYCAST_HOST_SEGMENTER", os.environ.get("BODYCAST_HOST", "127.0.0.1"))
    return f"tcp://{host}:{port}"


def parse(raw: bytes) -> str | None:
    """The command of a request, None when it is not one."""
    try:
        d = json.loads(raw)
    except (ValueError, UnicodeDecodeError):
        return None
    cmd = d.get("cmd") if isinstance(d, dict) else None
    return cmd if isinstance(cmd, str) else None


def request(cmd: str, timeout_s: float = 3.0, ctx: zmq.Context | None = None) -> dict | None:
    """Send one command to the running segmenter; its reply, or None when it does not answer."""
    ctx = ctx or zmq.Context.instance()
    s = ctx.socket(zmq.REQ)
    s.setsockopt(zmq.LINGER, 0)
    try:
        s.connect(endpoint())
        s.send(json.dumps({"cmd": cmd}).encode())
        if s.poll(int(timeout_s * 1000)):
            return json.loads(s.recv())
        return None
    finally:
        s.close()
