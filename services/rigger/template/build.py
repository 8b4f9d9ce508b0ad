"""The template chain: aligned views in, a closed skinned textured template body out.

1. observed points: the front view's vertices, and the back view's placed by ``T`` (back camera
   -> front camera; none for a front-only capture), with outward normals from their own faces;
   their rims (2 rings) are left out of the shape fit, where depth is least reliable;
2. shape + bind pose (:mod:`.fit`): the template posed on the front skeleton, target weights by
   bounded least squares on bone lengths and point-to-plane pairs;
3. displacement layer (:mod:`.displace`) along the posed normals, from every observed point;
4. skin weights: the template's own (25 Kinect influences), carried through the displacement
   (a vertex keeps its weights, it only moves along its normal);
5. texture (:mod:`.bake`) in the template's UV layout; vertices on UV seams are duplicated.

The body is closed whatever the views saw: the template's mesh is (0 open edges), and the
displacement only moves its vertices. Everything in the front camera space, metres.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from bodycast import template_body, template_codec
from bodycast.template_body import Template

from .. import rigid, surface, view_mesh
from . import bake, displace, fit

#: influences of the neck and head: the back of the head is hair, not the face seen through it
_HEAD_INFLUENCES = (2, 3)
#: influences of the hands (Wrist, Hand: their displacement is bounded tighter; the sensor barely
#: resolves fingers, and a finger's points would pull its neighbour)
_LIMB_INFLUENCES = (6, 7, 10, 11)


@dataclass
class TemplateBody:
    vertices_m: np.ndarray  # (M, 3) float32, UV seam vertices duplicated
    faces: np.ndarray  # (F, 3) int32
    uv: np.ndarray  # (M, 2) float32
    normals: np.ndarray  # (M, 3) float32
    skin_joints: np.ndarray  # (M, 4) uint8
    skin_weights: np.ndarray  # (M, 4) float32
    texture_jpeg: bytes
    template: dict  # BodyModel.template: id, shape_weights (K,), bone_stretch (25,), displacement_m (13380,)
    fit_rmse_m: float  # RMS distance of the observed points to the final surface
    seen_fraction: float
    inferred_fraction: float
    timings_s: dict = field(default_factory=dict)


def observed(front: dict, back: dict | None, T: np.ndarray | None):
    """-> (points (P, 3), normals (P, 3), inner (P,) bool: off the views' rims), front frame."""
    Ps, Ns, inner = [], [], []
    for view, Tv in ((front, np.eye(4)), (back, T)):
        if view is None:
            continue
        m = view["mesh"]
        Ps.append(rigid.apply(Tv, m["vertices_m"]))
        Ns.append(view_mesh.normals(m) @ Tv[:3, :3].T)
        inner.append(~view_mesh.near_boundary(m, 2))
    return np.concatenate(Ps), np.concatenate(Ns), np.concatenate(inner)


def build_template_body(t: Template, front: dict, back: dict | None, T: np.ndarray | None,
                        joints_m: np.ndarray, bind_xyzw: np.ndarray, texture_px: int = 512,
                        jpeg_quality: int = 90, fit_rounds: int = 4) -> TemplateBody:
    """Front view (+ back view and its (4, 4) back -> front transform, or None, None), the
    bind skeleton ((25, 3) metres, (25, 4) xyzw bone frames; the front's) -> :class:`TemplateBody`."""
    tm = {}
    t0 = time.perf_counter()
    P, Pn, inner = observed(front, back, T)
    f = fit.fit_shape(t, joints_m, bind_xyzw, P[inner], Pn[inner], rounds=fit_rounds)
    tm["fit"] = round(time.perf_counter() - t0, 4)
    t0 = time.perf_counter()
    limb = np.isin(t.skin_joints[:, 0], _LIMB_INFLUENCES)
    meshes = [(rigid.apply(Tv, v["mesh"]["vertices_m"]), v["mesh"]["faces"])
              for v, Tv in ((front, np.eye(4)), (back, T)) if v is not None]
    d, _ = displace.displacement(f.vertices_m, f.normals, t.faces, P, Pn, meshes, limb=limb)
    # the body as a receiver of the compact wire form rebuilds it (float32 numbers, offsets in
    # the wire's steps): sender and receiver then hold the same surface
    w32, s32 = f.weights.astype(np.float32), f.stretch.astype(np.float32)
    d = template_codec.quantize_displacement(d)
    V, N = template_body.posed_surface(t, w32, s32, joints_m, bind_xyzw, d)
    rms = surface.rms_distance(P[inner], V, t.faces)
    tm["displace"] = round(time.perf_counter() - t0, 4)
    t0 = time.perf_counter()
    src = t.uv_vertex
    views = [(front["mesh"], np.eye(4))] + ([(back["mesh"], T)] if back is not None else [])
    head = np.isin(t.skin_joints[:, 0], _HEAD_INFLUENCES)[t.faces].all(1)
    bk = bake.bake(V[src], N[src], t.uv, t.uv_faces, views, texture_px, jpeg_quality, through_faces=~head)
    tm["bake"] = round(time.perf_counter() - t0, 4)
    return TemplateBody(vertices_m=V[src].astype(np.float32), faces=t.uv_faces.astype(np.int32),
                        uv=t.uv.astype(np.float32), normals=N[src].astype(np.float32),
                        skin_joints=t.skin_joints[src].astype(np.uint8), skin_weights=t.skin_weights[src],
                        texture_jpeg=bk.texture_jpeg,
                        template={"id": template_body.template_id(t), "shape_weights": w32, "bone_stretch": s32,
                                  "displacement_m": d},
                        fit_rmse_m=rms, seen_fraction=bk.seen_fraction, inferred_fraction=bk.inferred_fraction,
                        timings_s=tm)
