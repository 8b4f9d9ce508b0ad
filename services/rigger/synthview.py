"""Front and back scan views made directly from the MakeHuman body, for tests and benchmarks.

Stand-in for sensor + segmenter while those are built: the CC0 MakeHuman body (decimetres, +Y up,
facing +Z) is placed in front of a Kinect v2 depth camera (:func:`bodycast.camera.kinect2`), its
depth is ray cast per depth pixel (open3d), quantised to millimetres like a Kinect, and turned
into a grid mesh per view (view.json). The back view is the same body turned 180° about its
vertical axis; its skeleton is given anatomically labelled (what the segmenter's mirroring
produces). Colours are procedural (skin, shirt, trousers, shoes, stripes).

:func:`make_capture` returns ``(capture fields, truth)`` where ``truth["vertices_m"]`` is the
``(13380, 3) float32`` body in the front frame's camera space (metres) and ``truth["faces"]``.
"""
from __future__ import annotations

import functools
import json
from pathlib import Path

import cv2
import numpy as np

from bodycast import paths
from bodycast.camera import kinect2
from bodycast.skeleton import INDEX, JOINTS

N_BODY = 13380

# Kinect joint -> MakeHuman joint cubes (centroid of each named group; several = their mean).
_JOINT_CUBES = {
    "SpineBase": ["joint-pelvis"], "SpineMid": ["joint-spine-2"], "Neck": ["joint-neck"], "Head": ["joint-head"],
    "SpineShoulder": ["joint-l-shoulder", "joint-r-shoulder"],
    "ShoulderLeft": ["joint-l-shoulder"], "ElbowLeft": ["joint-l-elbow"], "WristLeft": ["joint-l-hand"],
    "HandLeft": ["joint-l-hand", "joint-l-finger-3-1"], "HandTipLeft": ["joint-l-finger-3-4"],
    "ThumbLeft": ["joint-l-finger-1-4"],
    "HipLeft": ["joint-l-upper-leg"], "KneeLeft": ["joint-l-knee"], "AnkleLeft": ["joint-l-ankle"],
    "FootLeft": ["joint-l-foot-2"],
}


def _data_dir() -> Path:
    for d in (paths.assets_dir() / "makehuman", paths.shared_data_dir() / "makehuman"):
        if (d / "base.obj").exists():
            return d
    raise FileNotFoundError("MakeHuman base.obj not found in .assets/makehuman or ../shared/data/makehuman")


@functools.cache
def body() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """MakeHuman body: (13380, 3) float64 vertices (dm), (F, 3) int32 faces (CCW outside),
    (25, 3) float64 Kinect joints (dm), (13380,) int8 body part per vertex (see :func:`vertex_parts`)."""
    d = _data_dir()
    vs, fs = [], []
    for line in open(d / "base.obj"):
        if line.startswith("v "):
            vs.append(line.split()[1:4])
        elif line.startswith("f "):
            idx = [int(t.split("/")[0]) - 1 for t in line.split()[1:]]
            if max(idx) < N_BODY:
                for k in range(1, len(idx) - 1):
                    fs.append((idx[0], idx[k], idx[k + 1]))
    V = np.array(vs, np.float64)
    F = np.array(fs, np.int32)
    groups = json.loads((d / "basemesh_vertex_groups.json").read_text())

    def cube(name):
        a, b = groups[name][0]
        return V[a:b + 1].mean(0)

    J = np.zeros((25, 3))
    for name in JOINTS:
        side = "Left" if "Left" in name else "Right" if "Right" in name else ""
        key = name.replace("Right", "Left")
        cubes = _JOINT_CUBES[key]
        if side == "Right":
            cubes = [c.replace("-l-", "-#-").replace("-r-", "-l-").replace("-#-", "-r-") for c in cubes]
        J[INDEX[name]] = np.mean([cube(c) for c in cubes], 0)
    J[INDEX["SpineShoulder"], 0] = 0.0
    parts = vertex_parts_from_weights(d)
    return V[:N_BODY], F, J, parts


