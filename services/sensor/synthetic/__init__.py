"""Synthetic Kinect v2: a rigged human rendered into depth, body index, colour and skeleton.

``from services.sensor.synthetic import SyntheticSource`` (see session.py).
"""
from .session import SyntheticSource

__all__ = ["SyntheticSource"]
