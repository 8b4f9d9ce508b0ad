"""The web page's latency figures: from a skeleton frame reaching the viewer to its pose written to
a page's socket (``send``), applied in the page (``applied``) and first rendered there
(``shown``), in ms, per pose. ``bodycast health viewer`` shows their summary (:meth:`Latency.summary`)
and ``bodycast bench web`` reads the samples (``/latency.json``, :meth:`Latency.samples`).

Times are the server's clock, ``time.monotonic`` (one clock for every process on the host); page
times are put on it by the caller (:attr:`.connection.Connection.offset_ms`). Written on the
server's loop thread, read from any thread.
"""
from __future__ import annotations

import threading
from collections import deque

import numpy as np

KINDS = ("send", "applied", "shown")
SAMPLES = 20000  # samples kept per kind (about 10 minutes of one page at 30 Hz)
POSES_KEPT = 512  # poses whose frame time is kept (a page's late report of an older one is not counted)
#: a figure outside this span (ms) is a clock estimate gone wrong, not a latency
PLAUSIBLE_MS = (-50.0, 60_000.0)


class Latency:
    def __init__(self):
        self._lock = threading.Lock()
        self._frames: dict[int, int] = {}  # pose number -> its frame at the viewer, monotonic ns
        self._order: deque = deque()
        # kind -> (frame at the viewer, monotonic s; ms) of the last SAMPLES poses
        self._samples = {k: deque(maxlen=SAMPLES) for k in KINDS}

    def published(self, number: int, frame_ns: int) -> None:
        """Pose ``number`` was made from a frame that reached the viewer at ``frame_ns``."""
        self._frames[number] = frame_ns
        self._order.append(number)
        while len(self._order) > POSES_KEPT:
            self._frames.pop(self._order.popleft(), None)

    def knows(self, number: int) -> bool:
        """Pose ``number`` is one of the last :data:`POSES_KEPT` published."""
        return number in self._frames

    def add(self, kind: str, number: int, at_ms: float) -> None:
        """Pose ``number`` reached step ``kind`` (:data:`KINDS`) at ``at_ms`` (monotonic ms); an
        unknown pose or an implausible figure is left out."""
        frame_ns = self._frames.get(number)
        if frame_ns is None:
            return
        ms = at_ms - frame_ns / 1e6
        if PLAUSIBLE_MS[0] < ms < PLAUSIBLE_MS[1]:
            with self._lock:
                self._samples[kind].append((frame_ns / 1e9, ms))

    def samples(self, since_s: float) -> dict:
        """{send, applied, shown: [ms, ...]} of the poses whose frames reached the viewer after
        ``since_s`` (monotonic s)."""
        with self._lock:
            return {k: [round(ms, 4) for t, ms in d if t >= since_s] for k, d in self._samples.items()}

    def summary(self, since_s: float) -> dict:
        """{send, applied, shown: {p50, p99 (ms, None when there are none), n}} of the poses whose
        frames reached the viewer after ``since_s`` (monotonic s)."""
        with self._lock:
            return {k: _summary([ms for t, ms in d if t >= since_s]) for k, d in self._samples.items()}


def _summary(a: list) -> dict:
    if not a:
        return {"p50": None, "p99": None, "n": 0}
    x = np.asarray(a, np.float64)
    return {"p50": round(float(np.percentile(x, 50)), 3), "p99": round(float(np.percentile(x, 99)), 3), "n": len(a)}
