"""The ``realsense`` source: Intel RealSense D4xx through ``pyrealsense2`` (its wheel includes
librealsense): a live camera (``--device`` serial number or index) or ``.bag`` playback
(``--input``, as ``rs-record`` / the RealSense Viewer write them).

Depth stays on the depth camera's grid with the calibration published (depth and colour
intrinsics, depth -> colour extrinsics), as Kinect v2 does; the device's depth scale (metres
per unit, 0.001 on most D4xx) turns raw z16 units into millimetres. Images are mirrored and
the calibration converted to Kinect axes (:mod:`services.sensor.device_axes`). RealSense
distortion models Brown-Conrady and its "inverse" variant carry OpenCV-ordered coefficients
(k1, k2, p1, p2, k3; zero on the D4xx streams seen so far) and are passed on as Brown-Conrady.
No body tracking (``has_bodies`` False: run ``bodycast pose``). Live, a lost camera is reopened
(:mod:`services.sensor.retry`).
"""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Iterator

import numpy as np

from bodycast.camera import Calibration, Intrinsics

from .device_axes import mirror_image, mirrored_extrinsics, mirrored_intrinsics
from .errors import NoDeviceError, SourceError
from .frame import SensorFrame
from .retry import DeviceLost, LiveSource

log = logging.getLogger("sensor")

LIVE_DEPTH = (640, 480, 30)  # every D4xx has these modes
LIVE_COLOR = (1280, 720, 30)


def load_sdk():
    try:
        import pyrealsense2 as rs
    except Exception as e:
        raise ImportError(f"pyrealsense2 cannot load here: {type(e).__name__}: {e}") from None
    return rs


def intrinsics_of(i) -> Intrinsics:
    """rs.intrinsics (width, height, fx, fy, ppx, ppy, coeffs) -> Kinect-convention Intrinsics."""
    return mirrored_intrinsics(i.width, i.height, i.fx, i.fy, i.ppx, i.ppy, list(i.coeffs)[:5])


def extrinsics_of(e) -> tuple[np.ndarray, np.ndarray]:
    """rs.extrinsics (rotation column-major, translation metres; p_to = R p_from + t) -> Kinect axes."""
    R = np.asarray(e.rotation, np.float64).reshape(3, 3).T  # column-major
    return mirrored_extrinsics(R, np.asarray(e.translation, np.float64))


def stream_calibration(depth, color, source: str = "realsense") -> Calibration:
    """Depth and colour rs.video_stream_profile -> Calibration (intrinsics, depth -> colour)."""
    return Calibration(intrinsics_of(depth.get_intrinsics()), intrinsics_of(color.get_intrinsics()),
                       *extrinsics_of(depth.get_extrinsics_to(color)), source)


def profile_calibration(profile, source: str = "realsense") -> Calibration:
    """A started pipeline profile -> Calibration (depth and colour streams)."""
    rs = load_sdk()
    return stream_calibration(profile.get_stream(rs.stream.depth).as_video_stream_profile(),
                              profile.get_stream(rs.stream.color).as_video_stream_profile(), source)


_PLAYBACK_CONTEXT = None


def playback_context(rs):
    """The one librealsense context every ``.bag`` playback of this process uses. With a new
    context per pipeline, and a pipeline started only to read the calibration, librealsense
    2.59.1 crashed in one of its own threads now and then (SIGSEGV/SIGABRT: 3 of 4 runs of 60
    open-and-play cycles beside a CPU hog); one context and a calibration read without streaming
    ran 340 cycles without a crash."""
    global _PLAYBACK_CONTEXT
    if _PLAYBACK_CONTEXT is None:
        _PLAYBACK_CONTEXT = rs.context()
    return _PLAYBACK_CONTEXT


