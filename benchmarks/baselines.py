"""``bodycast bench baselines [--input FILE] [--json]``: what other ways of sending the same body
cost, measured on the same data as bodycast's own figures so every ratio is side by side.

Skeleton frames (one body per frame; measured on every frame of a recording, by default the
real Kinect v2 kinectron recording, else FILE):

* ``thesis_frame``: the thesis's skeleton frame re-implemented from its description — 25 joint
  positions (Vector3), 25 joint rotations (Quaternion), 25 bone positions, 25 bone rotations, all
  float32: ``numbers_bytes`` = 1,400 — in .NET-BinaryFormatter-like framing
  (:mod:`benchmarks.lib.nrbf`): ``framed_bytes``, beside the thesis's measured 3,558 B. Bone position
  = the midpoint of the bone (parent joint to joint; the root bone: SpineBase), bone rotation =
  the bone frame of :func:`bodycast.bone_frames.bone_rotations`.
* ``float32_zstd``: 25 positions + 25 orientations as float32 (700 B) compressed by zstd
  (level 3) per frame on its own (``per_frame_bytes``) and as one stream flushed after every
  frame, so each frame may refer to the ones before (``stream_bytes``: what a frame adds).
* ``vmc_osc``: the VMC protocol's per-frame OSC 1.0 bundle (``#bundle``, immediate time tag)
  holding ``/VMC/Ext/Root/Pos`` and one ``/VMC/Ext/Bone/Pos`` message per joint (name string +
  7 float32: position, rotation xyzw, big-endian), Kinect joints named as Unity's humanoid bones.
  A datagram's IP/UDP headers (28 B) are not counted.

Frames beside them: ``raw_kinect_frame`` (a Kinect v2 frame with nothing compressed: colour
1920x1080x4 + depth 512x424x2 + body index 512x424 + one body's joints, as the SDK's ``Joint``
and ``JointOrientation`` structs, 25 x (20 + 20) B) and ``mekuria_frame`` (Mekuria et al.'s
1,446 KB compressed mesh per frame, a constant from the thesis, KB = 1,024 B as it computes).

The model (bodycast's body model, built by the rigger from the synthetic capture):

* ``thesis_scan_file``: the thesis's body-scan layout applied to this model's geometry as far as
  it maps: 21 container positions/rotations (the parts' bones at bind), per part the vertices,
  triangles and UVs of the triangles wholly inside it (parts: :mod:`services.rigger.parts`, the
  vertex's strongest skin influence), 5 group textures (head, torso, legs, left arm, right arm)
  as raw RGB with width and height (each the atlas box its group's UVs cover), 5 linking meshes of
  the triangles spanning parts (grouped by their first vertex), and per linking vertex its hook
  (part, index in that part's mesh; -1 when only linking triangles use it), NRBF-framed.
* ``uncompressed_model``: float32 vertices, normals and UVs + int32 faces + the atlas as raw RGB.
* ``draco_geometry``: Draco alone (DracoPy, positions quantized to the same 1 mm bound the
  scan codec uses, compression level 7, faces; no UVs, skin or texture).
* ``net_scan_payload_bytes``: bodycast's scancodec payload for the same model (the whole
  ``net.scan`` message on the socket is measured by ``bodycast bench scan``).
"""
from __future__ import annotations

import struct
import sys

import cv2
import numpy as np
import zstandard

from bodycast import bone_frames
from bodycast.skeleton import INDEX, JOINTS, N_JOINTS, PARENTS

from .lib.nrbf import Obj, Structs, serialize
from .lib.options import kinectron_recording, skeleton_file
from .lib.output import add_json_flag, emit

THESIS_FRAME_BYTES = 3558  # its measured mean skeleton frame (Table 9.1)
THESIS_SCAN_BYTES = 10_960_422  # its mean body scan (Table 9.1)
THESIS_RAW_KINECT_BYTES = 8_900_664  # its raw Kinect v2 frame (Table 9.1)
MEKURIA_FRAME_BYTES = 1446 * 1024  # Mekuria et al.'s compressed mesh per frame, as the thesis counts it

