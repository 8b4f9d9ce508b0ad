"""The device-and-pose environment (.venv-device, numpy < 2): the floor modules the device side
imports work there, and the tests that need its packages (camera SDKs, mediapipe) pass there.
Skipped, with the reason, where scripts/setup.sh has not made it."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
PY = ROOT / ".venv-device" / "bin" / "python"
pytestmark = pytest.mark.skipif(not PY.exists(), reason=f"{PY} missing: run scripts/setup.sh")

#: what the device side imports (the SDK sources, the pose service, the sensor's loop)
FLOOR = ["bodycast.codec", "bodycast.bus", "bodycast.registry", "bodycast.config", "bodycast.camera",
         "bodycast.skeleton", "bodycast.rotations", "bodycast.bone_frames", "bodycast.service", "bodycast.mcapio",
         "bodycast.latest", "bodycast.pacing", "bodycast.cli", "services.sensor.main", "services.sensor.live",
         "services.sensor.k4a_sdk", "services.sensor.realsense", "services.sensor.k4a", "services.pose.main",
         "services.pose.body", "services.pose.segment", "benchmarks.pose"]
DEVICE_TESTS = ["tests/test_sensor_sdk.py", "tests/test_pose_detect.py", "tests/test_pose_lift.py",
                "tests/test_pose_one_euro.py", "tests/test_pose_kinect_map.py::test_umeyama_recovers_a_similarity_and_fills_missing_points",
                "tests/test_sensor_retry.py", "tests/test_codec.py", "tests/test_registry.py"]


def test_the_floor_runs_on_numpy_1():
    code = "import numpy, importlib; assert numpy.__version__.startswith('1.'), numpy.__version__\n" \
           f"for m in {FLOOR!r}: importlib.import_module(m)\nprint('ok', numpy.__version__)"
    r = subprocess.run([str(PY), "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 0 and r.stdout.startswith("ok 1."), r.stderr[-2000:]


@pytest.mark.slow
def test_device_tests_pass_in_the_device_environment(tmp_path):
    import cv2

    from services.sensor.synthetic import SyntheticSource
    src = SyntheticSource(session="quick", imperfections={"depth_noise": True, "flying_pixels": True})
    fs = [src.frame(k) for k in range(12)]
    jpegs = [cv2.imencode(".jpg", f.color_bgr, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].ravel() for f in fs]
    n = max(len(j) for j in jpegs)
    np.savez(tmp_path / "frames.npz", jpeg=np.stack([np.pad(j, (0, n - len(j))) for j in jpegs]),
             jpeg_len=np.array([len(j) for j in jpegs]), depth=np.stack([f.depth_mm for f in fs]),
             truth=np.stack([f.bodies[0]["position_m"] for f in fs]), stamp=np.array([f.stamp_ns for f in fs]))
    env = {**os.environ, "BODYCAST_TEST_POSE_FRAMES": str(tmp_path), "BODYCAST_DEVICE_ENV": "1"}
    r = subprocess.run([str(PY), "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rs", *DEVICE_TESTS],
                       capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)
    sys.stdout.write(r.stdout[-3000:])
    # a crash in an SDK's own thread prints the faulting test at the head of stderr, not its tail
    assert r.returncode == 0, r.stdout[-4000:] + "\n" + r.stderr[:3000]
    assert "mediapipe lives in .venv-device" not in r.stdout and "not loadable here" not in r.stdout
