"""The demo person as a body model: the MakeHuman body (:mod:`bodycast.makehuman`) rigged to the
25 Kinect joints, in the form the rigger sends on ``scan.body`` (:class:`bodycast.model.BodyModel`).

Stand-in for a scanned model wherever one is needed before (or without) a real scan: the viewer's
tests and benchmark, the probe rigger (``python -m benchmarks.probe rigger``), streamer, relay and
codec tests. One recipe, two textures:

* :func:`body_model`: the MakeHuman body (13,380 vertices, optionally subdivided) in the camera
  space of a front scan (facing the sensor 2.1 m away, camera 0.9 m above the floor), skinned to
  the 25 Kinect influences by transferring MakeHuman's own skin weights: each MakeHuman bone goes
  to the nearest Kinect bone (mean distance of its head, middle and tail to the Kinect bone
  segment), and a vertex's weights are summed per Kinect bone (top 4 kept). Bind rotations are
  the bone frames of the bind joints (:func:`bodycast.bone_frames.bone_rotations`). Texture: the
  procedural clothing painted at 512 px, JPEG quality 90.
* :func:`scan_like`: the same body with a texture the size a scan's photo texture has: 1024 px,
  fabric noise (a little per-texel detail, seeded by ``scan_id``), JPEG quality 95, so that
  ``net.scan`` weighs about what a real scan does (~185 kB encoded).
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from bodycast import bone_frames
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
    Kinect bones starting at each joint (bodycast.bone_frames contract)."""
    starts = np.flatnonzero(bone_frames.CHILD >= 0)
    a, b = joints_body[starts], joints_body[bone_frames.CHILD[starts]]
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


def texture_jpeg(person, texture_px: int = 512, quality: int = 90, noise_seed: int | None = None) -> bytes:
    """The person's procedural clothing texture, (texture_px, texture_px) painted through its UVs,
    as JPEG bytes at ``quality``. ``noise_seed``: add uniform fabric noise of +-6 grey levels per
    texel channel (seeded), so the JPEG is not unrealistically small; None: no noise."""
    import cv2

    tex = person.texture(texture_px)  # (px, px, 3) uint8 RGB
    if noise_seed is not None:
        rng = np.random.default_rng(noise_seed)
        tex = np.clip(tex.astype(np.int16) + rng.integers(-6, 7, tex.shape), 0, 255).astype(np.uint8)
    ok, jpg = cv2.imencode(".jpg", cv2.cvtColor(tex, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
    return jpg.tobytes()


@lru_cache(maxsize=4)
def body_model(scan_id: int = 1, subdivisions: int = 0, texture_px: int = 512, quality: int = 90,
               fabric_noise: bool = False) -> BodyModel:
    """The MakeHuman person as a BodyModel in front-scan camera space (see module docstring).

    subdivisions: 0 -> 13,380 vertices, 1 -> ~53,000 (a Poisson-sized scan, for the benchmark).
    texture_px, quality, fabric_noise: the texture (:func:`texture_jpeg`; noise seeded by scan_id).
    Cached: callers share the returned model and must not modify its arrays.
    """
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
    jpg = texture_jpeg(person, texture_px, quality, scan_id if fabric_noise else None)
    joints = body_to_camera(joints_body)
    # body -> camera is a 180 degree yaw: faces keep their winding (a rotation, no mirror)
    return BodyModel(scan_id=scan_id, method="skin", vertices_m=body_to_camera(v).astype(np.float32),
                     faces=np.ascontiguousarray(f, np.int32), uv=uv.astype(np.float32), texture_jpeg=jpg,
                     joints_m=joints.astype(np.float32),
                     bind_rotation_xyzw=bone_frames.bone_rotations(joints).astype(np.float32),
                     skin_joints=ji, skin_weights=jw.astype(np.float32))


def scan_like(scan_id: int = 1, texture_px: int = 1024) -> BodyModel:
    """:func:`body_model` with a scan-sized texture (texture_px px, fabric noise, JPEG quality 95):
    what the probe rigger publishes and the streamer, relay and scan codec tests send."""
    return body_model(scan_id, texture_px=texture_px, quality=95, fabric_noise=True)


def rigid_copy(model: BodyModel, scan_id: int | None = None) -> BodyModel:
    """The same model with single-influence (rigid part) weights: the cages method's form."""
    from dataclasses import replace
    j = model.skin_joints.copy()
    w = np.zeros_like(model.skin_weights)
    w[:, 0] = 1.0
    return replace(model, scan_id=model.scan_id if scan_id is None else scan_id, method="cages", skin_joints=j,
                   skin_weights=w, parts=j[:, 0].astype(np.uint8))
