"""The web page's server: HTTP for the page, its ES modules, three.js and the body model, and one
WebSocket per browser for the poses; on its own thread (an asyncio loop), fed by the viewer's loop.

Routes (GET only; one port, plain or TLS):

* ``/`` the page (``static/index.html``); ``/static/NAME`` the page's modules; ``/three/...``
  three.js from Debian's libjs-three (``/usr/share/javascript/three``: ``build/`` and
  ``examples/jsm/`` only), so the page works offline on a LAN;
* ``/config.json`` (:func:`page.config`), ``/room.json`` (:func:`page.room_json`),
  ``/model.glb`` the current body model as the skinned glTF 2.0 of :mod:`bodycast.gltf`
  (built once per scan, from the decoded ``net.scan``); ``/latency.json?since=T`` the latency
  samples (ms) of the poses whose frames reached the viewer after ``T`` (time.monotonic seconds:
  ``bodycast bench web`` reads them);
* ``/ws`` the WebSocket.

Security: the server binds loopback unless configured (``--web-bind``). With a token
(``--web-token``) the page, the JSON, the model and the WebSocket need it: as ``?token=`` (the
page then sets an HttpOnly, SameSite=Strict cookie so its own requests carry it), an
``Authorization: Bearer`` header or that cookie; the page's code and three.js are public. A
WebSocket whose ``Origin`` is not this server is refused, and so is any request whose ``Host`` is
neither an address nor one of this host's names (``hosts``: DNS rebinding). What a browser sends is checked
(:data:`UP`: known kinds, exact sizes, finite numbers, at most :data:`MAX_IN` bytes); anything else
is dropped and counted by reason (``bad_messages`` in :meth:`WebServer.stats`, in
``bodycast health viewer``), never raised into the viewer.

WebSocket protocol (binary little-endian; text frames are JSON control messages from the server):

* server -> page: POSE (:mod:`.poses`, 172 B), PING ``<BxxxIq`` (kind 5, id, server ns);
  text ``{"type": "scan", ...}`` (load this model; sent on connect and on every new scan, so a
  reconnecting page gets the model again and a new scan swaps in without a reload) and
  ``{"type": "status", ...}`` (state, banner, HUD lines, twice a second);
* page -> server: APPLIED ``<BxxxIdd`` (kind 2, pose number, received and applied, page ms),
  SHOWN ``<BxxxId`` (kind 3, pose number, first frame rendered with it), STATS ``<BBxxIff`` (kind 4,
  XR presenting, frames rendered, fps, spare), PONG ``<BxxxId`` (kind 6, ping id, page ms).

Latest wins: each browser has one pose slot; a pose waits there while :data:`WINDOW` poses are
unacknowledged and a newer one replaces it (``superseded``), so a browser that falls behind gets
the newest pose, never a backlog. Page times become server times through the offset measured with
PING / PONG (the round trip with the least delay of the last 16), which gives the latency of a
skeleton frame at the viewer to the pose applied (and shown) in the page.
"""
from __future__ import annotations

import asyncio
import email.utils
import hmac
import ipaddress
import json
import logging
import math
import mimetypes
import re
import secrets
import socket
import struct
import threading
import time
from collections import Counter, deque
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

import numpy as np


log = logging.getLogger("bodycast.viewer")

STATIC = Path(__file__).resolve().parent / "static"
THREE = Path("/usr/share/javascript/three")
THREE_ALLOWED = ("build/", "examples/jsm/")
COOKIE = "bodycast_token"

APPLIED, SHOWN, STATS, PING, PONG = 2, 3, 4, 5, 6
UP = {APPLIED: struct.Struct("<BxxxIdd"), SHOWN: struct.Struct("<BxxxId"), STATS: struct.Struct("<BBxxIff"),
      PONG: struct.Struct("<BxxxId")}
