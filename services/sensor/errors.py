"""The sensor sources' errors: :class:`SourceError` for bad input (malformed, truncated, unknown
files; its home is :mod:`bodycast.errors`, shared with the floor's skeleton-file readers) and
:class:`NoDeviceError` for a missing camera.

``str(SourceError)`` reads ``FILE:LINE: field F: message`` (``FILE: ...`` when no line applies,
``field F:`` left out when no field does), so the sensor main can print it and exit 2 without a
traceback.
"""
from __future__ import annotations

from bodycast.errors import SourceError

__all__ = ["NoDeviceError", "SourceError"]


class NoDeviceError(ValueError):
    """A live camera source found no device (or not the one asked for), or its SDK is missing:
    one line for the user (``bodycast sensor: no RealSense device found``), exit 2."""
