"""The web page's HTTP routes (GET only), answered in the WebSocket server's handshake hook, after
the :class:`.access.Access` policy has let the request in:

* ``/`` the page (``static/index.html``); ``/static/NAME`` the page's modules; ``/three/...``
  three.js from Debian's libjs-three (:data:`THREE`: ``build/`` and ``examples/jsm/`` only), so
  the page works offline on a LAN;
* ``/config.json`` (:func:`.page.config`), ``/room.json`` (:func:`.page.room_json`),
  ``/model.glb`` the current body model (:func:`.model_glb.glb_bytes`, built once per scan);
  ``/latency.json?since=T`` the latency samples (ms, :meth:`.latency.Latency.samples`) of the
  poses whose frames reached the viewer after ``T`` (time.monotonic seconds: ``bodycast bench
  web`` reads them);
* ``/ws`` goes on to the WebSocket (:mod:`.pose_socket`).

A file is served only from inside its folder: no '..', no hidden names, its resolved path (links
followed, as Debian's ``build/`` has them) under the folder. Everything else is 404.
"""
from __future__ import annotations

import asyncio
import email.utils
import http
import json
import logging
import mimetypes
import re
import threading
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

from websockets.datastructures import Headers
from websockets.http11 import Response

from .access import PUBLIC, WEBSOCKET, Access
from .latency import Latency

log = logging.getLogger("bodycast.viewer")

STATIC = Path(__file__).resolve().parent / "static"
THREE = Path("/usr/share/javascript/three")
THREE_ALLOWED = ("build/", "examples/jsm/")
CONTENT_TYPES = {".js": "text/javascript", ".html": "text/html", ".css": "text/css", ".json": "application/json"}
CSP = "default-src 'self'; img-src 'self' blob: data:; connect-src 'self'; style-src 'self' 'unsafe-inline'"
NO_MODEL = b"no body model yet\n"


@dataclass
class Served:
    """What the routes serve that changes at run time (set and read on the server's loop thread):
    ``config_json`` (/config.json), ``room_json`` (/room.json; None before the first model),
    ``glb`` (a future of :func:`.model_glb.glb_bytes`'s (bytes, scan id); None before the first
    model)."""
    config_json: bytes
    room_json: bytes | None = None
    glb: "asyncio.Future | None" = None


