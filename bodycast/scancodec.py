"""Body model wire codec (net.scan payloads): Draco geometry, JPEG/WebP texture, quantized skin.

Used by the streamer (:func:`encode`) and every receiver (:func:`decode`).

Codec names: ``draco-jpeg/1`` (texture sent as JPEG) and ``draco-webp/1`` (texture sent as
WebP; the receiver re-encodes it as JPEG at quality 95 so ``BodyModel.texture_jpeg`` always
holds JPEG bytes), and ``template-jpeg/1`` (:mod:`bodycast.template_codec`: a ``template``
method model as its shape weights, quantised displacements and texture; :func:`encode` picks
it for such a model when the texture format is JPEG, :func:`decode` hands it over).

Payload layout (version 1): one msgpack map (binary values as msgpack bin)::

    "v"        int 1
    "draco"    bin   Draco mesh (DracoPy, compression level 7):
                     POSITION  quantized to ``pos_bits`` over the mesh's bounding cube; bits chosen
                               so that the step is <= 2/sqrt(3) * max_vertex_error (default 1 mm:
                               11 bits for a 1.8 m body), i.e. the max vertex error is <= 1 mm;
                     TEX_COORD quantized to ``uv_bits`` = ceil(log2(texture side)) + 2 bits
                               (error <= 1/8 texel);
                     generic "joints"  (N, 4) uint8 skin joint indices (lossless);
                     generic "weights" (N, 4) uint8 skin weights * 255, rows summing to exactly
                               255 (largest-remainder rounding; error <= 1/255 per weight);
                     generic "parts"   (N, 1) uint8 rigid part ids (cages method, when present).
                     Draco reorders vertices and faces; all attributes travel with their vertex,
                     triangle winding is kept.
    "tex"      bin   texture image (JPEG or WebP, see "tex_format"), at ``quality``
                     (default 85); when the original is already a JPEG no larger than the
                     re-encoded one it is sent unchanged (no generation loss).
    "tex_format" str "jpeg" | "webp"
    "joints_m" bin   (25, 3) float32 little-endian bind-pose joints, metres
    "bind_rot" bin   (25, 4) float32 little-endian bind rotations xyzw
    "method"   str   "skin" | "cages"
    "meta"     map   optional floats build_s, icp_rmse_m, boundary_length_m
    "pos_bits", "uv_bits" int  the quantization used (informative)

Normals are not sent: the receiver recomputes area-weighted vertex normals when the sender's
model had normals. When the payload would exceed ``max_bytes`` (default 1,000,000) the texture
quality is lowered step by step (down to 40), then the texture halved, until it fits.
"""
from __future__ import annotations

import math

import cv2
import DracoPy
import msgpack
import numpy as np

from .errors import ReasonError
from .mesh import vertex_normals
from .model import BodyModel

VERSION = 1
DEFAULT_QUALITY = 85
DEFAULT_MAX_BYTES = 1_000_000
DEFAULT_MAX_VERTEX_ERROR_M = 0.001
CODECS = ("draco-jpeg/1", "draco-webp/1", "template-jpeg/1")


class ScanCodecError(ReasonError):
    """A net.scan payload that cannot be decoded. ``reason``: drop-counter key."""


def quantize_weights(w: np.ndarray) -> np.ndarray:
    """(N, 4) float weights (rows sum to 1) -> (N, 4) uint8 summing to exactly 255 per row."""
    w = np.clip(np.asarray(w, np.float64), 0, None)
    s = w.sum(1, keepdims=True)
    w = np.where(s > 0, w / np.where(s > 0, s, 1), 0.25) * 255.0
    base = np.floor(w)
    rem = (255 - base.sum(1)).astype(np.int64)  # 0..3 units to hand out
    order = np.argsort(-(w - base), axis=1, kind="stable")
    add = np.zeros_like(base)
    rows = np.arange(len(w))
    for r in range(4):
        add[rows, order[:, r]] += (rem > r)
    return (base + add).astype(np.uint8)


