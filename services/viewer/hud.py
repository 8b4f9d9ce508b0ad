"""Heads-up display figures: render fps, skeleton latency, skeleton kbit/s, frames lost, scan.

:class:`HudStats` is fed by the loop (plain numbers, no rendering) and :meth:`HudStats.lines`
gives the text the renderer draws (toggle with ``h``).

* render fps: frames drawn in the last second (on the step's clock: a video's own);
* skeleton latency, in measured parts (each the median of the last 30 frames, ms):
  ``network``: receive time minus the frame's header ``stamp_ns`` (sensor capture, wall clock;
  needs synchronised clocks across hosts), of the skeleton messages read as they arrived: one
  that waited unread while the viewer rendered would count the render as network (when every
  recent message waited, those count, for want of better); ``buffer``: arrival to applied
  (the jitter buffer's wait, monotonic clock), frames applied; ``render``: applied to the render
  call's return (skinning and drawing), frames rendered. Their sum is sensor to screen, less any
  wait for a render that a frame left out of ``network`` had;
* skeleton kbit/s: serialized bytes of skeleton messages received in the last second;
* frames lost: transport sequence gaps + frames the decoder could not use (gap until keyframe) +
  frames dropped late by the jitter buffer;
* scan: id, vertices, triangles, and the size of the scan message that brought it.
"""
from __future__ import annotations

from collections import deque

import numpy as np


class HudStats:
    def __init__(self, window_s: float = 1.0):
        self.window_s = window_s
        self._render: deque = deque()
        self._skel: deque = deque()  # (mono, nbytes)
        self._lat: deque = deque(maxlen=30)  # network part: (ms, read as it arrived)
        self._buffer: deque = deque(maxlen=30)  # arrival -> applied, ms
        self._shown: deque = deque(maxlen=30)  # applied -> rendered, ms
        self.lost = 0
        self.scan_line = "scan: none"
        self.method = ""

    def on_render(self, now: float) -> None:
        self._render.append(now)
        while self._render and self._render[0] < now - self.window_s:
            self._render.popleft()

    def on_skeleton(self, nbytes: int, latency_ms: float | None, now: float, prompt: bool = True) -> None:
        """A skeleton message of ``nbytes`` read at ``now`` (monotonic s), ``latency_ms`` after its
        sensor stamp; ``prompt``: read as it arrived, not after waiting through a render."""
        self._skel.append((now, int(nbytes)))
        if latency_ms is not None and np.isfinite(latency_ms):
            self._lat.append((float(latency_ms), bool(prompt)))
        self._trim(now)

    def _network(self) -> list[float]:
        prompt = [ms for ms, ok in self._lat if ok]
        return prompt or [ms for ms, _ in self._lat]

    def on_applied(self, buffer_ms: float) -> None:
        """A frame left the jitter buffer ``buffer_ms`` after it arrived."""
        self._buffer.append(float(buffer_ms))

    def on_shown(self, render_ms: float) -> None:
        """A render with a new frame returned ``render_ms`` after the frame was applied."""
        self._shown.append(float(render_ms))

    def _trim(self, now):
        while self._skel and self._skel[0][0] < now - self.window_s:
            self._skel.popleft()

    def on_scan(self, scan_id: int, n_vertices: int, n_faces: int, nbytes: int) -> None:
        self.scan_line = f"scan {scan_id}: {n_vertices} vertices, {n_faces} triangles, {nbytes / 1000:.0f} kB"

    def fps(self, now: float) -> float:
        """Frames drawn in the second up to the newest render, or up to ``now`` if that is older:
        render instants are on the step's clock (a video's own, behind real time on a slow
        machine), so a window ending at real time would miss them."""
        end = min(now, self._render[-1]) if self._render else now
        r = [t for t in self._render if t > end - self.window_s]
        return len(r) / self.window_s

    def kbit_s(self, now: float) -> float:
        self._trim(now)
        return sum(n for _, n in self._skel) * 8 / 1000 / self.window_s

    def latency_ms(self) -> float | None:
        """The network part (ms; None before a frame)."""
        net = self._network()
        return float(np.median(net)) if net else None

    def parts_ms(self) -> dict:
        """{network, buffer, render}: medians of the last 30 (ms, None where none yet)."""
        return {k: (round(float(np.median(d)), 2) if d else None)
                for k, d in (("network", self._network()), ("buffer", self._buffer), ("render", self._shown))}

    def lines(self, now: float) -> list[str]:
        parts = self.parts_ms()
        lat_s = "-" if parts["network"] is None else " + ".join(
            f"{v:.1f} ms {k}" for k, v in parts.items() if v is not None)
        return [f"render {self.fps(now):.0f} fps" + (f"  ({self.method})" if self.method else ""),
                f"skeleton latency {lat_s}", f"skeleton {self.kbit_s(now):.1f} kbit/s",
                f"frames lost {self.lost}", self.scan_line]
