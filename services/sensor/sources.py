"""The sensor's settings -> the configured Source, and the errors that mean bad input.

A Source has ``name``, ``calibration`` (a :class:`bodycast.camera.Calibration` or None) and
``frames()`` yielding :class:`~services.sensor.frame.SensorFrame`, and ``has_bodies`` (False:
it never gives sensor.bodies / sensor.body_index, so the sensor leaves those topics to
``bodycast pose``); each source module is imported only when asked for (the synthetic one pulls
in the renderer, k4a-recording PyAV, k4a / realsense / kinect2 their vendors' SDKs, which live in
the device environment ``.venv-device``).
"""
from __future__ import annotations

from .errors import SourceError

SOURCES = ("synthetic", "skeleton-file", "k4a-recording", "k4a", "realsense", "kinect2")
#: sources whose SDK lives in the device environment (.venv-device; see bodycast.cli)
DEVICE_SOURCES = {"k4a": "pyk4a", "realsense": "pyrealsense2", "kinect2": "pykinect2"}
#: the topics a source's own body tracking gives (off with --no-bodies, or a camera without it)
BODY_TOPICS = ("sensor.bodies", "sensor.body_index")

#: what a source raises for bad settings or input: the main prints ``str(e)`` and exits 2
SOURCE_ERRORS = (SourceError, ValueError, FileNotFoundError)


def imperfections(cfg) -> dict:
    """The synthetic sensor's imperfection switches: each one on when it and the master switch are."""
    on = cfg.imperfections
    return {"depth_noise": on and cfg.depth_noise, "flying_pixels": on and cfg.flying_pixels,
            "joint_jitter": on and cfg.joint_jitter, "inferred_joints": on and cfg.inferred_joints}


def make_source(cfg, start_ns: int = 0):
    """The configured Source (imports only the one asked for). Raises one of :data:`SOURCE_ERRORS`.

    start_ns: wall-clock stamp (ns) of the synthetic source's frame 0 (file sources keep the
    stamps recorded in the file)."""
    if cfg.source == "synthetic":
        from .synthetic import SyntheticSource
        return SyntheticSource(session=cfg.session, imperfections=imperfections(cfg), truth=cfg.truth, fps=cfg.fps,
                               seed=cfg.seed, person=cfg.person or None, joint_map=cfg.joint_map or None,
                               distance_m=cfg.distance, start_ns=start_ns, gait=cfg.gait, color=cfg.color)
    if cfg.source in ("skeleton-file", "k4a-recording"):
        if not cfg.input:
            raise ValueError(f"--source {cfg.source} needs --input FILE")
        if cfg.source == "skeleton-file":
            from .skeleton_source import SkeletonFileSource
            return SkeletonFileSource(cfg.input)
        from .k4a import K4aSource
        return K4aSource(cfg.input)
    if cfg.source == "k4a":
        from .k4a_sdk import make_k4a_source
        return make_k4a_source(cfg.input, cfg.device)
    if cfg.source == "realsense":
        from .realsense import make_realsense_source
        return make_realsense_source(cfg.input, cfg.device)
    if cfg.source == "kinect2":
        from .kinect2 import make_kinect2_source
        return make_kinect2_source(cfg.device)
    raise ValueError(f"unknown source {cfg.source!r} (choose from {', '.join(SOURCES)})")


def has_bodies(source, cfg) -> bool:
    """Does the sensor publish sensor.bodies / sensor.body_index for this source and settings?"""
    return bool(getattr(source, "has_bodies", True)) and bool(getattr(cfg, "bodies", True))


class WithoutBodies:
    """A source's frames without sensor.bodies / sensor.body_index (``--no-bodies`` recordings)."""

    has_bodies = False

    def __init__(self, source):
        self.source = source
        self.name, self.calibration = source.name, source.calibration
        self.n_frames = getattr(source, "n_frames", None)

    def frames(self):
        for f in self.source.frames():
            f.bodies = f.body_index = None
            yield f