def _pos_bits(vertices: np.ndarray, max_err_m: float) -> tuple[int, float, np.ndarray]:
    lo = vertices.min(0).astype(np.float64)
    rng = float((vertices.max(0) - lo).max()) or 1e-3
    step = 2.0 * max_err_m / math.sqrt(3) * 0.98
    bits = int(min(30, max(4, math.ceil(math.log2(rng / step + 1)))))
    return bits, rng, lo


def _texture(jpeg: bytes, fmt: str, quality: int, scale: float = 1.0) -> bytes:
    img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR) if jpeg else None
    if img is None:
        if jpeg:
            raise ValueError("texture is not a decodable image")
        img = np.full((8, 8, 3), 128, np.uint8)
    if scale != 1.0:
        img = cv2.resize(img, (max(8, int(img.shape[1] * scale)), max(8, int(img.shape[0] * scale))),
                         interpolation=cv2.INTER_AREA)
    if fmt == "webp":
        ok, buf = cv2.imencode(".webp", img, [cv2.IMWRITE_WEBP_QUALITY, int(quality)])
    else:
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(quality), cv2.IMWRITE_JPEG_OPTIMIZE, 1])
    if not ok:
        raise ValueError(f"texture encoding to {fmt} failed")
    out = buf.tobytes()
    if fmt == "jpeg" and scale == 1.0 and jpeg[:2] == b"\xff\xd8" and len(jpeg) <= len(out):
        return bytes(jpeg)
    return out


def _tex_side(jpeg: bytes) -> int:
    img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_REDUCED_GRAYSCALE_8) if jpeg else None
    return 1024 if img is None else 8 * max(img.shape[:2])


def encode(model: BodyModel, quality: int = DEFAULT_QUALITY, texture_format: str = "jpeg",
           max_bytes: int = DEFAULT_MAX_BYTES, max_vertex_error_m: float = DEFAULT_MAX_VERTEX_ERROR_M,
           compression_level: int = 7) -> tuple[str, bytes]:
    """BodyModel -> (codec name, payload bytes). See the module docstring for the layout."""
    if texture_format not in ("jpeg", "webp"):
        raise ValueError("texture_format must be jpeg or webp")
    from . import template_codec
    if texture_format == "jpeg" and template_codec.can_encode(model):
        return template_codec.encode(model, quality=quality, max_bytes=max_bytes)
    v = np.ascontiguousarray(model.vertices_m, np.float32)
    f = np.ascontiguousarray(model.faces, np.uint32)
    n = len(v)
    if n == 0 or len(f) == 0:
        raise ValueError("empty mesh")
    pos_bits, rng, lo = _pos_bits(v, max_vertex_error_m)
    side = _tex_side(model.texture_jpeg)
    uv_bits = int(min(30, math.ceil(math.log2(max(side, 2))) + 2))
    uv = np.ascontiguousarray(model.uv if model.uv is not None else np.zeros((n, 2)), np.float64)
    gen = {"joints": np.ascontiguousarray(model.skin_joints, np.uint8),
           "weights": np.ascontiguousarray(quantize_weights(model.skin_weights))}
    if model.parts is not None:
        gen["parts"] = np.ascontiguousarray(np.asarray(model.parts, np.uint8).reshape(n, 1))
    draco = DracoPy.encode(v, f, quantization_bits=pos_bits, compression_level=compression_level,
                           quantization_range=rng, quantization_origin=lo.tolist(), tex_coord=uv,
                           tex_coord_quantization_bits=uv_bits, generic_attributes=gen)
    meta = {k: float(getattr(model, k)) for k in ("build_s", "icp_rmse_m", "boundary_length_m")
            if getattr(model, k) is not None}
    base = {"v": VERSION, "draco": draco, "tex_format": texture_format,
            "joints_m": np.ascontiguousarray(model.joints_m, "<f4").tobytes(),
            "bind_rot": np.ascontiguousarray(model.bind_rotation_xyzw, "<f4").tobytes(),
            "method": model.method, "meta": meta, "pos_bits": pos_bits, "uv_bits": uv_bits,
            "normals": model.normals is not None}
    q, scale = int(quality), 1.0
    while True:
        tex = _texture(model.texture_jpeg, texture_format, q, scale)
        payload = msgpack.packb({**base, "tex": tex}, use_bin_type=True)
        if len(payload) <= max_bytes or (scale < 0.05):
            break
        if q > 40:
            q = max(40, q - 15)
        else:
            scale *= 0.5
    if len(payload) > max_bytes:
        raise ValueError(f"body model needs {len(payload)} bytes even with the smallest texture (> {max_bytes})")
    return f"draco-{texture_format}/{VERSION}", payload