def file_calibration(rs, path: Path) -> tuple[Calibration, float]:
    """A ``.bag`` file -> (Calibration, depth scale in metres per unit), read from its recorded
    stream profiles without starting a stream; SourceError for a file that is not a RealSense
    recording or lacks a depth or colour stream."""
    ctx = playback_context(rs)
    try:
        dev = ctx.load_device(str(path))
    except RuntimeError as e:
        raise SourceError(path, f"not a RealSense recording (librealsense: {e})") from None
    try:
        streams, scale = {}, None
        for sensor in dev.query_sensors():
            if sensor.is_depth_sensor():
                scale = float(sensor.as_depth_sensor().get_depth_scale())
            for sp in sensor.get_stream_profiles():
                if sp.is_video_stream_profile():
                    streams.setdefault(sp.stream_type(), sp.as_video_stream_profile())
        if rs.stream.depth not in streams or rs.stream.color not in streams:
            raise SourceError(path, "needs a depth and a colour stream")
        return stream_calibration(streams[rs.stream.depth], streams[rs.stream.color]), scale or 0.001
    finally:
        ctx.unload_device(str(path))


def depth_to_mm(raw: np.ndarray, depth_scale_m: float) -> np.ndarray:
    """(H, W) uint16 z16 units -> (H, W) uint16 millimetres (0 stays 0; rounded, clipped)."""
    raw = np.asarray(raw)
    if abs(depth_scale_m - 0.001) < 1e-9:  # the common case: already millimetres
        return raw.astype(np.uint16, copy=True)
    mm = np.rint(raw.astype(np.float64) * (depth_scale_m * 1000.0))
    return np.clip(mm, 0, 65535).astype(np.uint16)


def color_to_bgr(data: np.ndarray, fmt: str) -> np.ndarray:
    """A colour frame's array in its stream format (rgb8, bgr8, rgba8, bgra8, yuyv) -> BGR."""
    import cv2

    conv = {"rgb8": cv2.COLOR_RGB2BGR, "rgba8": cv2.COLOR_RGBA2BGR, "bgra8": cv2.COLOR_BGRA2BGR,
            "yuyv": cv2.COLOR_YUV2BGR_YUYV}
    if fmt == "bgr8":
        return np.ascontiguousarray(data)
    if fmt not in conv:
        raise ValueError(f"unsupported colour format {fmt}")
    return cv2.cvtColor(np.asarray(data), conv[fmt])


def frameset_frame(fs, depth_scale_m: float, seq: int, t0_ms: float | None = None) -> SensorFrame:
    """An rs.composite_frame -> SensorFrame (mirrored; stamp = frame timestamp ms - t0_ms, in ns)."""
    d, c = fs.get_depth_frame(), fs.get_color_frame()
    depth = color = None
    if d:
        depth = mirror_image(depth_to_mm(np.asanyarray(d.get_data()), depth_scale_m))
    if c:
        fmt = str(c.get_profile().format()).split(".")[-1]
        color = mirror_image(color_to_bgr(np.asanyarray(c.get_data()), fmt))
    ts = fs.get_timestamp()
    return SensorFrame(seq=seq, stamp_ns=int(round((ts - (t0_ms if t0_ms is not None else ts)) * 1e6)),
                       color_bgr=color, depth_mm=depth)


class RealsensePlayback:
    """Source ``realsense --input FILE.bag``: every frame set of the file, as fast as it reads."""

    name = "realsense"
    has_bodies = False
    #: how long a frame may take to come before the file counts as unreadable (ms; a loaded
    #: machine took over a second for the first one)
    read_timeout_ms = 10_000
    attempts = 3

    def __init__(self, path: str):
        self.rs = load_sdk()
        self.path = Path(path)
        if not self.path.is_file():
            raise SourceError(self.path, "no such file" if not self.path.exists() else "not a file")
        self.calibration, self.depth_scale_m = file_calibration(self.rs, self.path)

    def _start(self):
        rs = self.rs
        pipe, cfg = rs.pipeline(playback_context(rs)), rs.config()
        try:
            cfg.enable_device_from_file(str(self.path), repeat_playback=False)
            prof = pipe.start(cfg)
        except RuntimeError as e:
            raise SourceError(self.path, f"not a RealSense recording (librealsense: {e})") from None
        playback = prof.get_device().as_playback()
        playback.set_real_time(False)
        return pipe, playback

    def frames(self) -> Iterator[SensorFrame]:
        # librealsense 2.59.1 now and then ends a playback without handing over a frame (2 of 40
        # plays of the one-frame test file beside a CPU hog): a play that gave none is tried again
        for attempt in range(1, self.attempts + 1):
            seq = yield from self._play()
            if seq:
                return
            if attempt < self.attempts:
                log.warning("%s: the playback gave no frame (try %d of %d); playing it again",
                            self.path, attempt, self.attempts)
        raise SourceError(self.path, "no frame could be read")

    def _play(self):
        """Yield every frame set of one pass over the file; return how many there were."""
        pipe, playback = self._start()
        seq, t0, waited_ms, step_ms = 0, None, 0, 250
        try:
            while True:
                ok, fs = pipe.try_wait_for_frames(step_ms)
                if not ok:  # the end of the file, or a slow read
                    waited_ms += step_ms
                    if playback.current_status() == self.rs.playback_status.stopped or waited_ms >= self.read_timeout_ms:
                        return seq
                    continue
                waited_ms = 0
                t0 = fs.get_timestamp() if t0 is None else t0
                yield frameset_frame(fs, self.depth_scale_m, seq, t0)
                seq += 1
        finally:
            pipe.stop()


