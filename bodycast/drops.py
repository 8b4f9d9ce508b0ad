"""Counted, logged drops: bad input never crashes a service and never silently vanishes.

Every drop increments ``counts[(topic, reason)]``; the log line for one (topic, reason) is
written at most once per ``interval_s`` and carries how many were suppressed since the last line.
"""
from __future__ import annotations

import logging
import time
from collections import Counter

from .log import event

log = logging.getLogger("bodycast.drops")


class DropCounter:
    def __init__(self, interval_s: float = 5.0):
        self.counts: Counter = Counter()
        self.interval_s = interval_s
        self._last_log: dict = {}
        self._suppressed: Counter = Counter()

    def drop(self, topic: str, reason: str, detail: str = "") -> None:
        key = (topic, reason)
        self.counts[key] += 1
        now = time.monotonic()
        if now - self._last_log.get(key, -1e9) >= self.interval_s:
            event(log, logging.WARNING, f"dropped a {topic} message: {reason}", topic=topic, reason=reason,
                  detail=detail[:300], suppressed=self._suppressed.pop(key, 0), total=self.counts[key])
            self._last_log[key] = now
        else:
            self._suppressed[key] += 1

    def total(self, topic: str | None = None) -> int:
        return sum(n for (t, _), n in self.counts.items() if topic is None or t == topic)

    def by_reason(self) -> dict:
        out: dict = {}
        for (t, r), n in self.counts.items():
            out.setdefault(t, {})[r] = n
        return out
