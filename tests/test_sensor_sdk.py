"""The vendors' SDK sources, on the real recordings: Azure Kinect SDK playback (pyk4a-bundle)
against the PyAV reader, RealSense .bag playback (pyrealsense2), and one line when no camera is
attached. The SDKs live in .venv-device (numpy < 2): there these run (tests/test_device_env.py
runs them); in the main environment they skip, and the PyAV fallback is checked instead."""
from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from helpers_data import K4A_MKV, needs_data, shared_data
from services.sensor.errors import NoDeviceError

BAG = "realsense/single_depth_color_640x480.bag"


def _loads(mod: str) -> bool:
    if importlib.util.find_spec(mod) is None:
        return False
    try:
        importlib.import_module(mod)
        return True
    except Exception:
        return False


needs_k4a = pytest.mark.skipif(not _loads("pyk4a"), reason="pyk4a-bundle not loadable here (it lives in .venv-device)")
needs_rs = pytest.mark.skipif(not _loads("pyrealsense2"), reason="pyrealsense2 not installed here (it lives in .venv-device)")
needs_av = pytest.mark.skipif(importlib.util.find_spec("av") is None, reason="PyAV not installed")


@needs_k4a
@needs_av
@needs_data(K4A_MKV)
def test_sdk_playback_matches_the_pyav_reader():
    from services.sensor.k4a import K4aSource
    from services.sensor.k4a_sdk import K4aPlayback

    path = shared_data(K4A_MKV)
    sdk, pyav = K4aPlayback(path), K4aSource(path)
    a, b = list(sdk.frames()), list(pyav.frames())
    assert len(a) == len(b) == 1
    np.testing.assert_array_equal(a[0].depth_mm, b[0].depth_mm)  # identical depth
    assert a[0].stamp_ns == b[0].stamp_ns
    assert abs(np.median(a[0].depth_mm[a[0].depth_mm > 0]) - 1491) <= 1
    assert np.abs(a[0].color_bgr.astype(int) - b[0].color_bgr).mean() < 2  # two JPEG decoders
    for x, y in ((sdk.calibration.depth, pyav.calibration.depth), (sdk.calibration.color, pyav.calibration.color)):
        assert (x.width_px, x.height_px) == (y.width_px, y.height_px)
        for k in ("fx_px", "fy_px", "cx_px", "cy_px"):
            assert abs(getattr(x, k) - getattr(y, k)) <= 1e-6 * abs(getattr(y, k)), k  # the SDK is float32
        np.testing.assert_allclose(x.distortion, y.distortion, atol=1e-6)
    np.testing.assert_allclose(sdk.calibration.R, pyav.calibration.R, atol=1e-6)
    np.testing.assert_allclose(sdk.calibration.t_m, pyav.calibration.t_m, atol=1e-6)
    assert sdk.name == "k4a" and not sdk.has_bodies


@needs_rs
@needs_data(BAG)
def test_realsense_bag_plays_with_depth_in_mm_and_the_calibration():
    from services.sensor.realsense import RealsensePlayback

    src = RealsensePlayback(shared_data(BAG))
    frames = list(src.frames())
    assert len(frames) >= 1
    f = frames[0]
    assert f.depth_mm.shape == (480, 640) and f.depth_mm.dtype == np.uint16 and f.color_bgr.shape == (480, 640, 3)
    assert abs(float(np.median(f.depth_mm[f.depth_mm > 0])) - 1478) <= 2  # an office wall 1.5 m away
    c = src.calibration
    assert c.source == "realsense" and abs(src.depth_scale_m - 0.001) < 1e-6
    assert (c.depth.width_px, c.color.width_px) == (640, 640)
    assert abs(c.depth.fx_px - 390.43) < 0.01 and abs(c.depth.cx_px - (639 - 331.388)) < 0.01  # mirrored
    assert abs(np.linalg.norm(c.t_m) - 0.0143) < 0.001  # the D435's colour camera ~1.4 cm beside the left imager
    np.testing.assert_allclose(c.R @ c.R.T, np.eye(3), atol=1e-6)


@needs_rs
def test_no_realsense_attached_is_one_line():
    from services.sensor.realsense import make_realsense_source
    with pytest.raises(NoDeviceError, match="^no RealSense device found$"):
        make_realsense_source()


@needs_k4a
def test_no_azure_kinect_attached_is_one_line(capfd):
    from services.sensor.k4a_sdk import make_k4a_source
    with pytest.raises(NoDeviceError, match="^no Azure Kinect device found$"):
        make_k4a_source()
    assert capfd.readouterr().out == ""  # the SDK's own log line is kept off stdout


@pytest.mark.skipif(_loads("pyk4a"), reason="the SDK loads here: no fallback to check")
@needs_data(K4A_MKV)
def test_without_the_sdk_k4a_playback_falls_back_to_pyav():
    from services.sensor.k4a import K4aSource
    from services.sensor.k4a_sdk import make_k4a_source
    assert isinstance(make_k4a_source(str(shared_data(K4A_MKV))), K4aSource)
    with pytest.raises(NoDeviceError, match="run scripts/setup.sh"):
        make_k4a_source()


def test_depth_scale_turns_units_into_millimetres():
    from services.sensor.realsense import depth_to_mm
    raw = np.array([[0, 1000, 65535]], np.uint16)
    np.testing.assert_array_equal(depth_to_mm(raw, 0.001), raw)
    np.testing.assert_array_equal(depth_to_mm(raw, 0.0001), [[0, 100, 6554]])  # D405-style 0.1 mm units
    np.testing.assert_array_equal(depth_to_mm(np.array([[50000]], np.uint16), 0.002), [[65535]])  # clipped


class _Passes:
    """RealsensePlayback with its SDK passes replaced by given frame lists (no file, no SDK):
    the retry of a pass that gave no frame, which librealsense 2.59.1 does now and then."""

    def __init__(self, passes):
        from services.sensor.realsense import RealsensePlayback
        self.src = object.__new__(RealsensePlayback)
        self.src.path, self.plays = "x.bag", iter(passes)

        def play():
            frames = next(self.plays)
            yield from frames
            return len(frames)
        self.src._play = play


def test_a_realsense_playback_that_gives_no_frame_is_played_again(caplog):
    p = _Passes([[], ["f0", "f1"]])
    assert list(p.src.frames()) == ["f0", "f1"]
    assert "the playback gave no frame (try 1 of 3)" in caplog.text


def test_a_realsense_file_that_never_gives_a_frame_is_an_error():
    from services.sensor.errors import SourceError
    p = _Passes([[], [], [], ["never"]])
    with pytest.raises(SourceError, match="no frame could be read"):
        list(p.src.frames())
    assert next(p.plays) == ["never"]  # three tries, no more
