"""Adaptive jitter buffer: skeleton frames applied in order at the sensor's timing, the playout
delay following the measured arrival jitter; late frames dropped.

Each frame carries its capture time ``stamp_ns`` (sensor clock, ns); it arrives at ``arrival_ns``
(local monotonic clock, ns). Over the last ``window_s`` seconds of arrivals the buffer keeps
``o = arrival - stamp`` per frame and derives (all ns):

* ``offset``: ``min(o)``, the fastest recent trip (it also absorbs the offset between the two
  clocks and their drift);
* ``jitter``: the ``percentile`` (default 95) of the relative delays ``o - offset`` (how much
  later than the fastest frame a frame arrives), as WebRTC's NetEq takes a high quantile of its
  relative-delay histogram;
* ``target``: ``jitter + margin_ms``, clamped to ``[floor_ms, ceiling_ms]``.

Frame ``k`` plays at ``play_k = stamp_k + playout`` with ``playout`` the offset plus the delay in
use. The delay adapts smoothly: when the target rises the playout moves up at once (a pose is
held a few ms longer, nothing is skipped); when it falls the playout comes down by at most
``shrink`` of the time that passed (default 5 %: the stream plays at most 5 % fast meanwhile), so
playout never jumps forward. It always stays within ``offset + [floor, ceiling]``. A frame later
than the delay is not lost: it is due on arrival.

Only arrivals whose time is known enter the estimate: a frame that was already waiting when a
single-threaded viewer came back from rendering (``waited_ns`` > ``exact_ms``) arrived some time
during that render, so its read time measures the renderer, not the network (counting it would
feed back: a longer delay, renders later, more frames read late, a longer delay). It is queued
and played all the same (``unsure`` counts them) and the window still slides: with no timed
arrival for ``window_s`` the offset is kept, the jitter reads 0 and the delay comes down to the
floor (a renderer that busy gains nothing from a longer buffer; it draws when it can).

:meth:`JitterBuffer.pop` returns the newest frame whose play time has come; frames due earlier
that were never shown (the renderer is slower than the stream) are ``skipped``. A frame that
arrives after a newer one was applied, or with a stamp already applied, is dropped as ``late``
(never queued; its arrival still counts towards the jitter). A stamp more than ``restart_s``
behind the last applied one means the source restarted (new session, replay loop): the buffer
resets instead of dropping everything. Both are :func:`bodycast.freshness.judge` on the stamp
alone (seq = stamp, ``window`` = ``restart_s``): ``REPEAT`` is late; further back is a new
stream. ``ceiling_ms=0`` applies frames as soon as they arrive (still in order, late ones
dropped); ``floor_ms == ceiling_ms`` is a fixed delay. ``max_frames`` bounds the frames waiting
(the oldest go, as ``overflow``; None: no bound, for a video that renders slower than real time
and plays every frame at its instant).
"""
from __future__ import annotations

import math
from collections import Counter, deque

from bodycast import freshness

MS = 1_000_000  # ns


