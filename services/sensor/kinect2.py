"""The ``kinect2`` source: the thesis's camera, Kinect v2 through the Kinect for Windows SDK 2.0
and ``pykinect2`` (Windows only: ``pip install pykinect2 comtypes`` beside the SDK). It gives
colour, depth, body index and the 25-joint bodies natively, so no pose service is needed; the
sensor runs natively on that Windows host and publishes to the containers on the other hosts
(``BODYCAST_BIND=0.0.0.0``, ``BODYCAST_HOST_SENSOR=<windows host>`` on them).

**Never run against a device here** (no Windows, no Kinect v2): the frame conversion below is
plain functions tested on recorded arrays (tests/test_sensor_kinect2.py: the kinectron skeleton
recording replayed through pykinect2-shaped structures, images through flat SDK buffers); the
live part (:class:`Kinect2Live`) follows pykinect2's documented API and is untested.

The SDK's conventions already are bodycast's (:mod:`bodycast.camera`): mirrored images, camera
space +X the sensor's left, +Y up, +Z forward, metres; joint orientations x, y, z, w with +Y
along the bone ending at the joint; tracking states 0/1/2; body index 0-5, 255 = none. Colour
comes as 1920x1080 BGRA, depth 512x424 uint16 mm, body index 512x424 uint8, all flat. The depth
intrinsics come from the SDK's coordinate mapper (focal lengths, principal point, radial
k2/k4/k6); the colour camera's are not exposed, so the nominal ones are published with them.
"""
from __future__ import annotations

import sys
import time

import numpy as np

from bodycast.camera import KINECT2_COLOR, KINECT2_DEPTH_TO_COLOR_T_M, Calibration, Intrinsics
from bodycast.skeleton import LEAVES, MAX_BODIES, N_JOINTS

from .errors import NoDeviceError
from .frame import SensorFrame
from .retry import DeviceLost, LiveSource

COLOR_SIZE, DEPTH_SIZE = (1920, 1080), (512, 424)


def color_frame(flat: np.ndarray, size=COLOR_SIZE) -> np.ndarray:
    """Flat BGRA uint8 (W*H*4,) -> (H, W, 3) uint8 BGR."""
    w, h = size
    a = np.asarray(flat, np.uint8)
    if a.size != w * h * 4:
        raise ValueError(f"colour frame has {a.size} bytes, expected {w}x{h}x4")
    return np.ascontiguousarray(a.reshape(h, w, 4)[..., :3])


def _grid(flat: np.ndarray, dtype, size, what: str) -> np.ndarray:
    w, h = size
    a = np.asarray(flat, dtype)
    if a.size != w * h:
        raise ValueError(f"{what} frame has {a.size} values, expected {w}x{h}")
    return a.reshape(h, w).copy()


def depth_frame(flat: np.ndarray, size=DEPTH_SIZE) -> np.ndarray:
    """Flat uint16 millimetres (W*H,) -> (H, W) uint16."""
    return _grid(flat, np.uint16, size, "depth")


def body_index_frame(flat: np.ndarray, size=DEPTH_SIZE) -> np.ndarray:
    """Flat uint8 (W*H,) -> (H, W) uint8 (0-5 a body, 255 none)."""
    return _grid(flat, np.uint8, size, "body index")


def body_fields(body, body_number: int) -> dict | None:
    """A pykinect2 body (``is_tracked``, ``tracking_id``, ``joints[j].Position.x/y/z`` and
    ``.TrackingState``, ``joint_orientations[j].Orientation.x/y/z/w``) -> a body.json field map,
    None when it is not tracked. Leaf joints get zero quaternions (as the schema wants)."""
    if not body.is_tracked:
        return None
    pos = np.zeros((N_JOINTS, 3), np.float32)
    rot = np.zeros((N_JOINTS, 4), np.float32)
    st = np.zeros(N_JOINTS, np.uint8)
    for j in range(N_JOINTS):
        jt = body.joints[j]
        pos[j] = (jt.Position.x, jt.Position.y, jt.Position.z)
        st[j] = min(max(int(jt.TrackingState), 0), 2)
        o = body.joint_orientations[j].Orientation
        rot[j] = (o.x, o.y, o.z, o.w)
    rot[list(LEAVES)] = 0.0
    if not (np.isfinite(pos).all() and np.isfinite(rot).all()):
        return None
    return {"tracking_id": int(body.tracking_id) & 0x7FFFFFFFFFFFFFFF, "body_number": int(body_number),
            "position_m": pos, "orientation_xyzw": rot, "tracking_state": st, "has_orientation": True}


