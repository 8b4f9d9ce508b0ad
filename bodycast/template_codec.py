"""Compact wire form of a template body model (net.scan codec ``template-jpeg/1``).

The receiver holds the template (:mod:`bodycast.template_body`, installed with bodycast by
``scripts/fetch-person.sh``), so a model made by the rigger's ``template`` method travels as the
few numbers that rebuild it there, plus its texture. Payload (version 1): one msgpack map::

    "v"         int 1 (a receiver refuses other versions: ``bad_payload``)
    "template"  str   bodycast.template_body.template_id of the sender's template; a receiver
                      whose template differs refuses the model (``foreign_template``), one
                      without the data says so (``no_template``)
    "w"         bin   (K,) float32 LE shape weights (K from the template id)
    "stretch"   bin   (25,) float32 LE stretch along each bone
    "disp"      bin   zlib of (13380,) int16 LE offsets along the posed normals, in steps of
                      ``"disp_step_m"`` (float; 0.5 mm: |error| <= 0.25 mm; the rigger rounds
                      to the same steps before it builds the model, so sender and receiver
                      hold the same surface)
    "joints_m"  bin   (25, 3) float32 LE bind joints, metres
    "bind_rot"  bin   (25, 4) float32 LE bind rotations xyzw
    "tex"       bin   the texture JPEG, as the rigger made it when the payload fits ``TARGET_BYTES``
                      (64 KiB, the issue's budget), else re-encoded at quality 85, 75, ... (not
                      under 50) until it does; then lower still only if over ``max_bytes``
    "meta"      map   optional floats build_s, icp_rmse_m, boundary_length_m

The receiver rebuilds the body with :func:`bodycast.template_body.posed_surface` (the function
the rigger used), duplicates the UV seam vertices and takes the template's own skin weights.
The full mesh is never sent; ``bodycast export`` still writes the full glTF from ``scan.body``.
"""
from __future__ import annotations

import zlib

import cv2
import msgpack
import numpy as np

from .model import BodyModel
from .scancodec import ScanCodecError

CODEC = "template-jpeg/1"
VERSION = 1
DISP_STEP_M = 0.0005
DEFAULT_MAX_BYTES = 1_000_000
TARGET_BYTES = 64 * 1024


def quantize_displacement(d: np.ndarray, step_m: float = DISP_STEP_M) -> np.ndarray:
    """(n,) metres -> the same offsets rounded to the wire's steps (int16 range), float32."""
    return (np.clip(np.round(np.asarray(d, np.float64) / step_m), -32767, 32767) * step_m).astype(np.float32)


def can_encode(model: BodyModel) -> bool:
    """Whether the model carries what this codec sends (a template method model)."""
    t = model.template
    return model.method == "template" and isinstance(t, dict) and all(
        k in t for k in ("id", "shape_weights", "bone_stretch", "displacement_m"))


def encode(model: BodyModel, quality: int = 85, max_bytes: int = DEFAULT_MAX_BYTES) -> tuple[str, bytes]:
    """Template BodyModel -> (codec name, payload bytes). ValueError when the model is not one."""
    if not can_encode(model):
        raise ValueError("not a template model (no template fields)")
    t = model.template
    q = np.clip(np.round(np.asarray(t["displacement_m"], np.float64) / DISP_STEP_M), -32767, 32767).astype("<i2")
    meta = {k: float(getattr(model, k)) for k in ("build_s", "icp_rmse_m", "boundary_length_m")
            if getattr(model, k) is not None}
    base = {"v": VERSION, "template": str(t["id"]),
            "w": np.ascontiguousarray(t["shape_weights"], "<f4").tobytes(),
            "stretch": np.ascontiguousarray(t["bone_stretch"], "<f4").tobytes(),
            "disp": zlib.compress(q.tobytes(), 9), "disp_step_m": DISP_STEP_M,
            "joints_m": np.ascontiguousarray(model.joints_m, "<f4").tobytes(),
            "bind_rot": np.ascontiguousarray(model.bind_rotation_xyzw, "<f4").tobytes(), "meta": meta}
    tex = bytes(model.texture_jpeg)
    payload = msgpack.packb({**base, "tex": tex}, use_bin_type=True)
    img, q = None, min(int(quality), 85) + 10
    while (len(payload) > TARGET_BYTES and q > 50) or (len(payload) > max_bytes and q > 20):
        img = cv2.imdecode(np.frombuffer(model.texture_jpeg, np.uint8), cv2.IMREAD_COLOR) if img is None else img
        if img is None:
            raise ValueError("the model's texture does not decode")
        q -= 10
        tex = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, q])[1].tobytes()
        payload = msgpack.packb({**base, "tex": tex}, use_bin_type=True)
    if len(payload) > max_bytes:
        raise ValueError(f"template model needs {len(payload)} bytes (> {max_bytes})")
    return CODEC, payload