# Kinect v2 frame as the SDK hands it over (bytes)
KINECT_COLOR = 1920 * 1080 * 4  # BGRA
KINECT_DEPTH = 512 * 424 * 2  # uint16 mm
KINECT_BODY_INDEX = 512 * 424  # uint8
KINECT_SKELETON = N_JOINTS * (20 + 20)  # Joint {JointType, CameraSpacePoint, TrackingState} + JointOrientation {JointType, Vector4}

V3, QUAT = ("x", "y", "z"), ("x", "y", "z", "w")


def raw_kinect_frame() -> dict:
    """The parts of a raw Kinect v2 frame, their sum, and the thesis's figure beside it."""
    total = KINECT_COLOR + KINECT_DEPTH + KINECT_BODY_INDEX + KINECT_SKELETON
    return {"color_bytes": KINECT_COLOR, "depth_bytes": KINECT_DEPTH, "body_index_bytes": KINECT_BODY_INDEX,
            "skeleton_bytes": KINECT_SKELETON, "bytes": total, "thesis_bytes": THESIS_RAW_KINECT_BYTES,
            "difference_bytes": total - THESIS_RAW_KINECT_BYTES}


# ---------------------------------------------------------------- the thesis's skeleton frame


def bone_positions(position_m: np.ndarray) -> np.ndarray:
    """(25, 3) joints -> (25, 3) float32 bone positions: midpoint of parent and joint (root: itself)."""
    p = np.asarray(position_m, np.float32)
    par = np.where(PARENTS >= 0, PARENTS, np.arange(N_JOINTS))
    return (0.5 * (p + p[par])).astype(np.float32)


def thesis_frame_object(body: dict) -> Obj:
    """One body (``position_m`` (25, 3), ``orientation_xyzw`` (25, 4), ``has_orientation``) as the
    thesis's skeleton frame class."""
    p = np.asarray(body["position_m"], np.float32)
    q = np.asarray(body["orientation_xyzw"], np.float32)
    bq = bone_frames.bone_rotations(p, q, bool(body.get("has_orientation")))
    return Obj("SkeletonFrame", [("jointPositions", Structs("SerializableVector3", V3, p)),
                                 ("jointRotations", Structs("SerializableQuaternion", QUAT, q)),
                                 ("bonePositions", Structs("SerializableVector3", V3, bone_positions(p))),
                                 ("boneRotations", Structs("SerializableQuaternion", QUAT, bq.astype(np.float32)))])


def thesis_frame_numbers(body: dict) -> bytes:
    """The frame's float32 numbers alone, in member order: 25x3 + 25x4 + 25x3 + 25x4 = 350 floats, 1,400 B."""
    o = thesis_frame_object(body)
    return b"".join(np.ascontiguousarray(s.values, "<f4").tobytes() for _, s in o.members)


def thesis_frame(body: dict) -> bytes:
    """The frame NRBF-framed (:mod:`benchmarks.lib.nrbf`)."""
    return serialize(thesis_frame_object(body))


# ---------------------------------------------------------------- float32 + zstd


def float32_joints(body: dict) -> bytes:
    """(25, 3) positions then (25, 4) orientations, float32 little-endian: 700 B."""
    return (np.ascontiguousarray(body["position_m"], "<f4").tobytes()
            + np.ascontiguousarray(body["orientation_xyzw"], "<f4").tobytes())


def zstd_sizes(raw_frames: list[bytes], level: int = 3) -> tuple[list[int], list[int]]:
    """(bytes of each frame compressed alone, bytes each frame adds to one stream flushed per frame)."""
    alone = [len(zstandard.ZstdCompressor(level=level).compress(f)) for f in raw_frames]
    co = zstandard.ZstdCompressor(level=level).compressobj()
    stream = [len(co.compress(f)) + len(co.flush(zstandard.COMPRESSOBJ_FLUSH_BLOCK)) for f in raw_frames]
    return alone, stream


# ---------------------------------------------------------------- VMC over OSC 1.0

