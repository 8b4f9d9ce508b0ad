"""What every sensor source yields: one capture instant, published on all sensor topics with
the same ``seq`` and ``stamp_ns`` (see schemas/*.json for each topic's fields)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator, Protocol

import numpy as np

from bodycast.camera import Calibration


@dataclass
class SensorFrame:
    seq: int
    stamp_ns: int  # capture time, ns; sources replaying files keep the recorded spacing
    bodies: list[dict] | None = None  # body.json field maps (position_m (25, 3) float32 metres, ...)
    color_bgr: np.ndarray | None = None  # (H, W, 3) uint8, colour camera grid
    depth_mm: np.ndarray | None = None  # (H, W) uint16 millimetres, depth camera grid, 0 = none
    body_index: np.ndarray | None = None  # (H, W) uint8, 255 = background
    truth: dict | None = None  # truth.json field map (synthetic source only)


class Source(Protocol):
    name: str  # "synthetic" | "skeleton-file" | "k4a-recording"
    calibration: Calibration | None  # published latched on sensor.calibration when not None

    def frames(self) -> Iterator[SensorFrame]:
        """Frames in order; the sensor main paces them by stamp_ns (or not, when recording)."""
        ...