# Body parts used to check skin weights: 0 head/neck, 1 torso, 2/3 upper arm L/R, 4/5 forearm,
# 6/7 hand, 8/9 thigh, 10/11 shin, 12/13 foot. PART_OF_INFLUENCE maps a skin influence to its part.
PART_NAMES = ("head", "torso", "upperarm.L", "upperarm.R", "forearm.L", "forearm.R", "hand.L", "hand.R",
              "thigh.L", "thigh.R", "shin.L", "shin.R", "foot.L", "foot.R")
PART_OF_INFLUENCE = np.array([1, 1, 0, 0, 2, 4, 6, 6, 3, 5, 7, 7, 8, 10, 12, 12, 9, 11, 13, 13, 1, 6, 6, 7, 7], np.int8)


def _mh_part(bone: str) -> int:
    s = 0 if bone.endswith(".L") else 1
    b = bone.split(".")[0]
    if b.startswith(("upperarm",)):
        return 2 + s
    if b.startswith("lowerarm"):
        return 4 + s
    if b.startswith(("wrist", "metacarpal", "finger")):
        return 6 + s
    if b.startswith("upperleg"):
        return 8 + s
    if b.startswith("lowerleg"):
        return 10 + s
    if b.startswith(("foot", "toe")):
        return 12 + s
    if b.startswith(("spine", "pelvis", "root", "breast", "clavicle", "shoulder")):
        return 1
    return 0  # neck, head, face bones


def vertex_parts_from_weights(d: Path) -> np.ndarray:
    """(13380,) int8 body part per vertex from the MakeHuman skin weights (-1 = no clear part:
    the dominant part holds < 0.9 of the weight)."""
    w = json.loads((d / "weights.default.json").read_text())["weights"]
    acc = np.zeros((N_BODY, len(PART_NAMES)))
    for bone, pairs in w.items():
        p = _mh_part(bone)
        a = np.asarray(pairs, np.float64).reshape(-1, 2)
        idx = a[:, 0].astype(int)
        keep = idx < N_BODY
        np.add.at(acc[:, p], idx[keep], a[keep, 1])
    tot = acc.sum(1)
    part = acc.argmax(1).astype(np.int8)
    part[(acc.max(1) < 0.9 * np.maximum(tot, 1e-9)) | (tot <= 0)] = -1
    return part