class RealsenseDevice:
    """A live RealSense camera by serial (the retry protocol of :mod:`services.sensor.retry`)."""

    def __init__(self, rs, serial: str):
        self.rs, self.serial = rs, serial
        self.pipe = self.profile = None
        self.depth_scale_m = 0.001

    def open(self) -> None:
        rs = self.rs
        cfg = rs.config()
        cfg.enable_device(self.serial)
        cfg.enable_stream(rs.stream.depth, *LIVE_DEPTH[:2], rs.format.z16, LIVE_DEPTH[2])
        cfg.enable_stream(rs.stream.color, *LIVE_COLOR[:2], rs.format.bgr8, LIVE_COLOR[2])
        pipe = rs.pipeline()
        try:
            self.profile = pipe.start(cfg)
        except RuntimeError as e:
            raise DeviceLost(f"cannot start RealSense {self.serial}: {e}") from None
        self.pipe = pipe
        self.depth_scale_m = float(self.profile.get_device().first_depth_sensor().get_depth_scale())

    def read(self) -> SensorFrame | None:
        try:
            ok, fs = self.pipe.try_wait_for_frames(2000)
        except RuntimeError as e:
            raise DeviceLost(str(e)) from None
        if not ok:
            if not any(d.get_info(self.rs.camera_info.serial_number) == self.serial
                       for d in self.rs.context().query_devices()):
                raise DeviceLost("unplugged")
            return None
        return frameset_frame(fs, self.depth_scale_m, 0)

    def close(self) -> None:
        if self.pipe is not None:
            p, self.pipe = self.pipe, None
            p.stop()


def find_serial(rs, device: str) -> str:
    """``--device`` (empty, an index or a serial number) -> the camera's serial; NoDeviceError."""
    devs = list(rs.context().query_devices())
    if not devs:
        raise NoDeviceError("no RealSense device found")
    serials = [d.get_info(rs.camera_info.serial_number) for d in devs]
    if not device:
        return serials[0]
    if device in serials:
        return device
    if device.isdigit() and int(device) < len(serials):
        return serials[int(device)]
    raise NoDeviceError(f"no RealSense device with serial or index {device!r} (found: {', '.join(serials)})")


class RealsenseLive(LiveSource):
    """Source ``realsense`` without ``--input``: depth 640x480 + colour 1280x720 at 30 fps."""

    name, label = "realsense", "RealSense"
    has_bodies = False

    def __init__(self, device: str = ""):
        rs = load_sdk()
        self.device = RealsenseDevice(rs, find_serial(rs, device))
        self.device.open()
        self.calibration = profile_calibration(self.device.profile)


def make_realsense_source(path: str = "", device: str = ""):
    try:
        load_sdk()
    except ImportError as e:
        raise NoDeviceError(f"--source realsense needs pyrealsense2: {e} (it lives in .venv-device: "
                            "run scripts/setup.sh)") from None
    return RealsensePlayback(path) if path else RealsenseLive(device)
