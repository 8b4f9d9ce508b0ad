"""Synthetic sessions for the segmenter tests, rendered once per test process (cached)."""
from __future__ import annotations

import functools

from services.segmenter.pairing import FrameSet

FPS = 15  # half the sensor rate: the selection logic runs on sensor time, so fewer frames suffice


@functools.cache
def source(session: str = "quick", imperfections: bool = True, truth: bool = False, fps: float = FPS):
    from services.sensor.synthetic import SyntheticSource
    return SyntheticSource(session=session, imperfections=imperfections, truth=truth, fps=fps, seed=0)


@functools.cache
def session_frames(session: str = "quick", imperfections: bool = True, fps: float = FPS) -> tuple:
    return tuple(source(session, imperfections, False, fps).frames())


@functools.cache
def truth_frame(session: str, t_s: float, imperfections: bool):
    """One frame with ground truth (posed mesh vertices and faces, camera space)."""
    return source(session, imperfections, True).frame_at(t_s, truth_faces=True)


def frameset(f) -> FrameSet:
    """A sensor.frame.SensorFrame as the segmenter's FrameSet (same attributes)."""
    return FrameSet(seq=f.seq, stamp_ns=f.stamp_ns, bodies=f.bodies, color_bgr=f.color_bgr, depth_mm=f.depth_mm,
                    body_index=f.body_index)