#: Kinect v2 joint -> Unity HumanBodyBones name, as a VMC performer would send it
VMC_BONES = {
    "SpineBase": "Hips", "SpineMid": "Spine", "Neck": "Neck", "Head": "Head",
    "ShoulderLeft": "LeftUpperArm", "ElbowLeft": "LeftLowerArm", "WristLeft": "LeftHand", "HandLeft": "LeftMiddleProximal",
    "ShoulderRight": "RightUpperArm", "ElbowRight": "RightLowerArm", "WristRight": "RightHand", "HandRight": "RightMiddleProximal",
    "HipLeft": "LeftUpperLeg", "KneeLeft": "LeftLowerLeg", "AnkleLeft": "LeftFoot", "FootLeft": "LeftToes",
    "HipRight": "RightUpperLeg", "KneeRight": "RightLowerLeg", "AnkleRight": "RightFoot", "FootRight": "RightToes",
    "SpineShoulder": "Chest", "HandTipLeft": "LeftMiddleDistal", "ThumbLeft": "LeftThumbProximal",
    "HandTipRight": "RightMiddleDistal", "ThumbRight": "RightThumbProximal",
}


def osc_string(s: str) -> bytes:
    """OSC-string: ASCII, NUL-terminated, padded with NULs to a multiple of 4 bytes."""
    b = s.encode("ascii") + b"\0"
    return b + b"\0" * (-len(b) % 4)


def osc_message(address: str, *args) -> bytes:
    """OSC 1.0 message: address, type tag string (``,`` + ``s``/``f``/``i`` per argument), arguments
    (strings padded, float32 / int32 big-endian)."""
    tags, body = ",", b""
    for a in args:
        if isinstance(a, str):
            tags, body = tags + "s", body + osc_string(a)
        elif isinstance(a, int):
            tags, body = tags + "i", body + struct.pack(">i", a)
        else:
            tags, body = tags + "f", body + struct.pack(">f", float(a))
    return osc_string(address) + osc_string(tags) + body


def osc_bundle(messages: list[bytes], timetag: int = 1) -> bytes:
    """OSC 1.0 bundle: ``#bundle``, 64-bit NTP time tag (1 = immediately), then per element an
    int32 big-endian size and the element."""
    return osc_string("#bundle") + struct.pack(">Q", timetag) + b"".join(struct.pack(">i", len(m)) + m for m in messages)


def vmc_bundle(body: dict) -> bytes:
    """One body as a VMC frame: the root pose, then every joint as ``/VMC/Ext/Bone/Pos`` with its
    position relative to its parent joint (metres) and its bone rotation (xyzw)."""
    p = np.asarray(body["position_m"], np.float64)
    q = bone_frames.bone_rotations(p, np.asarray(body["orientation_xyzw"], np.float64), bool(body.get("has_orientation")))
    local = p - np.where(PARENTS[:, None] >= 0, p[np.maximum(PARENTS, 0)], 0.0)
    msgs = [osc_message("/VMC/Ext/Root/Pos", "root", *p[0], *q[0])]
    for name in JOINTS:
        j = INDEX[name]
        msgs.append(osc_message("/VMC/Ext/Bone/Pos", VMC_BONES[name], *local[j], *q[j]))
    return osc_bundle(msgs)


def skeleton_baselines(frames: list[tuple[int, list[dict]]]) -> dict:
    """Every body of every ``(stamp_ns, bodies)`` frame through each skeleton baseline: sizes in bytes."""
    bodies = [b for _, bs in frames for b in bs]
    if not bodies:
        raise ValueError("the recording has no bodies")
    framed = [len(thesis_frame(b)) for b in bodies]
    raw = [float32_joints(b) for b in bodies]
    alone, stream = zstd_sizes(raw)
    osc = [len(vmc_bundle(b)) for b in bodies]
    mean = lambda xs: round(float(np.mean(xs)), 2)  # noqa: E731
    return {"frames": len(bodies),
            "thesis_frame": {"numbers_bytes": len(thesis_frame_numbers(bodies[0])), "framed_bytes": mean(framed),
                             "thesis_bytes": THESIS_FRAME_BYTES},
            "float32_zstd": {"raw_bytes": len(raw[0]), "per_frame_bytes": mean(alone), "stream_bytes": mean(stream),
                             "level": 3},
            "vmc_osc": {"bundle_bytes": mean(osc), "messages": N_JOINTS + 1}}


