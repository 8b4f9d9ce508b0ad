"""What the viewer shows and tells the user, as a plain state machine (no sockets, no rendering).

Two clocks are kept apart: the **stream** (when skeleton frames of the followed body arrive,
:meth:`ViewerState.on_arrival`) and the **render loop** (when a frame is applied to the model,
:meth:`ViewerState.on_frame`). The state describes the stream only, so a slow renderer on a busy
host never reads as a stalled stream; how fast poses are applied is its own figure
(``poses_per_s`` in :meth:`ViewerState.health`).

States (``ViewerState.state(now)``):

* ``waiting for body model``  no model yet (skeleton frames that arrive are kept for later);
* ``waiting for skeleton``    a model, no skeleton frame yet (or the first still in the jitter
                              buffer): the model stands in its bind pose;
* ``live``                    a skeleton frame arrived within the last ``pause_after_s``;
* ``stream paused``           frames stopped arriving: the last pose is held and the message says
                              how long ago the last frame came ("stream paused - last frame 3.2 s ago").

A new scan id swaps models smoothly: the old model fades out while the new one fades in over
``swap_s`` (:meth:`ViewerState.swap`); the same scan id again (a latched re-send) changes nothing.
Bad or undecodable input is counted per (topic, reason) and skipped (:meth:`bad`).
Times are ``time.monotonic()`` seconds, passed in (tests use a fake clock).
"""
from __future__ import annotations

from collections import Counter, deque
from dataclasses import dataclass

WAITING_MODEL = "waiting for body model"
WAITING_SKELETON = "waiting for skeleton"
LIVE = "live"
PAUSED = "stream paused"


class Rate:
    """Times of one kind of event: how many per second over the last ``window_s``, the newest, the total."""

    def __init__(self, window_s: float = 2.0):
        self.window_s = float(window_s)
        self._times: deque = deque()
        self.newest: float | None = None
        self.total = 0

    def add(self, t: float) -> None:
        self._times.append(t)
        self.newest = t
        self.total += 1

    def per_s(self, now: float) -> float:
        while self._times and self._times[0] <= now - self.window_s:
            self._times.popleft()
        return len(self._times) / self.window_s

    def age_s(self, now: float) -> float | None:
        """Seconds since the newest event (None before the first)."""
        return None if self.newest is None else now - self.newest


@dataclass
class Swap:
    old: object  # the model fading out (None: nothing to fade)
    new: object
    alpha: float  # 0 -> only old, 1 -> only new


class ViewerState:
    def __init__(self, pause_after_s: float = 0.5, swap_s: float = 0.8):
        self.pause_after_s = float(pause_after_s)
        self.swap_s = float(swap_s)
        self.model = None
        self.scan_id: int | None = None
        self.old_model = None
        self._swap_t0: float | None = None
        self.frame = None  # the last applied skeleton frame (a services.viewer.frame.SkeletonFrame)
        self.arrivals = Rate()  # skeleton frames of the followed body reaching the viewer (the stream)
        self.applied = Rate()  # frames applied to the model (the render loop)
        self.bad_counts: Counter = Counter()
        self.models_received = 0

    # -- inputs
    def on_model(self, model, now: float) -> bool:
        """A decoded body model arrived. True when it is a new scan (swap started)."""
        sid = int(model.scan_id)
        if self.model is not None and sid == self.scan_id:
            return False
        self.models_received += 1
        self.old_model = self.model
        self._swap_t0 = now if self.model is not None else None
        self.model, self.scan_id = model, sid
        return True

    def on_arrival(self, now: float) -> None:
        """A usable skeleton frame of the followed body arrived (before the jitter buffer)."""
        self.arrivals.add(now)

    def on_frame(self, frame, now: float) -> None:
        """A skeleton frame was applied (after the jitter buffer)."""
        self.frame = frame
        self.applied.add(now)

    def bad(self, topic: str, reason: str) -> None:
        self.bad_counts[(topic, reason)] += 1

    @property
    def frames_applied(self) -> int:
        return self.applied.total

    @property
    def bad_total(self) -> int:
        return sum(self.bad_counts.values())

    # -- outputs
    def state(self, now: float) -> str:
        if self.model is None:
            return WAITING_MODEL
        age = self.arrivals.age_s(now)
        if age is None:
            return WAITING_SKELETON
        if age > self.pause_after_s:
            return PAUSED
        return LIVE if self.frame is not None else WAITING_SKELETON

    def message(self, now: float) -> str:
        """The line shown to the user ('' when live)."""
        s = self.state(now)
        if s == LIVE:
            return ""
        if s == PAUSED:
            return f"{PAUSED} - last frame {self.arrivals.age_s(now):.1f} s ago"
        return s

    def health(self, now: float) -> dict:
        """The stream (state, frames/s arriving, age of the newest, s) and the render loop (poses
        applied per second), as separate figures."""
        age = self.arrivals.age_s(now)
        return {"state": self.state(now), "stream_fps": round(self.arrivals.per_s(now), 1),
                "stream_age_s": None if age is None else round(age, 3), "frames_received": self.arrivals.total,
                "poses_per_s": round(self.applied.per_s(now), 1), "frames_applied": self.frames_applied}

    def swap(self, now: float) -> Swap:
        if self._swap_t0 is None or self.old_model is None:
            return Swap(None, self.model, 1.0)
        a = (now - self._swap_t0) / self.swap_s if self.swap_s > 0 else 1.0
        if a >= 1.0:
            self.old_model, self._swap_t0 = None, None
            return Swap(None, self.model, 1.0)
        a = max(a, 0.0)
        return Swap(self.old_model, self.model, a * a * (3 - 2 * a))
