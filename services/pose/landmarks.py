"""2D body landmarks from a colour image: MediaPipe Pose (BlazePose, 33 landmarks).

The model ships inside the ``mediapipe==0.10.21`` wheel (``pose_landmark_full.tflite``,
``model_complexity=1``: the only one that works offline, 0 and 2 download their model at first
use). mediapipe needs numpy < 2, so this module runs in the device-and-pose environment
(``.venv-device``); everything else of the pose service (lifting, mapping, filtering) is plain
numpy and runs in both environments.

Kinect-style images are mirrored (:mod:`bodycast.camera`); the model is trained on ordinary
camera images, whose person's left is on the image's right. The image is therefore un-mirrored
before detection and the landmarks mirrored back, so ``LEFT_*`` landmarks are the person's left.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: BlazePose landmark indices (the person's left / right)
NOSE, LEFT_EYE, RIGHT_EYE, LEFT_EAR, RIGHT_EAR = 0, 2, 5, 7, 8
LEFT_SHOULDER, RIGHT_SHOULDER, LEFT_ELBOW, RIGHT_ELBOW, LEFT_WRIST, RIGHT_WRIST = 11, 12, 13, 14, 15, 16
LEFT_PINKY, RIGHT_PINKY, LEFT_INDEX, RIGHT_INDEX, LEFT_THUMB, RIGHT_THUMB = 17, 18, 19, 20, 21, 22
LEFT_HIP, RIGHT_HIP, LEFT_KNEE, RIGHT_KNEE, LEFT_ANKLE, RIGHT_ANKLE = 23, 24, 25, 26, 27, 28
LEFT_HEEL, RIGHT_HEEL, LEFT_FOOT, RIGHT_FOOT = 29, 30, 31, 32
N_LANDMARKS = 33
#: (33,) each landmark's left/right counterpart (the nose is its own)
MIRROR = [0, 4, 5, 6, 1, 2, 3, 8, 7, 10, 9] + [i + 1 if i % 2 else i - 1 for i in range(11, 33)]


@dataclass
class Landmarks:
    """One detected person.

    uv_px: (33, 2) float64 pixels (u, v) on the published (mirrored) colour image;
    visibility: (33,) float64 0..1, the model's confidence that the landmark is visible (not
    occluded, inside the image); world_m: (33, 3) float64 metres, the model's own metric 3D
    estimate, origin between the hips, axes of the un-mirrored image (x right, y down, z away);
    seconds: the model's wall time for this image."""
    uv_px: np.ndarray
    visibility: np.ndarray
    world_m: np.ndarray
    seconds: float = 0.0


class Detector:
    """MediaPipe Pose in video mode (tracks the person between frames; a lost person is searched
    for again by its detector). ``width_px``: the colour image is scaled to this width before
    detection (0 = as it is): the model itself runs at 256x256 whatever the image, so a smaller
    image only costs less to decode and convert. ``min_confidence``: detection and tracking
    confidence (0..1). ``threads``: CPU threads of the models' TFLite XNNPACK delegate
    (mediapipe's own default on Linux is 1)."""

    def __init__(self, width_px: int = 480, min_confidence: float = 0.5, threads: int = 1):
        import mediapipe as mp  # device environment only (numpy < 2)
        from mediapipe.calculators.tensor import inference_calculator_pb2

        class Pose(mp.solutions.pose.Pose):
            def _modify_calculator_options(self, config, params):  # the graph, before it starts
                for node in config.node:
                    if node.calculator.startswith("InferenceCalculator"):
                        ext = inference_calculator_pb2.InferenceCalculatorOptions.ext
                        node.options.Extensions[ext].delegate.xnnpack.num_threads = max(1, int(threads))
                super()._modify_calculator_options(config, params)

        self.width_px = int(width_px)
        self._pose = Pose(static_image_mode=False, model_complexity=1, smooth_landmarks=True,
                          min_detection_confidence=min_confidence, min_tracking_confidence=min_confidence)

    def detect(self, bgr: np.ndarray, size: tuple[int, int] | None = None) -> Landmarks | None:
        """(H, W, 3) uint8 BGR mirrored colour image -> the person's Landmarks, or None.
        ``size``: (width, height) of the colour camera's image when ``bgr`` is a scaled copy of
        it (a reduced JPEG decode): landmark pixels are given at that size."""
        import cv2
        import time

        h, w = bgr.shape[:2]
        W, H = size or (w, h)
        img = bgr
        if self.width_px and w > self.width_px:
            img = cv2.resize(bgr, (self.width_px, int(round(h * self.width_px / w))), interpolation=cv2.INTER_AREA)
        rgb = cv2.cvtColor(cv2.flip(img, 1), cv2.COLOR_BGR2RGB)  # un-mirror: an ordinary camera image
        t0 = time.perf_counter()
        res = self._pose.process(rgb)
        dt = time.perf_counter() - t0
        if res.pose_landmarks is None:
            return None
        lm = np.array([(p.x, p.y, p.visibility) for p in res.pose_landmarks.landmark], np.float64)
        world = np.array([(p.x, p.y, p.z) for p in res.pose_world_landmarks.landmark], np.float64)
        # normalised un-mirrored coordinates -> pixels of the mirrored full-size image
        uv = np.stack([(1.0 - lm[:, 0]) * W - 0.5, lm[:, 1] * H - 0.5], -1)
        return Landmarks(uv, np.clip(lm[:, 2], 0.0, 1.0), world, dt)

    def close(self) -> None:
        self._pose.close()