PING_MSG = struct.Struct("<BxxxIq")
MAX_IN = 64  # bytes: the largest message a page sends is 24
WINDOW = 2  # poses in flight per browser before the newest waits in its slot
ACK_TIMEOUT_S = 1.0  # a page that acknowledges nothing for this long gets the newest pose anyway
MAX_BAD_PER_CONNECTION = 1000  # then the connection is closed (policy violation)
SAMPLES = 20000  # latency samples kept (about 10 minutes of one browser at 30 Hz)
WINDOW_S = 10.0  # health's latency figures: the poses of the last 10 s
TOKEN_RE = re.compile(r"[A-Za-z0-9._~-]{1,256}")


def _now_ns() -> int:
    return time.monotonic_ns()


class _Client:
    """One browser's WebSocket: its pose slot, flow control and clock offset (loop thread only)."""

    def __init__(self, ws, cid: int):
        self.ws = ws
        self.id = cid
        self.wake = asyncio.Event()
        self.pose: bytes | None = None  # the newest pose not yet sent
        self.pose_number = 0
        self.texts: dict[str, str] = {}  # kind -> newest text message not yet sent (scan, status)
        self.pings: deque = deque()  # PING bytes waiting
        self.inflight: dict[int, int] = {}  # pose number -> sent ns
        self.last_ack_ns = _now_ns()
        self.ping_sent: dict[int, int] = {}
        self.ping_id = 0
        self.rtts: deque = deque(maxlen=16)  # (rtt ns, offset ms = page ms - server ms)
        self.sent = self.superseded = self.applied = self.bad = 0
        self.fps = 0.0
        self.frames = 0
        self.xr = False
        self.connected_ns = _now_ns()

    @property
    def offset_ms(self) -> float | None:
        return min(self.rtts)[1] if self.rtts else None

    def can_send(self) -> bool:
        if len(self.inflight) < WINDOW:
            return True
        return _now_ns() - self.last_ack_ns > ACK_TIMEOUT_S * 1e9


