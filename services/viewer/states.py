"""What the viewer shows and tells the user, as a plain state machine (no sockets, no rendering).

States (``ViewerState.state(now)``):

* ``waiting for body model``  no model yet (skeleton frames that arrive are kept for later);
* ``waiting for skeleton``    a model, no skeleton frame yet: the model stands in its bind pose;
* ``live``                    a skeleton frame applied within the last ``pause_after_s``;
* ``stream paused``           frames stopped: the last pose is held and the message says how long
                              ago the last frame came ("stream paused - last frame 3.2 s ago").

A new scan id swaps models smoothly: the old model fades out while the new one fades in over
``swap_s`` (:meth:`ViewerState.swap`); the same scan id again (a latched re-send) changes nothing.
Bad or undecodable input is counted per (topic, reason) and skipped (:meth:`bad`).
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

WAITING_MODEL = "waiting for body model"
WAITING_SKELETON = "waiting for skeleton"
LIVE = "live"
PAUSED = "stream paused"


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
        self.frame: dict | None = None  # last applied skeleton frame
        self.frame_mono: float | None = None
        self.bad_counts: Counter = Counter()
        self.models_received = 0
        self.frames_applied = 0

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

    def on_frame(self, frame: dict, now: float) -> None:
        """A skeleton frame was applied (after the jitter buffer)."""
        self.frame, self.frame_mono = frame, now
        self.frames_applied += 1

    def bad(self, topic: str, reason: str) -> None:
        self.bad_counts[(topic, reason)] += 1

    @property
    def bad_total(self) -> int:
        return sum(self.bad_counts.values())

    # -- outputs
    def state(self, now: float) -> str:
        if self.model is None:
            return WAITING_MODEL
        if self.frame is None:
            return WAITING_SKELETON
        if now - self.frame_mono > self.pause_after_s:
            return PAUSED
        return LIVE

    def message(self, now: float) -> str:
        """The line shown to the user ('' when live)."""
        s = self.state(now)
        if s == LIVE:
            return ""
        if s == PAUSED:
            return f"{PAUSED} - last frame {now - self.frame_mono:.1f} s ago"
        return s

    def swap(self, now: float) -> Swap:
        if self._swap_t0 is None or self.old_model is None:
            return Swap(None, self.model, 1.0)
        a = (now - self._swap_t0) / self.swap_s if self.swap_s > 0 else 1.0
        if a >= 1.0:
            self.old_model, self._swap_t0 = None, None
            return Swap(None, self.model, 1.0)
        a = max(a, 0.0)
        return Swap(self.old_model, self.model, a * a * (3 - 2 * a))
