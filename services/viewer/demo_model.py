"""A stand-in body model from the MakeHuman person (tests, benchmark, ``--input demo``).

The rigger builds the real model from the scans; until one arrives this gives a BodyModel of the
same form: the MakeHuman body (13,380 vertices, procedural clothing texture) in the camera space
of a front scan (facing the sensor 2.1 m away, camera 0.9 m above the floor), skinned to the 25
Kinect influences by transferring MakeHuman's own skin weights: each MakeHuman bone goes to the
nearest Kinect bone (mean distance of its head, middle and tail to the Kinect bone segment), and a
vertex's weights are summed per Kinect bone (top 4 kept).
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from bodycast import pose
from bodycast.model import BodyModel
from bodycast.skeleton import JOINTS, N_JOINTS

#: body frame (+X person's left, +Y up, +Z front, floor y = 0) -> front-scan camera space
CAMERA_HEIGHT_M = 0.9
DISTANCE_M = 2.1


def body_to_camera(p: np.ndarray) -> np.ndarray:
    """(..., 3) body-frame metres -> camera space of a front view (person facing the sensor)."""
    p = np.asarray(p, np.float64)
    return np.stack([-p[..., 0], p[..., 1] - CAMERA_HEIGHT_M, DISTANCE_M - p[..., 2]], -1)


def _seg_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(M, 3) points, (S, 3) segment starts / ends -> (M, S) distances."""
    ab = b - a
    t = np.clip(np.einsum("msi,si->ms", p[:, None] - a[None], ab) / np.maximum((ab * ab).sum(1), 1e-12), 0, 1)
    q = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(p[:, None] - q, axis=-1)


def transfer_weights(person, joints_body: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """MakeHuman skin weights -> ((N, 4) uint8 influence ids, (N, 4) float32 weights) over the
    Kinect bones starting at each joint (bodycast.pose contract)."""
    starts = np.flatnonzero(pose.CHILD >= 0)
    a, b = joints_body[starts], joints_body[pose.CHILD[starts]]
    h, t = np.asarray(person.bone_heads, np.float64), np.asarray(person.bone_tails, np.float64)
    d = (_seg_dist(h, a, b) + _seg_dist((h + t) / 2, a, b) + _seg_dist(t, a, b)) / 3
    bone_to_inf = starts[np.argmin(d, 1)]  # (B,) MakeHuman bone -> Kinect influence
    n = len(person.vertices)
    W = np.zeros((n, N_JOINTS), np.float64)
    np.add.at(W, (np.repeat(np.arange(n), 4), bone_to_inf[np.asarray(person.skin_joints).ravel()]),
              np.asarray(person.skin_weights, np.float64).ravel())
    top = np.argsort(-W, 1, kind="stable")[:, :4]
    w = np.take_along_axis(W, top, 1)
    w /= w.sum(1, keepdims=True)
    return top.astype(np.uint8), w.astype(np.float32)


def subdivide(v: np.ndarray, f: np.ndarray, *attrs: np.ndarray):
    """Midpoint subdivision (4 triangles per triangle): vertices, faces and per-vertex attributes
    averaged at the new vertices (skin attributes are handled by the caller)."""
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), 1)
    uniq, inv = np.unique(e, axis=0, return_inverse=True)
    inv = inv.ravel()
    m = len(v) + np.arange(len(uniq))
    a, b, c = m[inv[:len(f)]], m[inv[len(f):2 * len(f)]], m[inv[2 * len(f):]]
    nf = np.concatenate([np.stack([f[:, 0], a, c], 1), np.stack([a, f[:, 1], b], 1), np.stack([c, b, f[:, 2]], 1),
                         np.stack([a, b, c], 1)]).astype(np.int32)
    out = [np.concatenate([x, (x[uniq[:, 0]] + x[uniq[:, 1]]) / 2]).astype(x.dtype) for x in (v, *attrs)]
    return out[0], nf, uniq, out[1:]


@lru_cache(maxsize=4)
def makehuman_model(scan_id: int = 1, subdivisions: int = 0, texture_px: int = 512) -> BodyModel:
    """The MakeHuman person as a BodyModel in front-scan camera space (see module docstring).
    subdivisions: 0 -> 13,380 vertices, 1 -> ~53,000 (a Poisson-sized scan, for the benchmark)."""
    import cv2

    from bodycast import makehuman
    person = makehuman.load()
    joints_body = np.array([person.kinect_map[n][1] for n in JOINTS], np.float64)
    ji, jw = transfer_weights(person, joints_body)
    v = np.asarray(person.vertices, np.float64)
    f = np.asarray(person.faces, np.int32)
    uv = np.asarray(person.uv, np.float32)
    for _ in range(subdivisions):
        W = np.zeros((len(v), N_JOINTS), np.float32)
        np.put_along_axis(W, ji.astype(np.int64), jw, 1)
        v, f, uniq, (uv, W) = subdivide(v, f, uv, W)
        top = np.argsort(-W, 1, kind="stable")[:, :4]
        jw = np.take_along_axis(W, top, 1)
        jw /= jw.sum(1, keepdims=True)
        ji = top.astype(np.uint8)
    tex = cv2.cvtColor(person.texture(texture_px), cv2.COLOR_RGB2BGR)
    ok, jpg = cv2.imencode(".jpg", tex, [cv2.IMWRITE_JPEG_QUALITY, 90])
    joints = body_to_camera(joints_body)
    # body -> camera is a 180 degree yaw: faces keep their winding (a rotation, no mirror)
    return BodyModel(scan_id=scan_id, method="skin", vertices_m=body_to_camera(v).astype(np.float32),
                     faces=np.ascontiguousarray(f, np.int32), uv=uv.astype(np.float32), texture_jpeg=jpg.tobytes(),
                     joints_m=joints.astype(np.float32),
                     bind_rotation_xyzw=pose.bone_rotations(joints).astype(np.float32),
                     skin_joints=ji, skin_weights=jw.astype(np.float32))


def rigid_copy(model: BodyModel, scan_id: int | None = None) -> BodyModel:
    """The same model with single-influence (rigid part) weights: the cages method's form."""
    from dataclasses import replace
    j = model.skin_joints.copy()
    w = np.zeros_like(model.skin_weights)
    w[:, 0] = 1.0
    return replace(model, scan_id=model.scan_id if scan_id is None else scan_id, method="cages", skin_joints=j,
                   skin_weights=w, parts=j[:, 0].astype(np.uint8))