# ---------------------------------------------------------------- the model


def _rgb(jpeg: bytes) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise ValueError("the model's texture does not decode")
    return img[:, :, ::-1]


def uncompressed_model(model) -> dict:
    """float32 vertices, normals, UVs + int32 faces + raw RGB texture of a BodyModel, in bytes."""
    n, f = len(model.vertices_m), len(model.faces)
    h, w = _rgb(model.texture_jpeg).shape[:2]
    parts = {"vertices": n * 12, "normals": n * 12, "uv": n * 8, "faces": f * 12, "texture_rgb": w * h * 3}
    return {**{f"{k}_bytes": v for k, v in parts.items()}, "bytes": sum(parts.values()), "texture_px": [w, h]}


def draco_geometry(model) -> int:
    """Bytes of the model's positions and faces alone through Draco (1 mm position bound, level 7)."""
    import DracoPy

    from bodycast.scancodec import DEFAULT_MAX_VERTEX_ERROR_M, _pos_bits

    v = np.ascontiguousarray(model.vertices_m, np.float32)
    bits, rng, lo = _pos_bits(v, DEFAULT_MAX_VERTEX_ERROR_M)
    return len(DracoPy.encode(v, np.ascontiguousarray(model.faces, np.uint32), quantization_bits=bits,
                              compression_level=7, quantization_range=rng, quantization_origin=lo.tolist()))


#: texture group (0 head, 1 torso, 2 legs, 3 left arm, 4 right arm) of each of the 21 parts
PART_GROUP = np.array([0, 1, 1] + [3, 3, 3, 3, 3, 2, 2, 2, 2] + [4, 4, 4, 4, 4, 2, 2, 2, 2], np.int64)
GROUP_NAMES = ("head", "torso", "legs", "left arm", "right arm")


def model_parts(model) -> np.ndarray:
    """(N,) part id (0..20) per vertex: the cages model's own, else from its strongest skin influence."""
    if model.parts is not None:
        return np.asarray(model.parts, np.int64)
    from services.rigger.parts import parts_of_influences

    inf = np.asarray(model.skin_joints, np.int64)[np.arange(len(model.vertices_m)), np.argmax(model.skin_weights, 1)]
    return parts_of_influences(np.asarray(model.vertices_m, np.float64), inf, model.joints_m).astype(np.int64)


