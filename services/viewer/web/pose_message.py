"""The pose message the viewer sends the web page: one skeleton frame as the model's bone
rotations, binary, <= 200 bytes (never per-vertex data: the page skins on the GPU).

The rotations come from the same code as the desktop viewer's skinning
(:func:`bodycast.bone_frames.bone_matrices` with the model's bind rotations as ``rest``, exactly as
:meth:`services.viewer.animate.Skinner.matrices` calls it). The glTF the page loads
(:mod:`bodycast.gltf`) has one joint node per influence, so a bone's world rotation ``R_j`` is
reached by giving node ``j`` the local rotation ``R_parent(j)^T R_j`` (the root: ``R_0``) and
the root node the root joint's position; the other nodes keep their bind offsets (the model's
own bone lengths). Leaf joints carry their parent's rotation (identity locally) and are not sent.

Layout (little-endian, :data:`POSE_BYTES` = 172 bytes)::

    u8   kind = 1 (POSE)
    u8   flags (0)
    u16  scan id, low 16 bits (the model the pose was made for)
    u32  pose number (the viewer's, per connection stream; the page echoes it back)
    i64  stamp_ns: the skeleton frame's capture stamp (sensor clock)
    3 x f32  root joint position, metres, camera space
    18 x (4 x i16)  local rotation quaternions (x, y, z, w) * 32767, w >= 0, of the joints in
                    :data:`MOVING` (JointType order without the leaves)
"""
from __future__ import annotations

import struct

import numpy as np

from bodycast import bone_frames
from bodycast.rotations import mat_to_quat
from bodycast.skeleton import LEAVES, N_JOINTS, PARENTS

POSE = 1
#: joints whose local rotation is sent (every joint but the leaves), JointType order
MOVING = tuple(j for j in range(N_JOINTS) if j not in LEAVES)
HEADER = struct.Struct("<BBHIq3f")
POSE_BYTES = HEADER.size + 8 * len(MOVING)
_Q_SCALE = 32767.0


def local_rotations(frame: dict, bind_rotation_xyzw: np.ndarray) -> np.ndarray:
    """One skeleton frame (``position_m`` (25, 3) metres camera space, optional
    ``orientation_xyzw`` (25, 4) and ``has_orientation``) -> (25, 4) float64 xyzw rotation of each
    joint node relative to its parent node (the root: its world rotation), w >= 0."""
    return local_from_bones(bone_frames.bone_matrices(frame["position_m"], frame.get("orientation_xyzw"),
                                                      bool(frame.get("has_orientation")), rest=bind_rotation_xyzw))


def local_from_bones(R: np.ndarray) -> np.ndarray:
    """(25, 3, 3) bone rotations (camera space, the bind rotations as rest) -> (25, 4) float64
    xyzw rotation of each joint node relative to its parent node (the root: its world rotation), w >= 0."""
    Rp = R[np.maximum(PARENTS, 0).astype(np.int64)]
    Rp[0] = np.eye(3)
    return mat_to_quat(np.swapaxes(Rp, -1, -2) @ R)


def encode(frame: dict, bind_rotation_xyzw: np.ndarray, number: int, scan_id: int) -> bytes:
    """The :data:`POSE_BYTES`-byte pose message of one skeleton frame (see the module docstring)."""
    R = bone_frames.bone_matrices(frame["position_m"], frame.get("orientation_xyzw"), bool(frame.get("has_orientation")),
                                  rest=bind_rotation_xyzw)
    return encode_bones(R, np.asarray(frame["position_m"])[0], int(frame.get("stamp_ns", 0)), number, scan_id)


def encode_bones(R: np.ndarray, root_m, stamp_ns: int, number: int, scan_id: int) -> bytes:
    """The pose message from a frame's (25, 3, 3) bone rotations (as
    :meth:`services.viewer.animate.Skinner.bones` gives them: the viewer works them out once per
    frame for the desktop view and the page), its (3,) root joint position (metres) and stamp."""
    q = local_from_bones(R)[list(MOVING)]
    root = np.asarray(root_m, np.float64)
    head = HEADER.pack(POSE, 0, int(scan_id) & 0xFFFF, int(number) & 0xFFFFFFFF, int(stamp_ns),
                       *(float(x) for x in root))
    return head + np.round(np.clip(q, -1.0, 1.0) * _Q_SCALE).astype("<i2").tobytes()


def decode(data: bytes) -> dict:
    """Read a pose message back (tests, the benchmark): {scan_id, number, stamp_ns, root_m (3,),
    local_xyzw (25, 4) with the leaves set to identity}. Raises ValueError on a wrong size or kind."""
    if len(data) != POSE_BYTES or data[0] != POSE:
        raise ValueError(f"not a pose message ({len(data)} bytes, kind {data[:1].hex() or '-'})")
    kind, flags, scan, number, stamp, x, y, z = HEADER.unpack_from(data)
    q = np.zeros((N_JOINTS, 4))
    q[:, 3] = 1.0
    q[list(MOVING)] = np.frombuffer(data, "<i2", offset=HEADER.size).reshape(-1, 4) / _Q_SCALE
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return {"scan_id": scan, "number": number, "stamp_ns": stamp, "root_m": np.array([x, y, z]), "local_xyzw": q}
