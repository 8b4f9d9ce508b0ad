"""Test helpers for the web page's server (services/viewer/web/): a started server, HTTP GETs and
WebSocket sessions, all over real sockets on loopback."""
from __future__ import annotations

import asyncio
import contextlib
import time
import urllib.error
import urllib.request


@contextlib.contextmanager
def serving(**kw):
    """A :class:`WebServer` on a free loopback port (``kw``: its settings), started; closed after."""
    from services.viewer.web.server import WebServer
    s = WebServer(0, **kw)
    s.start()
    try:
        yield s
    finally:
        s.close()


def get(url: str, headers: dict | None = None, context=None):
    """GET ``url``: (status, headers (an email.message.Message: ``get_all`` for repeated ones), body)."""
    req = urllib.request.Request(url, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=10, context=context) as r:
            return r.status, r.headers, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.headers, e.read()


async def _session(url: str, sends, headers, wait_s: float) -> list:
    from websockets.asyncio.client import connect
    got = []
    async with connect(url, compression=None, additional_headers=headers) as ws:
        for m in sends:
            await ws.send(m)
        end = time.monotonic() + wait_s
        while time.monotonic() < end:
            try:
                got.append(await asyncio.wait_for(ws.recv(), max(0.01, end - time.monotonic())))
            except Exception:  # (the wait ran out, or the server closed the socket)
                break
    return got


def ws_session(url: str, sends=(), headers: dict | None = None, wait_s: float = 0.3) -> list:
    """Open a WebSocket to ``url``, send ``sends``, and return what came in ``wait_s`` (or until the
    server closed it). Raises websockets' InvalidStatus when the handshake is refused."""
    return asyncio.run(_session(url, sends, headers, wait_s))


def until(predicate, timeout_s: float = 10.0) -> bool:
    """Poll ``predicate()`` until true (True) or ``timeout_s`` (False); for what the server does on
    its own thread. The timeout is slack for a busy machine, never a figure under test."""
    end = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > end:
            return False
        time.sleep(0.02)
    return True
