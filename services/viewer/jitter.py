"""Jitter buffer: skeleton frames applied in order at the sensor's timing, late frames dropped.

Each frame carries its capture time ``stamp_ns`` (sensor clock). The buffer estimates the offset
between that clock and the local monotonic clock as the minimum of ``arrival - stamp`` over the
last ``window_s`` seconds (the fastest recent trip), and plays frame ``k`` at

    play_k = stamp_k + offset + delay_ms

so frames keep the sensor's spacing and network jitter up to ``delay_ms`` (default 50 ms) is
absorbed. :meth:`JitterBuffer.pop` returns the newest frame whose play time has come; frames due
earlier that were never shown (the renderer is slower than the stream) are ``skipped``. A frame
that arrives after a newer one was applied, or with a stamp already applied, is dropped as
``late`` (never queued). A stamp more than ``restart_s`` behind the last applied one means the
source restarted (new session, replay loop): the buffer resets instead of dropping everything.
The jitter buffer adds ``delay_ms`` to the display latency; ``delay_ms=0`` applies frames as
soon as they arrive (still in order, late ones dropped).
"""
from __future__ import annotations

from collections import Counter, deque


class JitterBuffer:
    def __init__(self, delay_ms: float = 50.0, window_s: float = 2.0, restart_s: float = 1.0, max_frames: int = 64):
        self.delay_ns = int(delay_ms * 1e6)
        self.window_ns = int(window_s * 1e9)
        self.restart_ns = int(restart_s * 1e9)
        self.max_frames = max_frames
        self.dropped: Counter = Counter()  # late, skipped, overflow, restart
        self.reset()

    def reset(self) -> None:
        self._q: deque = deque()  # (stamp_ns, frame), stamps increasing
        self._offsets: deque = deque()  # (arrival_ns, arrival - stamp)
        self.last_stamp: int | None = None

    @property
    def offset_ns(self) -> int | None:
        return min(o for _, o in self._offsets) if self._offsets else None

    def push(self, stamp_ns: int, frame, arrival_ns: int) -> bool:
        """Add a frame (arrival_ns: local monotonic clock). False when it was dropped as late."""
        stamp_ns, arrival_ns = int(stamp_ns), int(arrival_ns)
        if self.last_stamp is not None and stamp_ns <= self.last_stamp:
            if stamp_ns < self.last_stamp - self.restart_ns:
                self.dropped["restart"] += len(self._q)
                self.reset()
            else:
                self.dropped["late"] += 1
                return False
        if self._q and stamp_ns <= self._q[-1][0]:
            # out of order among waiting frames: insert in place (unless a duplicate)
            if any(s == stamp_ns for s, _ in self._q):
                self.dropped["late"] += 1
                return False
            items = sorted([*self._q, (stamp_ns, frame)], key=lambda t: t[0])
            self._q = deque(items)
        else:
            self._q.append((stamp_ns, frame))
        while len(self._q) > self.max_frames:
            self._q.popleft()
            self.dropped["overflow"] += 1
        self._offsets.append((arrival_ns, arrival_ns - stamp_ns))
        while self._offsets and self._offsets[0][0] < arrival_ns - self.window_ns:
            self._offsets.popleft()
        return True

    def play_time(self, stamp_ns: int) -> int | None:
        """Local monotonic ns at which a frame with this stamp is due."""
        off = self.offset_ns
        return None if off is None else int(stamp_ns) + off + self.delay_ns

    def next_due_ns(self) -> int | None:
        return self.play_time(self._q[0][0]) if self._q else None

    def pop(self, now_ns: int):
        """The newest frame due at now_ns (None when none is due); older due frames are skipped."""
        off = self.offset_ns
        if off is None or not self._q:
            return None
        due = None
        while self._q and self._q[0][0] + off + self.delay_ns <= now_ns:
            if due is not None:
                self.dropped["skipped"] += 1
            due = self._q.popleft()
        if due is None:
            return None
        self.last_stamp = due[0]
        return due[1]

    def __len__(self) -> int:
        return len(self._q)
