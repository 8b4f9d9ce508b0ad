"""The skinned body model as the rigger builds it and the viewer animates it (scan.body).

All arrays in camera space of the front scan frame (Kinect convention, metres), bind pose.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .skeleton import PARENTS


@dataclass
class BodyModel:
    scan_id: int
    method: str  # "skin" | "cages" | "template"
    vertices_m: np.ndarray  # (N, 3) float32
    faces: np.ndarray  # (F, 3) int32, counter-clockwise seen from outside
    uv: np.ndarray  # (N, 2) float32 in [0, 1], v down (glTF)
    texture_jpeg: bytes  # the atlas image
    joints_m: np.ndarray  # (25, 3) float32 bind-pose joints
    bind_rotation_xyzw: np.ndarray  # (25, 4) float32 bone frames at bind
    skin_joints: np.ndarray  # (N, 4) uint8
    skin_weights: np.ndarray  # (N, 4) float32, rows sum to 1
    normals: np.ndarray | None = None  # (N, 3) float32
    parts: np.ndarray | None = None  # (N,) uint8, cages method
    build_s: float | None = None
    icp_rmse_m: float | None = None
    boundary_length_m: float | None = None
    silhouette_rmse_m: float | None = None  # alignment residual: RMS outline mismatch of the two views, metres
    #: template method only: what the receiver needs to rebuild the body from its own copy of the
    #: template (bodycast.template_codec): {"id": str, "shape_weights": (K,) float32,
    #: "bone_stretch": (25,) float32, "displacement_m": (13380,) float32 offsets along the normals}
    template: dict | None = None

    def to_msg(self) -> dict:
        mesh = {"vertices_m": np.asarray(self.vertices_m, np.float32), "faces": np.asarray(self.faces, np.int32),
                "uv": np.asarray(self.uv, np.float32), "texture_jpeg": bytes(self.texture_jpeg)}
        if self.normals is not None:
            mesh["normals"] = np.asarray(self.normals, np.float32)
        d = {"scan_id": int(self.scan_id), "method": self.method, "mesh": mesh,
             "joints_m": np.asarray(self.joints_m, np.float32),
             "bind_rotation_xyzw": np.asarray(self.bind_rotation_xyzw, np.float32),
             "parents": PARENTS.copy(), "skin_joints": np.asarray(self.skin_joints, np.uint8),
             "skin_weights": np.asarray(self.skin_weights, np.float32)}
        if self.parts is not None:
            d["parts"] = np.asarray(self.parts, np.uint8)
        for k in ("build_s", "icp_rmse_m", "boundary_length_m", "silhouette_rmse_m"):
            if getattr(self, k) is not None:
                d[k] = float(getattr(self, k))
        if self.template is not None:
            tp = self.template
            d["template"] = {"id": str(tp["id"]), "shape_weights": np.asarray(tp["shape_weights"], np.float32),
                             "bone_stretch": np.asarray(tp["bone_stretch"], np.float32),
                             "displacement_m": np.asarray(tp["displacement_m"], np.float32)}
        return d

    @classmethod
    def from_msg(cls, d: dict) -> "BodyModel":
        m = d["mesh"]
        return cls(scan_id=d["scan_id"], method=d["method"], vertices_m=m["vertices_m"], faces=m["faces"],
                   uv=m.get("uv"), texture_jpeg=m.get("texture_jpeg", b""), joints_m=d["joints_m"],
                   bind_rotation_xyzw=d["bind_rotation_xyzw"], skin_joints=d["skin_joints"],
                   skin_weights=d["skin_weights"], normals=m.get("normals"), parts=d.get("parts"),
                   build_s=d.get("build_s"), icp_rmse_m=d.get("icp_rmse_m"),
                   boundary_length_m=d.get("boundary_length_m"), silhouette_rmse_m=d.get("silhouette_rmse_m"),
                   template=d.get("template"))