class WebServer:
    """``port`` (0: any free one, see :attr:`port` after :meth:`start`), ``bind`` address,
    ``token`` ('' = none), ``ssl`` context (None = plain HTTP), ``swap_s`` (the page's cross-fade)."""

    def __init__(self, port: int, bind: str = "127.0.0.1", token: str = "", ssl=None, swap_s: float = 0.8,
                 hosts=(), static_dir: Path = STATIC, three_dir: Path = THREE):
        if token and not TOKEN_RE.fullmatch(token):
            raise ValueError("--web-token: use letters, digits and . _ ~ - only (it travels in URLs and a cookie)")
        self.port = int(port)
        self.bind = bind
        self.token = token or ""
        self.hosts = _host_names(hosts)
        self.ssl = ssl
        self.static_dir = Path(static_dir)
        self.three_dir = Path(three_dir)
        from .page import config
        self._config = json.dumps(config(swap_s)).encode()
        self.session = secrets.token_hex(4)  # a restarted viewer is a new session: pages refetch the model
        self.loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._server = None
        self._clients: dict[int, _Client] = {}
        self._next_id = 0
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="bodycast-web-glb")
        # current scene (set from the viewer's thread, read in the loop thread)
        self._model = None
        self._glb: "asyncio.Future | None" = None
        self._room_json: bytes | None = None
        self._scan_msg: str | None = None
        self._status_msg: str | None = None
        # figures (loop thread writes; stats() copies under the lock)
        self._lock = threading.Lock()
        self.bad: Counter = Counter()
        self.http: Counter = Counter()
        self.refused: Counter = Counter()
        self.poses_published = 0
        self.poses_sent = 0
        self.superseded = 0
        self.pose_bytes = 0
        self.connections = 0
        self._frames: dict[int, int] = {}  # pose number -> frame at the viewer (monotonic ns)
        self._frame_order: deque = deque()
        # (frame at the viewer, monotonic s; ms) of the last SAMPLES poses: -> written to the socket,
        # -> applied in a page, -> the first page frame rendered with it
        self.latency = {k: deque(maxlen=SAMPLES) for k in ("send", "applied", "shown")}

    # ------------------------------------------------------------------ life
    def start(self) -> int:
        """Bind and serve on a background thread; returns the port. Raises OSError when the
        address cannot be bound (the CLI prints it in one line, exit 2)."""
        started = threading.Event()
        err: list = []

        def run():
            loop = asyncio.new_event_loop()
            self.loop = loop
            asyncio.set_event_loop(loop)
            try:
                loop.run_until_complete(self._open())
            except BaseException as e:  # bind failures: handed to start()
                err.append(e)
                started.set()
                loop.close()
                return
            started.set()
            pinger = loop.create_task(self._pinger())
            try:
                loop.run_forever()
            finally:
                pinger.cancel()
                loop.run_until_complete(self._shutdown())
                loop.close()

        self._thread = threading.Thread(target=run, name="bodycast-web", daemon=True)
        self._thread.start()
        started.wait(15)
        if err:
            e = err[0]
            if isinstance(e, OSError):
                raise OSError(e.errno, f"web page {self.bind}:{self.port}: {e.strerror or e}") from None
            raise e
        return self.port

    async def _open(self):
        from websockets.asyncio.server import serve
        logging.getLogger("websockets").setLevel(logging.WARNING)  # its per-request INFO lines: not ours
        self._server = await serve(self._handler, self.bind, self.port, process_request=self._http, ssl=self.ssl,
                                   compression=None, max_size=MAX_IN, max_queue=64, write_limit=4096,
                                   ping_interval=10, ping_timeout=20, server_header=None)
        self.port = self._server.sockets[0].getsockname()[1]

    async def _shutdown(self):
        if self._server is not None:
            self._server.close()
            try:
                await asyncio.wait_for(self._server.wait_closed(), 3)
            except Exception:  # (a browser that does not answer the close: we are going anyway)
                pass
        rest = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
        for t in rest:
            t.cancel()
        await asyncio.gather(*rest, return_exceptions=True)

    def close(self) -> None:
        if self.loop is not None and self.loop.is_running():
            self.loop.call_soon_threadsafe(self.loop.stop)
        if self._thread is not None:
            self._thread.join(5)
        self._pool.shutdown(wait=False, cancel_futures=True)

    @property
    def scheme(self) -> str:
        return "https" if self.ssl is not None else "http"

    def url(self, host: str | None = None) -> str:
        """The page's address (with ``?token=`` when a token is set)."""
        h = host or ("127.0.0.1" if self.bind in ("0.0.0.0", "", "::") else self.bind)
        if ":" in h:
            h = f"[{h}]"
        return f"{self.scheme}://{h}:{self.port}/" + (f"?token={self.token}" if self.token else "")

    # ------------------------------------------------------------------ from the viewer's thread
    def _call(self, fn, *a) -> None:
        if self.loop is not None and self.loop.is_running():
            self.loop.call_soon_threadsafe(fn, *a)

    def set_model(self, model, room: dict, start: dict) -> None:
        """A new body model (BodyModel), the room around it (:func:`page.room_json`) and the start
        view (:func:`page.start_view`): build its glTF and tell every page to load it."""
        self._call(self._set_model, model, room, start)

    def publish_pose(self, data: bytes, number: int, frame_ns: int) -> None:
        """A pose message (:func:`poses.encode`) numbered ``number``; ``frame_ns``: when its skeleton
        frame reached the viewer (time.monotonic_ns)."""
        self._call(self._publish, data, int(number), int(frame_ns))

    def send_status(self, status: dict) -> None:
        """{state, message, hud (lines)}: what the desktop viewer's banner and HUD say."""
        self._call(self._text_all, "status", json.dumps({"type": "status", **status}))

    def stats(self) -> dict:
        """For ``bodycast health viewer`` (``web``): browsers, poses, bytes per pose, latency
        (frame at the viewer -> written to the socket / applied / shown in the page, ms: p50, p99,
        n over the poses of the last :data:`WINDOW_S`), each page's fps and mode, refusals, bad
        input by reason."""
        since = time.monotonic() - WINDOW_S
        with self._lock:
            lat = {k: _summary([ms for t, ms in d if t >= since]) for k, d in self.latency.items()}
            pages = [{"id": c.id, "xr": c.xr, "fps": round(c.fps, 1), "frames": c.frames, "sent": c.sent,
                      "applied": c.applied, "superseded": c.superseded, "bad": c.bad,
                      "clock_rtt_ms": None if not c.rtts else round(min(c.rtts)[0] / 1e6, 3)}
                     for c in list(self._clients.values())]
            return {"url": self.url(), "tls": self.ssl is not None, "token": bool(self.token), "bind": self.bind,
                    "port": self.port, "browsers": len(pages), "connections": self.connections,
                    "poses_published": self.poses_published, "poses_sent": self.poses_sent,
                    "superseded": self.superseded,
                    "bytes_per_pose": (self.pose_bytes // self.poses_sent) if self.poses_sent else None,
                    "latency_ms": lat, "pages": pages, "http": dict(self.http), "refused": dict(self.refused),
                    "bad_messages": dict(self.bad), "model": self._model is not None}

    # ------------------------------------------------------------------ loop thread: scene
    def _set_model(self, model, room: dict, start: dict) -> None:
        self._model = model
        self._glb = self.loop.run_in_executor(self._pool, _glb_bytes, model)
        self._room_json = json.dumps(room).encode()
        key = f"{self.session}-{int(model.scan_id)}"
        self._scan_msg = json.dumps({"type": "scan", "scan_id": int(model.scan_id), "key": key, "session": self.session,
                                     "url": f"model.glb?key={key}", "room_url": f"room.json?key={key}",
                                     "start": start, "vertices": int(len(model.vertices_m)),
                                     "triangles": int(len(model.faces))})
        self._text_all("scan", self._scan_msg)

    def _text_all(self, kind: str, text: str) -> None:
        if kind == "status":
            self._status_msg = text
        for c in self._clients.values():
            c.texts[kind] = text
            c.wake.set()

    def _publish(self, data: bytes, number: int, frame_ns: int) -> None:
        self.poses_published += 1
        self._frames[number] = frame_ns
        self._frame_order.append(number)
        while len(self._frame_order) > 512:
            self._frames.pop(self._frame_order.popleft(), None)
        for c in self._clients.values():
            if c.pose is not None:
                c.superseded += 1
                self.superseded += 1
            c.pose, c.pose_number = data, number
            c.wake.set()

    # ------------------------------------------------------------------ loop thread: sockets
    async def _handler(self, ws) -> None:
        self._next_id += 1
        c = _Client(ws, self._next_id)
        self._clients[c.id] = c
        self.connections += 1
        if self._scan_msg is not None:
            c.texts["scan"] = self._scan_msg
        if self._status_msg is not None:
            c.texts["status"] = self._status_msg
        for _ in range(8):  # clock offset: a burst at connect, then one every 2 s (_pinger)
            self._ping(c)
        writer = asyncio.ensure_future(self._writer(c))
        log.info("web: browser %d connected from %s", c.id, _peer(ws))
        try:
            async for msg in ws:
                self._on_message(c, msg)
                if c.bad >= MAX_BAD_PER_CONNECTION:
                    self.bad["closed_after_bad"] += 1
                    await ws.close(1008, "too many bad messages")
                    break
        except Exception:  # the connection failed or closed: why is read from the close frames below
            pass
        finally:
            # we close with 1009 on a message over MAX_IN and with 1002 / 1007 on a broken frame;
            # a browser leaving closes with 1000 / 1001 (or vanishes: 1006), which is no fault
            sent = getattr(getattr(ws, "protocol", None), "close_sent", None)
            code = getattr(sent, "code", None) or ws.close_code
            if code == 1009:
                self._bad(c, "too_large")
            elif code not in (None, 1000, 1001, 1005, 1006, 1008):
                self._bad(c, f"closed_{code}")
            writer.cancel()
            self._clients.pop(c.id, None)
            log.info("web: browser %d left (%d poses sent)", c.id, c.sent)

    def _bad(self, c: _Client, reason: str) -> None:
        with self._lock:
            self.bad[reason] += 1
        c.bad += 1

    def _on_message(self, c: _Client, msg) -> None:
        now = _now_ns()
        if isinstance(msg, str):
            return self._bad(c, "text")
        if not msg:
            return self._bad(c, "empty")
        st = UP.get(msg[0])
        if st is None:
            return self._bad(c, "unknown_kind")
        if len(msg) != st.size:
            return self._bad(c, "bad_length")
        f = st.unpack(msg)
        if not all(math.isfinite(x) for x in f[1:] if isinstance(x, float)):
            return self._bad(c, "not_finite")
        kind = f[0]
        if kind == PONG:
            sent = c.ping_sent.pop(f[1], None)
            if sent is None:
                return self._bad(c, "unknown_ping")
            c.rtts.append((now - sent, f[2] - (sent + now) / 2e6))
        elif kind == APPLIED:
            sent = c.inflight.pop(f[1], None)
            if sent is None:
                return self._bad(c, "unknown_pose")
            c.last_ack_ns = now
            c.applied += 1
            self._latency(c, f[1], f[3], "applied")
            if c.pose is not None:
                c.wake.set()
        elif kind == SHOWN:
            if f[1] not in self._frames:
                return self._bad(c, "unknown_pose")
            self._latency(c, f[1], f[2], "shown")
        elif kind == STATS:
            c.xr, c.frames, c.fps = bool(f[1]), int(f[2]), float(f[3])

    def _latency(self, c: _Client, number: int, page_ms: float, kind: str) -> None:
        frame_ns = self._frames.get(number)
        off = c.offset_ms
        if frame_ns is None or off is None:
            return
        ms = (page_ms - off) - frame_ns / 1e6
        if -50.0 < ms < 60_000.0:  # (a clock estimate gone wrong is not a latency)
            with self._lock:
                self.latency[kind].append((frame_ns / 1e9, ms))

    def samples(self, since_s: float) -> dict:
        """{send, applied, shown: [ms, ...]} of the poses whose frames reached the viewer after
        ``since_s`` (time.monotonic seconds: one clock for every process on the host)."""
        with self._lock:
            return {k: [round(ms, 4) for t, ms in d if t >= since_s] for k, d in self.latency.items()}

    def _ping(self, c: _Client) -> None:
        c.ping_id = pid = (c.ping_id + 1) & 0xFFFFFFFF
        t = _now_ns()
        c.ping_sent[pid] = t
        while len(c.ping_sent) > 32:
            c.ping_sent.pop(min(c.ping_sent))
        c.pings.append(PING_MSG.pack(PING, pid, t))
        c.wake.set()

    async def _pinger(self) -> None:
        while True:
            await asyncio.sleep(2.0)
            for c in list(self._clients.values()):
                self._ping(c)

    async def _writer(self, c: _Client) -> None:
        """Send what waits for one browser: pings, text messages, the newest pose (flow-controlled)."""
        ws = c.ws
        try:
            while True:
                await c.wake.wait()
                c.wake.clear()
                while c.pings:
                    data = c.pings.popleft()
                    pid = PING_MSG.unpack(data)[1]
                    if pid in c.ping_sent:
                        c.ping_sent[pid] = _now_ns()  # the time it really leaves (after a queue)
                        data = PING_MSG.pack(PING, pid, c.ping_sent[pid])
                    await ws.send(data)
                for kind in ("scan", "status"):
                    text = c.texts.pop(kind, None)
                    if text is not None:
                        await ws.send(text)
                if c.pose is not None:
                    if not c.can_send():
                        continue  # waits in the slot; an APPLIED (or the timeout below) wakes us
                    if len(c.inflight) >= WINDOW:
                        c.inflight.clear()  # the page acknowledged nothing for ACK_TIMEOUT_S
                    data, number = c.pose, c.pose_number
                    c.pose = None
                    t = _now_ns()
                    c.inflight[number] = t
                    await ws.send(data)
                    c.sent += 1
                    self.poses_sent += 1
                    self.pose_bytes += len(data)
                    frame_ns = self._frames.get(number)
                    if frame_ns is not None:
                        with self._lock:
                            self.latency["send"].append((frame_ns / 1e9, (_now_ns() - frame_ns) / 1e6))
        except asyncio.CancelledError:
            pass
        except Exception:  # the connection went away: the handler cleans up
            pass

    # ------------------------------------------------------------------ loop thread: HTTP
    def _authorised(self, request) -> bool:
        if not self.token:
            return True
        q = parse_qs(urlsplit(request.path).query).get("token", [""])[0]
        auth = request.headers.get("Authorization", "")
        bearer = auth[7:] if auth.startswith("Bearer ") else ""
        cookie = _cookie(request.headers.get("Cookie", ""), COOKIE)
        return any(hmac.compare_digest(x.encode(), self.token.encode()) for x in (q, bearer, cookie) if x)

    async def _http(self, connection, request):
        path = urlsplit(request.path).path
        if not self._host_ok(request.headers.get("Host", "")):
            return self._refuse(connection, "bad_host", 403)
        origin = request.headers.get("Origin")
        if path == "/ws":
            if origin is not None and urlsplit(origin).netloc != request.headers.get("Host", ""):
                return self._refuse(connection, "bad_origin", 403)
            if not self._authorised(request):
                return self._refuse(connection, "token", 401)
            self.http["ws"] += 1
            return None  # the WebSocket handshake goes on
        public = path.startswith(("/static/", "/three/"))
        if not public and not self._authorised(request):
            return self._refuse(connection, "token", 401)
        try:
            if path in ("/", "/index.html"):
                r = _response(200, (self.static_dir / "index.html").read_bytes(), "text/html; charset=utf-8")
                q = parse_qs(urlsplit(request.path).query).get("token", [""])[0]
                if self.token and q:
                    secure = "; Secure" if self.ssl is not None else ""
                    r.headers["Set-Cookie"] = f"{COOKIE}={q}; Path=/; HttpOnly; SameSite=Strict{secure}"
            elif path.startswith("/static/"):
                r = self._file(self.static_dir, path[len("/static/"):], flat=True)
            elif path.startswith("/three/"):
                rel = path[len("/three/"):]
                r = (self._file(self.three_dir, rel) if rel.startswith(THREE_ALLOWED) and rel.endswith(".js")
                     else None)
            elif path == "/config.json":
                r = _response(200, self._config, "application/json")
            elif path == "/latency.json":  # the benchmark's samples (see samples())
                since = parse_qs(urlsplit(request.path).query).get("since", ["0"])[0]
                try:
                    r = _response(200, json.dumps(self.samples(float(since))).encode(), "application/json")
                except ValueError:
                    r = _response(400, b"since: a number (time.monotonic seconds)\n", "text/plain")
            elif path == "/room.json":
                r = (_response(200, self._room_json, "application/json") if self._room_json is not None
                     else _response(503, b"no body model yet\n", "text/plain"))
            elif path == "/model.glb":
                if self._glb is None:
                    r = _response(503, b"no body model yet\n", "text/plain")
                else:
                    try:
                        glb, sid = await asyncio.shield(self._glb)
                    except Exception as e:  # (the viewer checked the model; a writer failure is ours)
                        log.warning("web: cannot write the body model as glTF: %s: %s", type(e).__name__, e)
                        return _response(500, b"cannot write the body model\n", "text/plain")
                    r = _response(200, glb, "model/gltf-binary")
                    r.headers["X-Scan-Id"] = str(sid)
            else:
                r = None
        except OSError:
            r = None
        if r is None:
            self.http["not_found"] += 1
            return _response(404, b"not found\n", "text/plain")
        self.http["code" if public else (path.rsplit("/", 1)[-1] or "index.html")] += 1
        return r

    def _host_ok(self, host: str) -> bool:
        """The Host header names this server: an address, or one of this host's names (a page of
        another site that re-points its own name at this address, DNS rebinding, is refused)."""
        name = host.rsplit(":", 1)[0] if not host.endswith("]") else host
        name = name.strip("[]").lower()
        if not name:
            return False
        try:
            ipaddress.ip_address(name)
            return True
        except ValueError:
            return name in self.hosts

    def _refuse(self, connection, reason: str, status: int):
        with self._lock:
            self.refused[reason] += 1
        return _response(status, f"{'token required' if status == 401 else 'refused'}\n".encode(), "text/plain")

    def _file(self, root: Path, rel: str, flat: bool = False):
        """A file under ``root`` (``flat``: no sub-folders), or None: no '..', no hidden names, and
        the resolved path (symbolic links followed, as Debian's build/ has them) stays inside it."""
        if not rel or (flat and "/" in rel) or any(p in ("", ".", "..") or p.startswith(".") for p in rel.split("/")):
            return None
        if not re.fullmatch(r"[A-Za-z0-9_./-]+", rel):
            return None
        base = root.resolve()
        f = (root / rel).resolve()
        if not (f.is_file() and (base in f.parents or f.parent == base)):
            return None
        ctype = {".js": "text/javascript", ".html": "text/html", ".css": "text/css", ".json": "application/json"}.get(
            f.suffix, mimetypes.guess_type(f.name)[0] or "application/octet-stream")
        r = _response(200, f.read_bytes(), ctype + ("; charset=utf-8" if ctype.startswith("text/") else ""))
        if root == self.three_dir:
            r.headers["Cache-Control"] = "max-age=86400"  # Debian's files change with the package only
        return r


def _host_names(extra=()) -> set[str]:
    """Names the Host header may carry: localhost, this host's name (and NAME.local), ``extra``."""
    names = {"localhost", *(e.lower() for e in extra)}
    try:
        h = socket.gethostname().lower()
        names |= {h, f"{h}.local", socket.getfqdn().lower()}
    except OSError:
        pass
    return names


def _glb_bytes(model) -> tuple[bytes, int]:
    """The model as .glb bytes for three.js (faces wound counter-clockwise seen from outside, as
    the desktop renderer draws them: a mesh wound the other way would be culled inside out)."""
    import dataclasses

    from bodycast.gltf import write_glb
    from bodycast.mesh import outward_faces
    model = dataclasses.replace(model, faces=outward_faces(model.vertices_m, model.faces))
    return write_glb(model), int(model.scan_id)


def _summary(a: list) -> dict:
    """{p50, p99, n} of samples in ms (None when there are none)."""
    if not a:
        return {"p50": None, "p99": None, "n": 0}
    x = np.asarray(a, np.float64)
    return {"p50": round(float(np.percentile(x, 50)), 3), "p99": round(float(np.percentile(x, 99)), 3), "n": len(a)}


def _cookie(header: str, name: str) -> str:
    for part in header.split(";"):
        k, _, v = part.strip().partition("=")
        if k == name:
            return v
    return ""


def _peer(ws) -> str:
    try:
        return str(ws.remote_address[0])
    except (AttributeError, TypeError, IndexError):
        return "?"


def _response(status: int, body: bytes, ctype: str):
    import http

    from websockets.datastructures import Headers
    from websockets.http11 import Response
    headers = Headers([("Date", email.utils.formatdate(usegmt=True)), ("Connection", "close"),
                       ("Content-Length", str(len(body))), ("Content-Type", ctype),
                       ("Cache-Control", "no-store"), ("X-Content-Type-Options", "nosniff"),
                       ("Referrer-Policy", "no-referrer")])
    if ctype.startswith("text/html"):
        headers["Content-Security-Policy"] = ("default-src 'self'; img-src 'self' blob: data:; "
                                              "connect-src 'self'; style-src 'self' 'unsafe-inline'")
    return Response(status, http.HTTPStatus(status).phrase, headers, body)
