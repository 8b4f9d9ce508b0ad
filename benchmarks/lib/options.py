"""Argument types the benchmarks' parsers share: bad values are usage errors (one line, exit 2)
before any work starts, never a traceback halfway through a run."""
from __future__ import annotations

import argparse
import os
from pathlib import Path

from bodycast import paths


def positive_int(s: str) -> int:
    """An integer >= 1 (frame counts, repeats, receivers)."""
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} is not an integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"{v} must be at least 1")
    return v


def positive_float(s: str) -> float:
    """A finite number > 0 (error bounds, rates, delays)."""
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} is not a number") from None
    if not v > 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"{s} must be a positive number")
    return v


def input_file(s: str) -> str:
    """A path to a readable regular file."""
    p = Path(s)
    if not p.is_file():
        raise argparse.ArgumentTypeError(f"{s}: no such file" if not p.exists() else f"{s}: not a file")
    if not os.access(p, os.R_OK):
        raise argparse.ArgumentTypeError(f"{s}: not readable")
    return s


def kinectron_recording() -> Path:
    """The default skeleton recording of the latency, fan-out and viewer benchmarks: kinectron's
    ``recorded_skeleton.json`` in the third-party data folder (:func:`bodycast.paths.shared_data_dir`).
    Raises FileNotFoundError naming the file when it is absent."""
    p = paths.shared_data_dir() / "kinect2-skeleton" / "recorded_skeleton.json"
    if not p.is_file():
        raise FileNotFoundError(f"{p}: default recording not found (pass --input FILE, or point the data folder "
                                f"elsewhere: see bodycast.paths.shared_data_dir)")
    return p


def skeleton_file(s: str) -> str:
    """A skeleton recording the sensor's skeleton-file source reads, checked by reading it (so a
    benchmark that hands it to child processes fails here, not after its timeouts)."""
    from bodycast.skeleton_file import read_skeleton_file

    input_file(s)
    try:
        read_skeleton_file(s)
    except ValueError as e:  # the sensor's SourceError: "FILE:LINE: field F: message"
        raise argparse.ArgumentTypeError(str(e)) from None
    return s
