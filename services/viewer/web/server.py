"""The web page's server: one port (plain or TLS) for HTTP (:mod:`.http_routes`: the page, its ES
modules, three.js, the JSON and the body model) and one WebSocket per page for the poses
(:mod:`.pose_socket`), every request passed through the token / Host / Origin policy
(:mod:`.access`) first. It runs on its own thread, an asyncio loop; the viewer's thread feeds it
(:meth:`WebServer.set_model`, :meth:`~WebServer.publish_pose`, :meth:`~WebServer.send_status`:
each hands the work to the loop and returns at once). The server binds loopback unless
configured (``--web-bind``). :meth:`WebServer.stats` is ``web`` in ``bodycast health viewer``.
"""
from __future__ import annotations

import asyncio
import json
import logging
import secrets
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from . import link_messages
from .access import Access
from .http_routes import STATIC, THREE, Routes, Served
from .latency import Latency
from .model_glb import glb_bytes
from .page import config
from .pose_socket import PoseSocket

WINDOW_S = 10.0  # health's latency figures: the poses of the last 10 s
START_TIMEOUT_S = 15.0
CLOSE_TIMEOUT_S = 3.0  # for the pages to answer the close; then the server goes anyway


class WebServer:
    """``port`` (0: any free one, see :attr:`port` after :meth:`start`), ``bind`` address,
    ``token`` ('' = none; ValueError unless letters, digits and ``. _ ~ -``), ``ssl`` context (None
    = plain HTTP), ``swap_s`` (the page's cross-fade between scans, s), ``hosts`` (names the Host
    header may carry besides this host's own), the folders the page and three.js are served from."""

    def __init__(self, port: int, bind: str = "127.0.0.1", token: str = "", ssl=None, swap_s: float = 0.8,
                 hosts=(), static_dir: Path = STATIC, three_dir: Path = THREE):
        self.access = Access(token, hosts)
        self.port = int(port)
        self.bind = bind
        self.ssl = ssl
        self.session = secrets.token_hex(4)  # a restarted viewer is a new session: pages refetch the model
        self.latency = Latency()
        self.served = Served(json.dumps(config(swap_s)).encode())
        self.routes = Routes(self.access, self.served, self.latency, static_dir, three_dir, secure=ssl is not None)
        self.socket = PoseSocket(self.latency)
        self.loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._server = None
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="bodycast-web-glb")

    @property
    def token(self) -> str:
        return self.access.token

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
            pinger = loop.create_task(self.socket.ping_every())
            try:
                loop.run_forever()
            finally:
                pinger.cancel()
                loop.run_until_complete(self._shutdown())
                loop.close()

        self._thread = threading.Thread(target=run, name="bodycast-web", daemon=True)
        self._thread.start()
        started.wait(START_TIMEOUT_S)
        if err:
            e = err[0]
            if isinstance(e, OSError):
                raise OSError(e.errno, f"web page {self.bind}:{self.port}: {e.strerror or e}") from None
            raise e
        return self.port

    async def _open(self):
        from websockets.asyncio.server import serve
        logging.getLogger("websockets").setLevel(logging.WARNING)  # its per-request INFO lines: not ours
        self._server = await serve(self.socket.serve, self.bind, self.port, process_request=self.routes,
                                   ssl=self.ssl, compression=None, max_size=link_messages.MAX_IN, max_queue=64,
                                   write_limit=4096, ping_interval=10, ping_timeout=20, server_header=None)
        self.port = self._server.sockets[0].getsockname()[1]

    async def _shutdown(self):
        if self._server is not None:
            self._server.close()
            try:
                await asyncio.wait_for(self._server.wait_closed(), CLOSE_TIMEOUT_S)
            except Exception:  # (a browser that does not answer the close: we are going anyway)
                pass
        rest = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
        for t in rest:
            t.cancel()
        await asyncio.gather(*rest, return_exceptions=True)

    def close(self) -> None:
        """Stop serving and join the thread (up to 5 s)."""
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
        """A new body model (BodyModel), the room around it (:func:`.page.room_json`) and the start
        view (:func:`.page.start_view`): build its glTF and tell every page to load it."""
        self._call(self._set_model, model, room, start)

    def publish_pose(self, data: bytes, number: int, frame_ns: int) -> None:
        """A pose message (:func:`.pose_message.encode`) numbered ``number``; ``frame_ns``: when its
        skeleton frame reached the viewer (time.monotonic_ns)."""
        self._call(self.socket.publish, data, int(number), int(frame_ns))

    def send_status(self, status: dict) -> None:
        """{state, message, hud (lines)}: what the desktop viewer's banner and HUD say."""
        self._call(self.socket.send_text, "status", link_messages.status_text(status))

    def _set_model(self, model, room: dict, start: dict) -> None:
        self.served.glb = self.loop.run_in_executor(self._pool, glb_bytes, model)
        self.served.room_json = json.dumps(room).encode()
        self.socket.send_text("scan", link_messages.scan_text(model, self.session, start))

    # ------------------------------------------------------------------ figures
    def stats(self) -> dict:
        """For ``bodycast health viewer`` (``web``): browsers, poses, bytes per pose, latency
        (frame at the viewer -> written to the socket / applied / shown in the page, ms: p50, p99,
        n over the poses of the last :data:`WINDOW_S`), each page's fps and mode, requests answered
        and refused, bad input by reason."""
        http, refused = self.routes.counts()
        return {"url": self.url(), "tls": self.ssl is not None, "token": bool(self.token), "bind": self.bind,
                "port": self.port, **self.socket.stats(),
                "latency_ms": self.latency.summary(time.monotonic() - WINDOW_S), "http": http, "refused": refused,
                "model": self.served.glb is not None}