class JitterBuffer:
    """The buffer of the module docstring. Settings in ms (``ceiling_ms``, ``floor_ms``,
    ``margin_ms``, ``exact_ms``), s (``window_s``, ``restart_s``), a percentile in (0, 100], and
    ``shrink`` (the fastest the delay falls, as a fraction of the time passing); times passed in
    are ns (stamps: the sensor's clock; arrivals and ``now``: the local monotonic clock)."""

    def __init__(self, ceiling_ms: float = 50.0, floor_ms: float = 0.0, percentile: float = 95.0,
                 margin_ms: float = 2.0, window_s: float = 2.0, shrink: float = 0.05, restart_s: float = 1.0,
                 max_frames: int | None = 64, exact_ms: float = 2.0):
        if not 0 <= floor_ms <= ceiling_ms:
            raise ValueError(f"jitter buffer: need 0 <= floor ({floor_ms} ms) <= ceiling ({ceiling_ms} ms)")
        if not 0 < percentile <= 100:
            raise ValueError(f"jitter buffer: percentile {percentile} must be in (0, 100]")
        if margin_ms < 0 or not 0 <= shrink <= 1:
            raise ValueError(f"jitter buffer: margin {margin_ms} ms must be >= 0, shrink {shrink} in [0, 1]")
        self.floor_ns, self.ceiling_ns = int(floor_ms * MS), int(ceiling_ms * MS)
        self.percentile = float(percentile)
        self.margin_ns = int(margin_ms * MS)
        self.window_ns = int(window_s * 1e9)
        self.shrink = float(shrink)
        self.restart_ns = int(restart_s * 1e9)
        self.max_frames = max_frames
        self.exact_ns = int(exact_ms * MS)
        self.dropped: Counter = Counter()  # late, skipped, overflow, restart
        self.unsure = 0  # arrivals left out of the estimate (read after waiting, see the module docstring)
        self.reset()

    def reset(self) -> None:
        self._q: deque = deque()  # (stamp_ns, frame), stamps increasing
        self._offsets: deque = deque()  # (arrival_ns, arrival - stamp)
        self._playout: int | None = None  # play_k = stamp_k + _playout (ns)
        self._updated: int | None = None  # arrival_ns of the last update
        self.last_stamp: int | None = None
        self.jitter_ns = 0
        self.target_ns = self.floor_ns

    # -- the estimate
    @property
    def offset_ns(self) -> int | None:
        """The fastest recent ``arrival - stamp`` (ns; None before the first frame)."""
        return min(o for _, o in self._offsets) if self._offsets else None

    @property
    def delay_ns(self) -> int:
        """The playout delay in use after the fastest arrival (ns; the floor before any frame)."""
        off = self.offset_ns
        return self.floor_ns if off is None or self._playout is None else self._playout - off

    @property
    def delay_ms(self) -> float:
        return self.delay_ns / MS

    def _observe(self, stamp_ns: int, arrival_ns: int, exact: bool = True) -> None:
        """One arrival: slide the window, re-estimate jitter and target, move the playout. An
        arrival not ``exact`` is left out of the window, unless there is no estimate yet (it
        starts one); the window slides all the same (with nothing timed in it, it keeps the offset)."""
        if exact or self._playout is None:
            self._offsets.append((arrival_ns, arrival_ns - stamp_ns))
        else:
            self.unsure += 1
            if self._offsets[-1][0] < arrival_ns - self.window_ns:  # nothing timed for a window:
                self._offsets = deque([(arrival_ns, self.offset_ns)])  # the offset stays, the jitter goes
        while self._offsets[0][0] < arrival_ns - self.window_ns:  # (the newest entry is within it)
            self._offsets.popleft()
        off = self.offset_ns
        rel = sorted(o - off for _, o in self._offsets)
        self.jitter_ns = rel[max(0, math.ceil(self.percentile / 100 * len(rel)) - 1)]  # nearest rank
        self.target_ns = min(self.ceiling_ns, max(self.floor_ns, self.jitter_ns + self.margin_ns))
        want = off + self.target_ns
        p = self._playout
        if p is None or want >= p:
            p = want  # grow at once: a pose held longer, never one skipped
        else:
            p = max(want, p - int(self.shrink * max(0, arrival_ns - self._updated)))  # shrink slowly
        self._playout = min(off + self.ceiling_ns, max(off + self.floor_ns, p))
        self._updated = arrival_ns

    # -- frames
    def push(self, stamp_ns: int, frame, arrival_ns: int, waited_ns: int = 0) -> bool:
        """Add a frame (stamp_ns: sensor clock; arrival_ns: local monotonic clock, when it was read;
        waited_ns: how long before that it may have arrived unread). False when it was dropped
        as late."""
        stamp_ns, arrival_ns = int(stamp_ns), int(arrival_ns)
        exact = waited_ns <= self.exact_ns
        verdict = freshness.judge(stamp_ns, stamp_ns, self.last_stamp, self.last_stamp, window=self.restart_ns)
        if verdict.kind == freshness.REPEAT:  # stamped no later than the frame shown, within restart_s
            self.dropped["late"] += 1
            self._observe(stamp_ns, arrival_ns, exact)
            return False
        if self.last_stamp is not None and stamp_ns < self.last_stamp:  # further back: the source restarted
            self.dropped["restart"] += len(self._q)
            self.reset()
        if self._q and stamp_ns <= self._q[-1][0]:
            # out of order among waiting frames: insert in place (unless a duplicate)
            if any(s == stamp_ns for s, _ in self._q):
                self.dropped["late"] += 1
                return False
            self._q = deque(sorted([*self._q, (stamp_ns, frame)], key=lambda t: t[0]))
        else:
            self._q.append((stamp_ns, frame))
        while self.max_frames is not None and len(self._q) > self.max_frames:
            self._q.popleft()
            self.dropped["overflow"] += 1
        self._observe(stamp_ns, arrival_ns, exact)
        return True

    def play_time(self, stamp_ns: int) -> int | None:
        """Local monotonic ns at which a frame with this stamp is due."""
        return None if self._playout is None else int(stamp_ns) + self._playout

    def next_due_ns(self) -> int | None:
        return self.play_time(self._q[0][0]) if self._q else None

    def pop(self, now_ns: int):
        """The newest frame due at now_ns (None when none is due); older due frames are skipped."""
        if self._playout is None or not self._q:
            return None
        due = None
        while self._q and self._q[0][0] + self._playout <= now_ns:
            if due is not None:
                self.dropped["skipped"] += 1
            due = self._q.popleft()
        if due is None:
            return None
        self.last_stamp = due[0]
        return due[1]

    def status(self) -> dict:
        """For ``bodycast health viewer``: the delay in use, its target, the jitter estimate (ms)."""
        return {"delay_ms": round(self.delay_ms, 2), "target_ms": round(self.target_ns / MS, 2),
                "jitter_ms": round(self.jitter_ns / MS, 2), "percentile": self.percentile,
                "floor_ms": self.floor_ns / MS, "ceiling_ms": self.ceiling_ns / MS, "waiting": len(self._q),
                "unsure": self.unsure}

    def __len__(self) -> int:
        return len(self._q)