class Routes:
    """The server's ``process_request`` hook: ``access`` decides who may, ``served`` and
    ``latency`` are what the JSON and the model come from, ``static_dir`` / ``three_dir`` the
    file folders, ``secure``: the server speaks TLS (the cookie is then Secure)."""

    def __init__(self, access: Access, served: Served, latency: Latency, static_dir: Path = STATIC,
                 three_dir: Path = THREE, secure: bool = False):
        self.access = access
        self.served = served
        self.latency = latency
        self.static_dir = Path(static_dir)
        self.three_dir = Path(three_dir)
        self.secure = secure
        self._lock = threading.Lock()
        self._http: Counter = Counter()  # answered requests by name ("code" for the public files)
        self._refused: Counter = Counter()  # by reason (access.Access.refusal)

    def counts(self) -> tuple[dict, dict]:
        """(requests answered by name, requests refused by reason), from any thread."""
        with self._lock:
            return dict(self._http), dict(self._refused)

    def _count(self, counter: Counter, key: str) -> None:
        with self._lock:
            counter[key] += 1

    async def __call__(self, connection, request) -> Response | None:
        """The response to ``request`` (websockets' Request; ``connection``, its ServerConnection, is
        not needed), or None for a WebSocket handshake to go on."""
        refused = self.access.refusal(request.path, request.headers)
        if refused is not None:
            reason, status = refused
            self._count(self._refused, reason)
            return response(status, b"token required\n" if status == 401 else b"refused\n", "text/plain")
        url = urlsplit(request.path)
        if url.path == WEBSOCKET:
            self._count(self._http, "ws")
            return None
        try:
            r = await self._route(url.path, url.query)
        except OSError:  # (a file that went away as it was read)
            r = None
        if r is None:
            self._count(self._http, "not_found")
            return response(404, b"not found\n", "text/plain")
        name = "code" if url.path.startswith(PUBLIC) else (url.path.rsplit("/", 1)[-1] or "index.html")
        self._count(self._http, name)
        return r

    async def _route(self, path: str, query: str) -> Response | None:
        if path in ("/", "/index.html"):
            r = response(200, (self.static_dir / "index.html").read_bytes(), "text/html; charset=utf-8")
            cookie = self.access.cookie(query, self.secure)
            if cookie is not None:
                r.headers["Set-Cookie"] = cookie
            return r
        if path.startswith("/static/"):
            return file_response(served_file(self.static_dir, path[len("/static/"):], flat=True))
        if path.startswith("/three/"):
            rel = path[len("/three/"):]
            if not (rel.startswith(THREE_ALLOWED) and rel.endswith(".js")):
                return None
            # Debian's files change with the package only: a day in the browser's cache
            return file_response(served_file(self.three_dir, rel), cache="max-age=86400")
        if path == "/config.json":
            return response(200, self.served.config_json, "application/json")
        if path == "/latency.json":
            try:
                since = float(parse_qs(query).get("since", ["0"])[0])
            except ValueError:
                return response(400, b"since: a number (time.monotonic seconds)\n", "text/plain")
            return response(200, json.dumps(self.latency.samples(since)).encode(), "application/json")
        if path == "/room.json":
            room = self.served.room_json
            return response(503, NO_MODEL, "text/plain") if room is None else response(200, room, "application/json")
        if path == "/model.glb":
            if self.served.glb is None:
                return response(503, NO_MODEL, "text/plain")
            try:
                glb, scan_id = await asyncio.shield(self.served.glb)
            except Exception as e:  # (the viewer checked the model; a writer failure is ours)
                log.warning("web: cannot write the body model as glTF: %s: %s", type(e).__name__, e)
                return response(500, b"cannot write the body model\n", "text/plain")
            r = response(200, glb, "model/gltf-binary")
            r.headers["X-Scan-Id"] = str(scan_id)
            return r
        return None


def served_file(root: Path, rel: str, flat: bool = False) -> Path | None:
    """The file ``rel`` under ``root`` (``flat``: no sub-folders), or None: no '..', no hidden
    names, only ``[A-Za-z0-9_./-]``, and the resolved path (symbolic links followed) stays inside it."""
    if not rel or (flat and "/" in rel) or any(p in ("", ".", "..") or p.startswith(".") for p in rel.split("/")):
        return None
    if not re.fullmatch(r"[A-Za-z0-9_./-]+", rel):
        return None
    base = root.resolve()
    f = (root / rel).resolve()
    if not (f.is_file() and (base in f.parents or f.parent == base)):
        return None
    return f


def file_response(f: Path | None, cache: str = "no-store") -> Response | None:
    """200 with the file ``f``, its content type and ``cache`` (Cache-Control); None for None."""
    if f is None:
        return None
    ctype = CONTENT_TYPES.get(f.suffix, mimetypes.guess_type(f.name)[0] or "application/octet-stream")
    return response(200, f.read_bytes(), ctype + ("; charset=utf-8" if ctype.startswith("text/") else ""), cache)


def response(status: int, body: bytes, ctype: str, cache: str = "no-store") -> Response:
    """An HTTP response that closes the connection, has one Cache-Control (``cache``), and keeps a
    browser from sniffing types, sending referrers or (for HTML) loading anything but this
    server's own files."""
    # (websockets' Headers appends on assignment: a header set after this would be a second one)
    headers = Headers([("Date", email.utils.formatdate(usegmt=True)), ("Connection", "close"),
                       ("Content-Length", str(len(body))), ("Content-Type", ctype),
                       ("Cache-Control", cache), ("X-Content-Type-Options", "nosniff"),
                       ("Referrer-Policy", "no-referrer")])
    if ctype.startswith("text/html"):
        headers["Content-Security-Policy"] = CSP
    return Response(status, http.HTTPStatus(status).phrase, headers, body)