def decode(payload: bytes, scan_id: int = 0, template=None) -> BodyModel:
    """Payload -> BodyModel rebuilt from this receiver's template (``template``: a loaded
    :class:`bodycast.template_body.Template`, default the installed one). Raises
    :class:`bodycast.scancodec.ScanCodecError`: ``not_msgpack`` (truncated or not msgpack),
    ``bad_payload``, ``no_template``, ``foreign_template``."""
    from . import template_body

    try:
        d = msgpack.unpackb(bytes(payload), raw=False)
    except Exception as e:
        raise ScanCodecError("not_msgpack", f"{type(e).__name__}: {e}") from None
    if not isinstance(d, dict) or d.get("v") != VERSION:
        raise ScanCodecError("bad_payload", f"not a version {VERSION} template payload map")
    if template is None:
        try:
            template = template_body.load()
        except template_body.TemplateMissing as e:
            raise ScanCodecError("no_template", f"this receiver has no template body to rebuild the model on ({e})") from None
    mine = template_body.template_id(template)
    if d.get("template") != mine:
        raise ScanCodecError("foreign_template", f"the model was fitted to template {d.get('template')!r}; "
                                                 f"this receiver holds {mine!r}")
    try:
        w = np.frombuffer(d["w"], "<f4").astype(np.float64)
        s = np.frombuffer(d["stretch"], "<f4").astype(np.float64)
        q = np.frombuffer(zlib.decompress(d["disp"]), "<i2")
        joints = np.frombuffer(d["joints_m"], "<f4").reshape(25, 3).astype(np.float32)
        rot = np.frombuffer(d["bind_rot"], "<f4").reshape(25, 4).astype(np.float32)
        step = float(d["disp_step_m"])
        tex = bytes(d["tex"])
        meta = d.get("meta") or {}
    except Exception as e:
        raise ScanCodecError("bad_payload", f"{type(e).__name__}: {e}") from None
    if len(w) != template.n_shapes or len(s) != 25 or len(q) != template_body.N_BODY:
        raise ScanCodecError("bad_payload", f"sizes {len(w)}/{len(s)}/{len(q)} do not fit the template")
    if not (np.isfinite(w).all() and np.isfinite(s).all() and np.isfinite(joints).all() and np.isfinite(rot).all()
            and 0 < step < 0.01):
        raise ScanCodecError("bad_payload", "non-finite numbers or a bad displacement step")
    disp = (q.astype(np.float64) * step).astype(np.float32)
    V, N = template_body.posed_surface(template, w, s, joints, rot, disp)
    src = template.uv_vertex
    return BodyModel(scan_id=int(scan_id), method="template", vertices_m=V[src].astype(np.float32),
                     faces=template.uv_faces.astype(np.int32), uv=template.uv.astype(np.float32), texture_jpeg=tex,
                     joints_m=joints, bind_rotation_xyzw=rot, skin_joints=template.skin_joints[src],
                     skin_weights=template.skin_weights[src], normals=N[src].astype(np.float32),
                     build_s=meta.get("build_s"), icp_rmse_m=meta.get("icp_rmse_m"),
                     boundary_length_m=meta.get("boundary_length_m"),
                     template={"id": mine, "shape_weights": w.astype(np.float32), "bone_stretch": s.astype(np.float32),
                               "displacement_m": disp})
