"""One page's WebSocket, as state: its pose slot and flow control, the text messages waiting for
it, its pings and the clock offset they measure, what it reports of itself. No sockets here
(:mod:`.pose_socket` does the sending and reading); every time is ``time.monotonic_ns`` unless
named page ms (:mod:`.link_messages`).

Latest wins: a connection has one pose slot; the pose there waits while :data:`WINDOW` poses sent
to the page are unacknowledged and a newer one replaces it (superseded), so a page that falls
behind gets the newest pose, never a backlog. A pose the page has not acknowledged within
:data:`ACK_TIMEOUT_S` stops holding the window (a page that answers nothing still gets
:data:`WINDOW` poses a timeout, the newest each time); its late APPLIED still counts.

Page times become server times through the offset of the PING / PONG round trip with the least
delay of the last :data:`RTTS` (half its round trip is the most it can be off by).
"""
from __future__ import annotations

import asyncio
from collections import deque

from . import link_messages

WINDOW = 2  # poses in flight per page before the newest waits in its slot
ACK_TIMEOUT_S = 1.0  # a pose unacknowledged for this long no longer holds the window
RTTS = 16  # round trips the clock offset is taken from
PINGS_KEPT = 32  # pings awaiting their PONG (older ones are forgotten: their PONG is unknown)
POSES_KEPT = 64  # poses sent awaiting their APPLIED (older ones: their APPLIED is unknown)


class Connection:
    """``ws`` (the socket, carried for :mod:`.pose_socket`), ``cid`` (this server's number for it).
    Loop thread only; :attr:`wake` is set whenever there is
    something to send."""

    def __init__(self, ws, cid: int):
        self.ws = ws
        self.id = cid
        self.wake = asyncio.Event()
        self.pose: bytes | None = None  # the newest pose not yet sent
        self.pose_number = 0
        self.texts: dict[str, str] = {}  # kind -> newest text message not yet sent (link_messages.TEXT_KINDS)
        self.inflight: dict[int, int] = {}  # pose number -> sent ns (not yet acknowledged)
        self.pings: deque = deque()  # ids of the pings waiting to be sent
        self.ping_sent: dict[int, int] = {}  # ping id -> sent ns (awaiting its PONG)
        self.ping_id = 0
        self.rtts: deque = deque(maxlen=RTTS)  # (round trip ns, offset ms = page ms - server ms)
        self.sent = self.superseded = self.applied = self.bad = 0
        self.xr, self.frames, self.fps = False, 0, 0.0  # the page's STATS

    # ------------------------------------------------------------------ poses
    def offer(self, data: bytes, number: int) -> bool:
        """The newest pose into the slot (and wake the writer); True when it replaced one not yet
        sent (superseded)."""
        superseded = self.pose is not None
        self.superseded += superseded
        self.pose, self.pose_number = data, number
        self.wake.set()
        return superseded

    def _holding(self, now_ns: int) -> list[int]:
        """Sent ns of the poses that hold the window: unacknowledged, sent within ACK_TIMEOUT_S."""
        return [t for t in self.inflight.values() if now_ns - t < ACK_TIMEOUT_S * 1e9]

    def take_pose(self, now_ns: int) -> tuple[bytes, int] | None:
        """(data, number) of the pose to send now, marked in flight; None when the slot is empty or
        the window is full."""
        if self.pose is None or len(self._holding(now_ns)) >= WINDOW:
            return None
        data, number = self.pose, self.pose_number
        self.pose = None
        self.inflight[number] = now_ns
        while len(self.inflight) > POSES_KEPT:
            self.inflight.pop(next(iter(self.inflight)))  # (the oldest: dicts keep insertion order)
        return data, number

    def window_opens_in_s(self, now_ns: int) -> float | None:
        """Seconds until a pose waiting in the slot may go (its window's oldest pose times out);
        None when nothing waits or it may go now (the writer then waits for :attr:`wake`)."""
        holding = self._holding(now_ns)
        if self.pose is None or len(holding) < WINDOW:
            return None
        return max(0.0, (min(holding) + ACK_TIMEOUT_S * 1e9 - now_ns) / 1e9)

    def acknowledge(self, number: int) -> bool:
        """An APPLIED for pose ``number``: False when no such pose is in flight (never sent, or
        acknowledged already)."""
        if self.inflight.pop(number, None) is None:
            return False
        self.applied += 1
        if self.pose is not None:
            self.wake.set()  # the window has room for the pose in the slot
        return True

    # ------------------------------------------------------------------ clock
    def queue_ping(self, now_ns: int) -> None:
        self.ping_id = pid = (self.ping_id + 1) & 0xFFFFFFFF
        self.ping_sent[pid] = now_ns
        while len(self.ping_sent) > PINGS_KEPT:
            self.ping_sent.pop(min(self.ping_sent))
        self.pings.append(pid)
        self.wake.set()

    def next_ping(self, now_ns: int) -> bytes | None:
        """The next waiting PING, stamped ``now_ns`` (as it really leaves, after any queue); None
        when none waits."""
        while self.pings:
            pid = self.pings.popleft()
            if pid in self.ping_sent:  # (else forgotten: its PONG would be unknown)
                self.ping_sent[pid] = now_ns
                return link_messages.ping(pid, now_ns)
        return None

    def pong(self, ping_id: int, page_ms: float, now_ns: int) -> bool:
        """A PONG answering ``ping_id`` at ``page_ms``; False for a ping not awaiting one."""
        sent = self.ping_sent.pop(ping_id, None)
        if sent is None:
            return False
        # the page answered, on the best guess, halfway through the round trip
        self.rtts.append((now_ns - sent, page_ms - (sent + now_ns) / 2e6))
        return True

    @property
    def offset_ms(self) -> float | None:
        """Page ms - server ms (time.monotonic_ns / 1e6), from the least-delay round trip; None
        before the first PONG."""
        return min(self.rtts)[1] if self.rtts else None

    def summary(self) -> dict:
        """This page's entry in the server's stats (``pages``)."""
        return {"id": self.id, "xr": self.xr, "fps": round(self.fps, 1), "frames": self.frames, "sent": self.sent,
                "applied": self.applied, "superseded": self.superseded, "bad": self.bad,
                "clock_rtt_ms": None if not self.rtts else round(min(self.rtts)[0] / 1e6, 3)}
