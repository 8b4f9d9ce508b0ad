"""The ``/ws`` WebSocket: every page's :class:`.connection.Connection`, the poses
(:mod:`.pose_message`) and text messages fanned out to them with flow control, the pings that
measure each page's clock, and what the pages send back (:mod:`.link_messages`): their APPLIED
and SHOWN times become latency samples (:mod:`.latency`), their STATS the page figures.

What a page sends is checked (:func:`.link_messages.parse`: known kinds, exact sizes, finite
numbers; at most :data:`.link_messages.MAX_IN` bytes, or the socket closes with 1009); anything
else is dropped and counted by reason (``bad_messages``), never raised into the viewer; after
:data:`MAX_BAD_PER_CONNECTION` the connection is closed (1008). Runs on the server's loop thread;
:meth:`PoseSocket.stats` may be called from any.
"""
from __future__ import annotations

import asyncio
import logging
import threading
import time
from collections import Counter

from bodycast.errors import ReasonError

from . import link_messages
from .connection import Connection
from .latency import Latency
from .link_messages import APPLIED, PONG, SHOWN, STATS

log = logging.getLogger("bodycast.viewer")

MAX_BAD_PER_CONNECTION = 1000  # then the connection is closed (policy violation)
PINGS_AT_CONNECT = 8  # a burst for a first clock offset, then one every PING_EVERY_S
PING_EVERY_S = 2.0
#: close codes that are no fault of the page: normal, going away, none given, vanished, ours (1008)
CLEAN_CLOSES = (None, 1000, 1001, 1005, 1006, 1008)


