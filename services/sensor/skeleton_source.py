"""The ``skeleton-file`` source: a recorded Kinect v2 skeleton file (read by
:mod:`bodycast.skeleton_file`, formats in its docstring) replayed into ``sensor.bodies``.

Calibration: these files carry no camera model, but their coordinates are Kinect v2 camera space,
so the source publishes the nominal Kinect v2 calibration (:func:`bodycast.camera.kinect2`,
source ``"skeleton-file"``) so that viewers can draw the joints over a virtual Kinect image.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Iterator

from bodycast.camera import Calibration, kinect2
from bodycast.skeleton_file import read_skeleton_file

from .frame import SensorFrame


class SkeletonFileSource:
    """Source ``skeleton-file``: a recorded Kinect v2 skeleton file, parsed eagerly (errors show at
    construction), replayed as frames with only ``bodies`` set.

    ``stamp_ns`` follows the recorded timestamps: kinectron ``record_timestamp`` ms x 1e6, CSV ticks x
    100, NTU ``seq`` x 1e9/30 — so the first frame carries the file's first timestamp and the main
    paces replay by the deltas. ``seq`` runs 0..frame_count-1.

    Attributes: ``format`` (one of :data:`bodycast.skeleton_file.FORMATS`), ``frame_count``,
    ``has_orientation`` (False for the positions-only CSV), ``duration_s`` (first to last stamp),
    ``calibration`` (nominal Kinect v2).
    """

    name = "skeleton-file"

    def __init__(self, path: str | os.PathLike, fmt: str | None = None):
        self.path = Path(path)
        self.format, self._frames = read_skeleton_file(self.path, fmt)
        self.frame_count = len(self._frames)
        self.n_frames = self.frame_count  # the name the sensor main's progress bar looks for
        self.has_orientation = self.format != "labanotation-csv"
        self.duration_s = (self._frames[-1].stamp_ns - self._frames[0].stamp_ns) / 1e9
        self.calibration: Calibration | None = kinect2("skeleton-file")

    def __len__(self) -> int:
        return self.frame_count

    def frames(self) -> Iterator[SensorFrame]:
        """SensorFrames in file order: ``bodies`` = list of body field maps (arrays read-only)."""
        for seq, fr in enumerate(self._frames):
            yield SensorFrame(seq=seq, stamp_ns=fr.stamp_ns, bodies=[dict(b) for b in fr.bodies])
