"""When the segmenter meshes (builds a view from every frame) and when it idles.

A view (mask, mesh, texture, quality, facing) costs about 19 ms a frame: 38 % of a core at
30 Hz. Only three things use one: the automatic capture while it searches for a front and a
back view, a manual ``bodycast capture front|back`` (it takes the newest view, so it needs a
fresh one), and a scan.view *consumer* (the viewer's compare mode, ``bodycast topic echo``, a
recorder, ``bodycast tap --demand scan.view``: :attr:`bodycast.bus.Publisher.consumers`). A tap
only *watches* (``bodycast tap``, ``bodycast topic hz|bw|list``: the empty-prefix subscription
of :mod:`bodycast.latch`, scan.view is ``on_demand`` in the registry): it counts the views that
flow and asks for none, so it never keeps the segmenter meshing. With none of the three the
segmenter idles: frames are still paired (cheap) and then dropped, counted as ``frames_idle``.
``bodycast capture reset`` re-arms the automatic capture, and so meshing.
"""
from __future__ import annotations

import logging

from bodycast.log import event

MESHING = "meshing"
IDLE = "idle"


def decide(searching: bool, manual_waiting: bool, view_consumers: int, auto_capture: bool = True) -> tuple[str, str]:
    """(state, why) from what wants a view now.

    ``searching``: the automatic capture is armed and has not captured yet; ``manual_waiting``: a
    ``front``/``back`` command waits for a fresh view; ``view_consumers``: scan.view subscriptions
    that want views (watchers, the taps, are not counted)."""
    if manual_waiting:
        return MESHING, "manual capture requested"
    if searching:
        return MESHING, "auto capture searching for a front and a back view"
    if view_consumers > 0:
        return MESHING, "scan.view consumer subscribed"
    if auto_capture:
        return IDLE, "captured; no scan.view consumer"
    return IDLE, "auto capture off; no scan.view consumer"


class Activity:
    """The segmenter's state over time: logs each change, counts the frames it idled through."""

    def __init__(self, log: logging.Logger | None = None):
        self.log = log or logging.getLogger("segmenter")
        self.state: str | None = None
        self.why = ""
        self.since = 0.0  # time.monotonic() of the last change, s
        self.view_consumers = 0
        self.view_watchers = 0
        self.frames_idle = 0

    def update(self, seg, manual_waiting: bool, view_consumers: int, now: float, view_watchers: int = 0) -> bool:
        """Decide for the frames at hand (``seg`` a :class:`~services.segmenter.pipeline.Segmenter`);
        True = mesh them. ``view_watchers`` (taps) are only reported."""
        state, why = decide(seg.p.auto_capture and not seg.captured, manual_waiting, view_consumers,
                            seg.p.auto_capture)
        self.view_consumers, self.view_watchers = view_consumers, view_watchers
        if (state, why) != (self.state, self.why):
            if self.state == IDLE and state == MESHING:
                # motion is measured against the previous view's joints: after a pause that view is
                # stale (the same reset as when the tracked body changes)
                seg.prev_joints = None
            event(self.log, logging.INFO, state, why=why, frames_idle=self.frames_idle, view_watchers=view_watchers)
            self.state, self.why, self.since = state, why, now
        return state == MESHING

    def skip(self, n: int) -> None:
        self.frames_idle += n

    def status(self, now: float) -> dict:
        return {"state": self.state, "state_why": self.why, "state_for_s": round(now - self.since, 1),
                "frames_idle": self.frames_idle, "view_consumers": self.view_consumers,
                "view_watchers": self.view_watchers}
