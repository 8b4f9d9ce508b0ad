"""The viewer's state -> the web page's server, once per display step (:meth:`Viewer.step` calls
:meth:`WebBridge.sync`): a new body model (its glTF, the room, the start view), each newly applied
skeleton frame as a pose message (:mod:`.pose_message`, made from the bone rotations of the step's
:class:`~services.viewer.frame.Pose`: worked out once for the page and the desktop view), and
twice a second the banner and HUD lines.

Poses follow the viewer's own timing: the frame the jitter buffer hands the desktop view is the
one the page gets (``--jitter-ms 0``: as soon as it arrives), so a page and a window on one
receiver show the same moment."""
from __future__ import annotations

import time

import numpy as np

from bodycast import bone_frames

from . import page, pose_message

STATUS_EVERY_S = 0.5


class WebBridge:
    def __init__(self, server):
        self.server = server
        self._scan: int | None = None
        self._rest = None
        self._frame = None
        self._number = 0
        self._status_t = -1e9
        self.encode_ms = 0.0  # the last pose message's cost (packing; bone frames when not given)

    def sync(self, viewer, now: float, pose=None) -> None:
        """``pose``: the step's :class:`~services.viewer.frame.Pose` (None: worked out here)."""
        st = viewer.state
        model = st.model
        if model is not None and int(model.scan_id) != self._scan:
            self._scan = int(model.scan_id)
            self._rest = np.asarray(model.bind_rotation_xyzw, np.float64)
            # the room stays the first model's, as in the desktop view (Viewer.set_model)
            self.server.set_model(model, page.room_json(viewer.room), page.start_view(viewer.room, model.joints_m[0]))
            self._frame = None
        f = st.frame
        if model is not None and f is not None and f is not self._frame:
            self._frame = f
            self._number += 1
            t = time.perf_counter()
            R = pose.bones.get(self._scan) if pose is not None and pose.frame is f else None
            if R is None:
                R = bone_frames.bone_matrices(f.position_m, f.orientation_xyzw, f.has_orientation, rest=self._rest)
            data = pose_message.encode_bones(R, f.position_m[0], f.stamp_ns, self._number, self._scan)
            self.encode_ms = (time.perf_counter() - t) * 1e3
            arrived = f.arrival_s
            self.server.publish_pose(data, self._number, int((now if arrived is None else arrived) * 1e9))
        if now - self._status_t >= STATUS_EVERY_S:
            self._status_t = now
            # the HUD's stream figures; the render line is the desktop renderer's (the page shows its own fps)
            hud = [s for s in viewer.hud.lines(now) if not s.startswith("render ")]
            self.server.send_status({"state": st.state(now), "message": st.message(now), "hud": hud})
