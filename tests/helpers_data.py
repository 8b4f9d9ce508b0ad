"""Data a test reads from outside the repository, and the skip when it is absent.

Third-party data (the Kinect v2 and Azure Kinect recordings, CesiumMan, the CMU walk) lives in
``bodycast.paths.shared_data_dir()``: ``../shared/data`` beside the checkout, or wherever
``BODYCAST_DATA`` points; it is never copied into the repository. A test that reads it names the
files it needs through one of these, so a clone without them skips exactly those tests, with a
reason naming the files and the variable:

    pytestmark = needs_data("azure-kinect/recording.mkv")          # a whole module
    @needs_data("gltf/CesiumMan.glb")                              # one test
    path = shared_data("kinect2-skeleton/recorded_skeleton.json")  # in a fixture or test: Path or skip

(``tests/conftest.py`` also offers ``shared_data`` as a fixture.) The demo person is not
third-party test data: tests read the copy set-up fetched into ``.assets/`` as run time does,
and ``conftest.py`` turns its absence (:class:`bodycast.makehuman.PersonMissing`) into a skip.
"""
from __future__ import annotations

from pathlib import Path

import pytest

from bodycast import paths

# The files, relative to the data folder (README.md there names their sources and licences).
KINECTRON = "kinect2-skeleton/recorded_skeleton.json"  # kinectron JSON: 286 frames of one body, depth pixels
GESTURES = tuple(f"kinect2-skeleton/{n}.csv" for n in
                 ("Ges01_wavehand", "Ges02_balancinghands", "Ges03_drawlines", "Ges04_comehere"))  # LabanotationSuite
CESIUMMAN = "gltf/CesiumMan.glb"  # a skinned, animated glTF figure
CMU_WALK = "bvh/131_01.bvh"  # CMU motion capture: a walk
K4A_MKV = "azure-kinect/recording.mkv"  # pyk4a's Azure Kinect sample recording
K4A_CALIBRATION = "azure-kinect/calibration.json"  # its calibration attachment, as a file


def data_path(relative: str) -> Path:
    """``shared_data_dir() / relative``, whether it exists or not (for module-level names)."""
    return paths.shared_data_dir() / relative


def missing_reason(*relative: str) -> str:
    """Why a test needing these files (relative to the data folder) cannot run; "" when all exist."""
    root = paths.shared_data_dir()
    gone = [r for r in relative if not (root / r).exists()]
    if not gone:
        return ""
    return (f"third-party data missing: {', '.join(gone)} under {root} "
            f"(set BODYCAST_DATA to the folder that holds them)")


def needs_data(*relative: str) -> pytest.MarkDecorator:
    """A skipif mark for a test or a module (``pytestmark``) that reads these files."""
    reason = missing_reason(*relative)
    return pytest.mark.skipif(bool(reason), reason=reason or "data present")


def shared_data(*relative: str) -> Path | tuple[Path, ...]:
    """The path of each file (one Path for one name); skips the calling test or fixture when any
    is missing."""
    reason = missing_reason(*relative)
    if reason:
        pytest.skip(reason)
    found = tuple(data_path(r) for r in relative)
    return found[0] if len(found) == 1 else found


def kinectron_bodies(model, tracking_id: int = 5) -> list[dict]:
    """The real Kinect v2 recording (:data:`KINECTRON`, skipped when absent) as ``sensor.bodies``
    bodies moved onto ``model``'s root: one dict per frame, (25, 3) float32 metres camera space
    and (25, 4) float32 xyzw orientations."""
    import json

    import numpy as np
    d = json.load(open(shared_data(KINECTRON)))
    P = np.array([[[j["cameraX"], j["cameraY"], j["cameraZ"]] for j in f["joints"]] for f in d], np.float32)
    Q = np.array([[[j["orientationX"], j["orientationY"], j["orientationZ"], j["orientationW"]] for j in f["joints"]]
                  for f in d], np.float32)
    P = P - P[0, 0] + model.joints_m[0]
    return [{"tracking_id": tracking_id, "body_number": 0, "position_m": P[k], "orientation_xyzw": Q[k],
             "tracking_state": np.full(25, 2, np.uint8), "has_orientation": True} for k in range(len(P))]