def _sub_mesh(V, UV, F) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Triangles (K, 3) over the whole mesh -> (used vertex ids, local vertices, local UVs, local faces)."""
    used, local = np.unique(F, return_inverse=True)
    return used, V[used], UV[used], local.reshape(-1, 3).astype(np.int32)


def thesis_scan_object(model) -> tuple[Obj, dict]:
    """The thesis's body-scan class applied to ``model`` and counts of what went in."""
    from services.rigger.parts import N_PARTS, PART_BONE

    V = np.asarray(model.vertices_m, np.float32)
    UV = np.asarray(model.uv, np.float32)
    F = np.asarray(model.faces, np.int64)
    part = model_parts(model)
    fp = part[F]
    inside = (fp[:, 0] == fp[:, 1]) & (fp[:, 1] == fp[:, 2])
    index_in_part = np.full(len(V), -1, np.int64)
    cages = []
    for k in range(N_PARTS):
        used, v, uv, f = _sub_mesh(V, UV, F[inside & (fp[:, 0] == k)])
        index_in_part[used] = np.arange(len(used))
        cages.append(Obj("CageMesh", [("vertices", Structs("SerializableVector3", V3, v)),
                                      ("triangles", f.reshape(-1)), ("uvs", Structs("SerializableVector2", ("x", "y"), uv))]))
    links = []
    span = F[~inside]
    for g in range(len(GROUP_NAMES)):
        used, v, uv, f = _sub_mesh(V, UV, span[PART_GROUP[part[span[:, 0]]] == g])
        links.append(Obj("LinkingMesh", [("vertices", Structs("SerializableVector3", V3, v)),
                                         ("triangles", f.reshape(-1)), ("uvs", Structs("SerializableVector2", ("x", "y"), uv)),
                                         ("hookPart", part[used].astype(np.int32)),
                                         ("hookVertex", index_in_part[used].astype(np.int32))]))
    rgb = _rgb(model.texture_jpeg)
    h, w = rgb.shape[:2]
    textures = []
    for g in range(len(GROUP_NAMES)):
        uv = UV[PART_GROUP[part] == g]
        if len(uv):
            x0, x1 = (np.clip([uv[:, 0].min(), uv[:, 0].max()], 0, 1) * (w - 1)).astype(int)
            y0, y1 = (np.clip([uv[:, 1].min(), uv[:, 1].max()], 0, 1) * (h - 1)).astype(int)
            crop = np.ascontiguousarray(rgb[y0:y1 + 1, x0:x1 + 1])
        else:
            crop = np.zeros((1, 1, 3), np.uint8)
        textures.append(Obj("GroupTexture", [("width", int(crop.shape[1])), ("height", int(crop.shape[0])),
                                             ("rgb", crop.tobytes())]))
    J = np.asarray(model.joints_m, np.float32)
    R = np.asarray(model.bind_rotation_xyzw, np.float32)
    root = Obj("BodyScan", [("containerPositions", Structs("SerializableVector3", V3, J[PART_BONE[:, 0]])),
                            ("containerRotations", Structs("SerializableQuaternion", QUAT, R[PART_BONE[:, 0]])),
                            ("parts", cages), ("textures", textures), ("linkingMeshes", links)])
    counts = {"parts": N_PARTS, "part_triangles": int(inside.sum()), "linking_triangles": int((~inside).sum()),
              "texture_rgb_bytes": int(sum(len(t.members[2][1]) for t in textures))}
    return root, counts


def model_baselines(model, net_scan_payload_bytes: int | None = None) -> dict:
    """Sizes of the model through each model baseline (bytes), the thesis's scan beside them."""
    root, counts = thesis_scan_object(model)
    if net_scan_payload_bytes is None:
        from bodycast import scancodec
        net_scan_payload_bytes = len(scancodec.encode(model)[1])
    return {"vertices": int(len(model.vertices_m)), "triangles": int(len(model.faces)),
            "thesis_scan_file": {"bytes": len(serialize(root)), **counts, "thesis_bytes": THESIS_SCAN_BYTES},
            "uncompressed_model": uncompressed_model(model), "draco_geometry_bytes": draco_geometry(model),
            "net_scan_payload_bytes": int(net_scan_payload_bytes)}


def measure(model, frames: list[tuple[int, list[dict]]], recording: str = "", ours: dict | None = None) -> dict:
    """Every baseline: the skeleton ones on ``frames``, the model ones on ``model``; ``ours`` is
    :func:`benchmarks.skeleton.measure` on the same frames (computed when not given)."""
    from .skeleton import measure as skeleton_measure

    ours = ours or skeleton_measure(frames)
    return {"bench": "baselines", "recording": recording, "skeleton": skeleton_baselines(frames),
            "bodycast_skeleton": {"payload_bytes_mean": ours["bytes_per_frame_mean"], "frames": ours["frames"]},
            "raw_kinect_frame": raw_kinect_frame(), "mekuria_frame_bytes": MEKURIA_FRAME_BYTES,
            "model": model_baselines(model)}


def synthetic_model(imperfections: bool = False):
    """The body model the rigger builds from the synthetic capture (:mod:`benchmarks.rigger`)."""
    from services.rigger.build import build_model

    from .rigger import synthetic_capture

    return build_model(synthetic_capture(imperfections)[0])[0]


def add_arguments(p):
    p.add_argument("--input", type=skeleton_file, default=None,
                   help="skeleton recording for the frame baselines (default: the kinectron Kinect v2 recording)")
    add_json_flag(p)


def run(args) -> int:
    from bodycast.skeleton_file import load_recording

    path = str(args.input or kinectron_recording())
    frames = load_recording(path)
    print(f"bench baselines: {len(frames)} skeleton frames from {path}; building the body model ...", file=sys.stderr)
    return emit(measure(synthetic_model(), frames, path), args.json)