def decode(codec_name: str, payload: bytes, scan_id: int = 0) -> BodyModel:
    """(codec name, payload) -> BodyModel (vertex order is Draco's, not the sender's).
    Raises :class:`ScanCodecError` for unknown codecs and corrupt payloads."""
    if codec_name not in CODECS:
        raise ScanCodecError("unknown_codec", f"a name of {len(str(codec_name))} characters, not one of {', '.join(CODECS)} "
                                              "(this build's)")  # the name itself is not quoted: it is outside input
    if codec_name == "template-jpeg/1":
        from . import template_codec
        return template_codec.decode(payload, scan_id)
    try:
        d = msgpack.unpackb(bytes(payload), raw=False)
    except Exception as e:
        raise ScanCodecError("not_msgpack", f"{type(e).__name__}: {' '.join(str(e).split())[:160]}") from None
    if not isinstance(d, dict) or d.get("v") != VERSION:
        raise ScanCodecError("bad_payload", "not a version 1 payload map")
    try:
        mesh = DracoPy.decode(d["draco"])
        v = np.asarray(mesh.points, np.float32).reshape(-1, 3)
        f = np.asarray(mesh.faces, np.int32).reshape(-1, 3)
        uv = np.asarray(mesh.tex_coord, np.float32).reshape(-1, 2)
        gen = {}
        for name in ("joints", "weights", "parts"):
            a = mesh.get_attribute_by_name(name) if hasattr(mesh, "get_attribute_by_name") else None
            if a is not None:
                gen[name] = np.asarray(a["data"] if isinstance(a, dict) else a)
        if "joints" not in gen or "weights" not in gen:
            raise ScanCodecError("bad_payload", "skin attributes missing")
        sj = gen["joints"].astype(np.uint8).reshape(-1, 4)
        sw = (gen["weights"].astype(np.float32).reshape(-1, 4) / 255.0)
        if not (len(sj) == len(sw) == len(uv) == len(v)) or (len(f) and (f.min() < 0 or f.max() >= len(v))):
            raise ScanCodecError("bad_payload", "attribute sizes disagree")
        if sj.max(initial=0) > 24:
            raise ScanCodecError("bad_payload", "skin joint index > 24")
        tex = bytes(d["tex"])
        if d.get("tex_format") == "webp":
            img = cv2.imdecode(np.frombuffer(tex, np.uint8), cv2.IMREAD_COLOR)
            if img is None:
                raise ScanCodecError("bad_texture", "WebP texture does not decode")
            tex = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes()
        joints = np.frombuffer(d["joints_m"], "<f4").reshape(25, 3).astype(np.float32)
        rot = np.frombuffer(d["bind_rot"], "<f4").reshape(25, 4).astype(np.float32)
        parts = gen["parts"].astype(np.uint8).reshape(-1) if "parts" in gen else None
        meta = d.get("meta") or {}
        normals = None
        if d.get("normals"):  # unit area-weighted; a vertex on no triangle gets +Y
            normals = vertex_normals(v, f, eps=0, isolated=(0.0, 1.0, 0.0)).astype(np.float32)
        return BodyModel(scan_id=int(scan_id), method=str(d["method"]), vertices_m=v, faces=f, uv=uv,
                         texture_jpeg=tex, joints_m=joints, bind_rotation_xyzw=rot, skin_joints=sj,
                         skin_weights=sw, normals=normals, parts=parts, build_s=meta.get("build_s"),
                         icp_rmse_m=meta.get("icp_rmse_m"), boundary_length_m=meta.get("boundary_length_m"))
    except ScanCodecError:
        raise
    except Exception as e:  # one bounded line (OpenCV's messages span lines)
        raise ScanCodecError("bad_payload", f"{type(e).__name__}: {' '.join(str(e).split())[:160]}") from None