class PoseSocket:
    """``latency``: where the poses' figures go. :meth:`serve` is the WebSocket server's handler."""

    def __init__(self, latency: Latency):
        self.latency = latency
        self._conns: dict[int, Connection] = {}
        self._next_id = 0
        self._latched: dict[str, str] = {}  # kind -> the newest text message (a new page gets it)
        self._lock = threading.Lock()
        self._bad_counts: Counter = Counter()
        self.poses_published = self.poses_sent = self.superseded = self.pose_bytes = self.connections = 0

    # ------------------------------------------------------------------ from the viewer (via the loop)
    def publish(self, data: bytes, number: int, frame_ns: int) -> None:
        """Pose message ``data`` numbered ``number`` (its frame reached the viewer at ``frame_ns``,
        monotonic) into every page's slot."""
        self.poses_published += 1
        self.latency.published(number, frame_ns)
        for c in self._conns.values():
            self.superseded += c.offer(data, number)

    def send_text(self, kind: str, text: str) -> None:
        """Text message ``text`` of ``kind`` (:data:`.link_messages.TEXT_KINDS`) to every page, and
        to each page that connects later; a newer one of the same kind replaces it unsent."""
        self._latched[kind] = text
        for c in self._conns.values():
            c.texts[kind] = text
            c.wake.set()

    # ------------------------------------------------------------------ sockets
    async def serve(self, ws) -> None:
        """One page's WebSocket, until it closes."""
        self._next_id += 1
        c = Connection(ws, self._next_id)
        c.texts.update(self._latched)
        self._conns[c.id] = c
        self.connections += 1
        for _ in range(PINGS_AT_CONNECT):
            c.queue_ping(time.monotonic_ns())
        writer = asyncio.ensure_future(self._write(c))
        log.info("web: browser %d connected from %s", c.id, _peer(ws))
        try:
            async for msg in ws:
                self._receive(c, msg)
                if c.bad >= MAX_BAD_PER_CONNECTION:
                    self._count_bad("closed_after_bad")
                    await ws.close(1008, "too many bad messages")
                    break
        except Exception:  # the connection failed or closed: why is read from the close frames below
            pass
        finally:
            # we close with 1009 on a message over MAX_IN and with 1002 / 1007 on a broken frame
            sent = getattr(getattr(ws, "protocol", None), "close_sent", None)
            code = getattr(sent, "code", None) or ws.close_code
            if code == 1009:
                self._bad(c, "too_large")
            elif code not in CLEAN_CLOSES:
                self._bad(c, f"closed_{code}")
            writer.cancel()
            self._conns.pop(c.id, None)
            log.info("web: browser %d left (%d poses sent)", c.id, c.sent)

    async def ping_every(self, period_s: float = PING_EVERY_S) -> None:
        """Ping every page every ``period_s`` (their clock offsets drift; a page that stopped
        answering still gets its writer woken)."""
        while True:
            await asyncio.sleep(period_s)
            for c in list(self._conns.values()):
                c.queue_ping(time.monotonic_ns())

    async def _write(self, c: Connection) -> None:
        """Send what waits for one page: pings, text messages, the newest pose (flow-controlled)."""
        ws = c.ws
        try:
            while True:
                wait_s = c.window_opens_in_s(time.monotonic_ns())
                try:
                    await asyncio.wait_for(c.wake.wait(), wait_s)
                except asyncio.TimeoutError:
                    pass  # the window opened (the pose in the slot goes now)
                c.wake.clear()
                while (ping := c.next_ping(time.monotonic_ns())) is not None:
                    await ws.send(ping)
                for kind in link_messages.TEXT_KINDS:
                    text = c.texts.pop(kind, None)
                    if text is not None:
                        await ws.send(text)
                taken = c.take_pose(time.monotonic_ns())
                if taken is not None:
                    data, number = taken
                    await ws.send(data)
                    c.sent += 1
                    self.poses_sent += 1
                    self.pose_bytes += len(data)
                    self.latency.add("send", number, time.monotonic_ns() / 1e6)
        except asyncio.CancelledError:
            pass
        except Exception:  # the connection went away: serve() cleans up
            pass

    def _receive(self, c: Connection, msg) -> None:
        now = time.monotonic_ns()
        try:
            f = link_messages.parse(msg)
        except ReasonError as e:
            return self._bad(c, e.reason)
        kind = f[0]
        if kind == PONG:
            if not c.pong(f[1], f[2], now):
                self._bad(c, "unknown_ping")
        elif kind == APPLIED:
            if not c.acknowledge(f[1]):
                return self._bad(c, "unknown_pose")
            self._page_latency(c, "applied", f[1], f[3])
        elif kind == SHOWN:
            if not self.latency.knows(f[1]):
                return self._bad(c, "unknown_pose")
            self._page_latency(c, "shown", f[1], f[2])
        elif kind == STATS:
            c.xr, c.frames, c.fps = bool(f[1]), int(f[2]), float(f[3])

    def _page_latency(self, c: Connection, kind: str, number: int, page_ms: float) -> None:
        if c.offset_ms is not None:  # (before the first PONG a page time means nothing here)
            self.latency.add(kind, number, page_ms - c.offset_ms)

    def _bad(self, c: Connection, reason: str) -> None:
        self._count_bad(reason)
        c.bad += 1

    def _count_bad(self, reason: str) -> None:
        with self._lock:
            self._bad_counts[reason] += 1

    def stats(self) -> dict:
        """Pages connected now (``pages``: :meth:`.connection.Connection.summary` each), connections
        ever, poses published / sent / superseded, bytes per pose sent, bad input by reason."""
        pages = [c.summary() for c in list(self._conns.values())]
        with self._lock:
            bad = dict(self._bad_counts)
        return {"browsers": len(pages), "connections": self.connections, "poses_published": self.poses_published,
                "poses_sent": self.poses_sent, "superseded": self.superseded,
                "bytes_per_pose": (self.pose_bytes // self.poses_sent) if self.poses_sent else None,
                "pages": pages, "bad_messages": bad}


def _peer(ws) -> str:
    try:
        return str(ws.remote_address[0])
    except (AttributeError, TypeError, IndexError):
        return "?"