def place(V_dm: np.ndarray, yaw_deg: float = 0.0, distance_m: float = 2.3, floor_m: float = -0.95,
          offset_m=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Body coordinates (dm, facing +Z) -> Kinect camera space (metres), the person facing the
    sensor (yaw 0) or turned by ``yaw_deg`` about their vertical axis."""
    a = np.deg2rad(180.0 + yaw_deg)
    R = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    P = (np.asarray(V_dm, np.float64) * 0.1) @ R.T
    return P + np.array([0.0, floor_m + 0.818, distance_m]) + np.asarray(offset_m)


def vertex_colours(V_dm: np.ndarray, parts: np.ndarray) -> np.ndarray:
    """(N, 3) uint8 BGR procedural clothing colours by height and body part."""
    y = V_dm[:, 1]
    c = np.tile(np.array([120, 160, 215], np.float64), (len(V_dm), 1))  # skin
    shirt = (y > 0.2) & (y < 5.6) & np.isin(parts, [1, 2, 3])
    c[shirt] = (60, 40, 170)
    c[shirt & ((np.floor(y * 2.5) % 2) == 0)] = (200, 200, 230)  # stripes
    trousers = (y <= 0.9) & (y > -7.3)
    c[trousers & ~np.isin(parts, [4, 5, 6, 7])] = (110, 60, 30)
    c[y <= -7.3] = (30, 30, 30)  # shoes
    c[(y > 7.4) & (V_dm[:, 2] < 1.0)] = (20, 40, 70)  # hair
    return c.astype(np.uint8)


def render_view(P_m: np.ndarray, F: np.ndarray, colours: np.ndarray, noise_mm: float = 0.0,
                rng: np.random.Generator | None = None, max_jump_m: float = 0.04) -> dict:
    """Ray cast the placed body through the depth camera -> a mesh.json field map.

    The view mesh is the grid of masked depth pixels (mm depth, optionally noisy) joined into
    triangles where neighbours are within ``max_jump_m``; uv index a crop of the per-pixel colour
    (texture_jpeg). Vertices (N, 3) float32 metres, camera space; faces CCW seen from the camera."""
    import open3d as o3d

    intr = kinect2().depth
    h, w = intr.height_px, intr.width_px
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(P_m.astype(np.float32)), o3d.core.Tensor(F.astype(np.uint32)))
    v, u = np.mgrid[0:h, 0:w]
    d = intr.backproject(u.ravel(), v.ravel(), np.ones(u.size))
    rays = np.concatenate([np.zeros_like(d), d], 1).astype(np.float32)
    ans = scene.cast_rays(o3d.core.Tensor(rays))
    t = ans["t_hit"].numpy().reshape(h, w)
    prim = ans["primitive_ids"].numpy().reshape(h, w)
    buv = ans["primitive_uvs"].numpy().reshape(h, w, 2)
    hit = np.isfinite(t)
    z = np.where(hit, t, 0.0)
    if noise_mm > 0:
        z = np.where(hit, z + (rng or np.random.default_rng(0)).normal(0, noise_mm / 1000.0, z.shape), 0.0)
    zmm = np.round(z * 1000.0)
    mask = zmm > 0
    img = np.zeros((h, w, 3), np.uint8)
    fi = F[prim[mask].astype(np.int64)]
    b = buv[mask]
    col = (colours[fi[:, 1]] * b[:, :1] + colours[fi[:, 2]] * b[:, 1:] + colours[fi[:, 0]] * (1 - b.sum(1, keepdims=True)))
    img[mask] = np.clip(col, 0, 255).astype(np.uint8)
    pts = intr.backproject(u, v, zmm / 1000.0)
    index = -np.ones((h, w), np.int64)
    index[mask] = np.arange(mask.sum())
    verts = pts[mask].astype(np.float32)
    zz = zmm / 1000.0
    tris = []
    for (a0, a1, a2) in (((0, 0), (1, 0), (0, 1)), ((1, 0), (1, 1), (0, 1))):
        ia = index[a0[0]:h - 1 + a0[0], a0[1]:w - 1 + a0[1]]
        ib = index[a1[0]:h - 1 + a1[0], a1[1]:w - 1 + a1[1]]
        ic = index[a2[0]:h - 1 + a2[0], a2[1]:w - 1 + a2[1]]
        za = zz[a0[0]:h - 1 + a0[0], a0[1]:w - 1 + a0[1]]
        zb = zz[a1[0]:h - 1 + a1[0], a1[1]:w - 1 + a1[1]]
        zc = zz[a2[0]:h - 1 + a2[0], a2[1]:w - 1 + a2[1]]
        ok = (ia >= 0) & (ib >= 0) & (ic >= 0)
        ok &= (np.maximum(np.maximum(za, zb), zc) - np.minimum(np.minimum(za, zb), zc)) < max_jump_m
        tris.append(np.stack([ia[ok], ib[ok], ic[ok]], 1))
    faces = np.concatenate(tris).astype(np.int32)
    # Orient: normals toward the camera (outward for a surface seen from the sensor).
    n = np.cross(verts[faces[:, 1]] - verts[faces[:, 0]], verts[faces[:, 2]] - verts[faces[:, 0]])
    if np.mean(np.einsum("ij,ij->i", n, -verts[faces[:, 0]]) > 0) < 0.5:
        faces = faces[:, [0, 2, 1]]
    # Keep vertices used by faces only.
    used = np.zeros(len(verts), bool)
    used[faces.ravel()] = True
    remap = -np.ones(len(verts), np.int64)
    remap[used] = np.arange(used.sum())
    faces = remap[faces].astype(np.int32)
    verts = verts[used]
    uu, vv = u[mask][used], v[mask][used]
    x0, x1, y0, y1 = uu.min(), uu.max() + 1, vv.min(), vv.max() + 1
    crop = img[y0:y1, x0:x1]
    uv = np.stack([(uu - x0 + 0.5) / (x1 - x0), (vv - y0 + 0.5) / (y1 - y0)], 1).astype(np.float32)
    ok, jpg = cv2.imencode(".jpg", crop, [cv2.IMWRITE_JPEG_QUALITY, 92])
    vn = np.zeros_like(verts)
    fn = np.cross(verts[faces[:, 1]] - verts[faces[:, 0]], verts[faces[:, 2]] - verts[faces[:, 0]])
    for k in range(3):
        np.add.at(vn, faces[:, k], fn)
    vn /= np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-12)
    cnt = np.zeros(len(verts), np.int64)
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), 1)
    _, inv, c = np.unique(edges, axis=0, return_inverse=True, return_counts=True)
    bnd = edges[c[inv] == 1]
    cnt[bnd.ravel()] = 1
    return {"vertices_m": verts, "faces": faces, "normals": vn.astype(np.float32), "uv": uv,
            "texture_jpeg": jpg.tobytes(), "boundary": (cnt > 0).astype(np.uint8)}, int(mask.sum())


def body_msg(J_m: np.ndarray, tracking_id: int = 7) -> dict:
    return {"tracking_id": tracking_id, "body_number": 0, "position_m": np.asarray(J_m, np.float32),
            "orientation_xyzw": np.zeros((25, 4), np.float32), "tracking_state": np.full(25, 2, np.uint8),
            "has_orientation": False}


def make_capture(imperfections: bool = False, seed: int = 0, back_yaw_deg: float | None = None,
                 back_offset_m=None, scale_back: float = 1.0, capture_id: int = 1) -> tuple[dict, dict]:
    """(scan_capture field map, truth {vertices_m, faces, joints_m, parts}) from the MakeHuman body.

    imperfections: 1.5 mm depth noise, 1 cm joint noise, the back turned 176° and stepped 3 cm.
    scale_back != 1 makes the back view a differently sized person (a bad capture)."""
    rng = np.random.default_rng(seed)
    V, F, J, parts = body()
    cols = vertex_colours(V, parts)
    yaw = 180.0 if back_yaw_deg is None else back_yaw_deg
    off = np.zeros(3) if back_offset_m is None else np.asarray(back_offset_m, float)
    noise = 0.0
    jn = 0.0
    if imperfections:
        yaw = 176.0 if back_yaw_deg is None else back_yaw_deg
        off = np.array([0.03, 0.0, -0.02]) if back_offset_m is None else off
        noise, jn = 1.5, 0.01
    Pf = place(V)
    Jf = place(J)
    Pb = place(V * scale_back, yaw, offset_m=off)
    Jb = place(J * scale_back, yaw, offset_m=off)
    views = {}
    for name, P, Jx, facing in (("front", Pf, Jf, "towards"), ("back", Pb, Jb, "away")):
        mesh, valid = render_view(P, F, cols, noise, rng)
        Jn = Jx + (rng.normal(0, jn, Jx.shape) if jn else 0.0)
        views[name] = {"seq": 10 if name == "front" else 200, "stamp_ns": 1_000_000_000 * (1 if name == "front" else 7),
                       "mesh": mesh, "body": body_msg(Jn), "facing": facing, "valid_px": valid, "holes": 0,
                       "motion_m": 0.0}
    cap = {"capture_id": capture_id, "mode": "auto", "front": views["front"], "back": views["back"]}
    truth = {"vertices_m": Pf.astype(np.float32), "faces": F, "joints_m": Jf.astype(np.float32), "parts": parts}
    return cap, truth