def bodies_fields(bodies) -> list[dict]:
    """The SDK's six body slots -> the tracked ones' field maps (slot = body_number)."""
    out = []
    for i, b in enumerate(list(bodies)[:MAX_BODIES]):
        f = body_fields(b, i) if b is not None else None
        if f is not None:
            out.append(f)
    return out


def calibration_from_mapper(ci) -> Calibration:
    """The SDK's CameraIntrinsics (FocalLengthX/Y, PrincipalPointX/Y, RadialDistortionSecond /
    Fourth / SixthOrder) -> Calibration: those depth intrinsics, nominal colour intrinsics."""
    depth = Intrinsics(DEPTH_SIZE[0], DEPTH_SIZE[1], float(ci.FocalLengthX), float(ci.FocalLengthY),
                       float(ci.PrincipalPointX), float(ci.PrincipalPointY),
                       np.array([ci.RadialDistortionSecondOrder, ci.RadialDistortionFourthOrder, 0.0, 0.0,
                                 ci.RadialDistortionSixthOrder], np.float64))
    return Calibration(depth, Intrinsics(**KINECT2_COLOR), np.eye(3), np.array(KINECT2_DEPTH_TO_COLOR_T_M), "kinect2")


class Kinect2Device:
    """The live sensor through pykinect2 (retry protocol of :mod:`services.sensor.retry`)."""

    def __init__(self, runtime_module, kinect_module):
        self.R, self.K = runtime_module, kinect_module
        self.k = None
        self.depth = self.index = self.color = None
        self.bodies: list = []

    def open(self) -> None:
        K = self.K
        self.k = self.R.PyKinectRuntime(K.FrameSourceTypes_Color | K.FrameSourceTypes_Depth
                                        | K.FrameSourceTypes_BodyIndex | K.FrameSourceTypes_Body)

    def read(self) -> SensorFrame | None:
        k = self.k
        if not k._sensor.IsAvailable:
            raise DeviceLost("sensor not available")
        if k.has_new_body_frame():
            bf = k.get_last_body_frame()
            self.bodies = bodies_fields(bf.bodies if bf is not None else [])
        if k.has_new_color_frame():
            self.color = color_frame(k.get_last_color_frame())
        if k.has_new_body_index_frame():
            self.index = body_index_frame(k.get_last_body_index_frame())
        if not k.has_new_depth_frame():
            time.sleep(0.002)
            return None
        depth = depth_frame(k.get_last_depth_frame())
        return SensorFrame(seq=0, stamp_ns=time.time_ns(), bodies=list(self.bodies), color_bgr=self.color,
                           depth_mm=depth, body_index=self.index)

    def close(self) -> None:
        if self.k is not None:
            k, self.k = self.k, None
            k.close()


class Kinect2Live(LiveSource):
    name, label = "kinect2", "Kinect v2"
    has_bodies = True

    def __init__(self, runtime_module, kinect_module):
        self.device = Kinect2Device(runtime_module, kinect_module)
        self.device.open()
        self.calibration = calibration_from_mapper(self.device.k._mapper.GetDepthCameraIntrinsics())


def make_kinect2_source(device: str = ""):
    """Source ``kinect2`` (one sensor per PC: ``device`` is ignored). NoDeviceError off Windows,
    without pykinect2, or with no sensor available."""
    if sys.platform != "win32":
        raise NoDeviceError(f"--source kinect2 needs Windows with the Kinect for Windows SDK 2.0 and pykinect2 "
                            f"(this is {sys.platform}); elsewhere use k4a or realsense with bodycast pose")
    try:
        from pykinect2 import PyKinectRuntime, PyKinectV2
    except Exception as e:
        raise NoDeviceError(f"--source kinect2 needs pykinect2 (pip install pykinect2 comtypes): {e}") from None
    src = Kinect2Live(PyKinectRuntime, PyKinectV2)
    t0 = time.monotonic()
    while not src.device.k._sensor.IsAvailable:
        if time.monotonic() - t0 > 3.0:
            src.device.close()
            raise NoDeviceError("no Kinect v2 sensor found")
        time.sleep(0.1)
    return src
