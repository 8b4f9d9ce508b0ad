"""The rigger's work, socket-free: a scan.capture field map in, a BodyModel out (or CaptureError).

Steps (each a plain function in a sibling module): check the capture (both views, enough
surface, the same person), align the back view on the front one (skeleton Kabsch, outline
refinement, ICP; :mod:`align`), then for ``method="skin"`` one closed surface (overlap removal +
screened Poisson + trimming, :mod:`surface`) with bone-heat skin weights (:mod:`weights`), or for
``method="cages"`` the thesis's construction (21 rigid cages cut from the two views, strips,
linking meshes, prefab hands and feet; :mod:`cages`) with one influence per vertex; then
the texture atlas (:mod:`atlas`; vertices on chart borders are duplicated and copy their
weights), bind pose (:mod:`bones`). ``method="template"`` fits the parametric MakeHuman body
instead (:mod:`template`: shape, displacement layer, its own weights and UV texture) and needs
only the front view: without a back view (``back`` absent or None) the alignment is skipped.
The model lives in the front frame's camera space.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from bodycast.mesh import vertex_normals
from bodycast.model import BodyModel

from . import align, atlas, bones, cages, rigid, skeleton_fit, surface, view_mesh, weights
from .errors import CaptureError

_last_scan_id = 0


def new_scan_id() -> int:
    """A fresh scan id: wall-clock milliseconds (mod 2^31), strictly increasing in this process."""
    global _last_scan_id
    s = max(int(time.time_ns() // 1_000_000) % (1 << 31), _last_scan_id + 1)
    _last_scan_id = s
    return s


@dataclass
class Params:
    """Tuning knobs (main.py fills them from its SETTINGS)."""
    method: str = "skin"  # skin | cages | template
    poisson_depth: int = 8
    trim_m: float = 0.06
    overlap_radius_m: float = 0.012
    icp: bool = True
    silhouette: bool = True
    max_sil_rmse_m: float = 0.02
    max_joint_rmse_m: float = 0.08
    max_icp_rmse_m: float = 0.015
    max_bone_diff: float = 0.2
    min_view_vertices: int = 500
    atlas_px: int = 1024
    jpeg_quality: int = 90
    heat_voxel_m: float = 0.02
    template_px: int = 512


@dataclass
class Report:
    timings_s: dict = field(default_factory=dict)
    joint_rmse_m: float = float("nan")
    icp_rmse_m: float = float("nan")
    icp_pairs: int = 0
    silhouette_rmse_m: float = float("nan")  # RMS outline residual of the final placement (silhouette.outline_residual)
    silhouette_points: int = 0
    silhouette_shift_m: float = float("nan")  # how far the outline refinement moved the back view
    skeleton_swapped: bool = False
    bone_diff: float = float("nan")
    boundary_length_m: float = float("nan")
    fit_rmse_m: float = float("nan")  # RMS distance of the observed points of both views to the surface
    surface_vertices: int = 0
    vertices: int = 0
    faces: int = 0
    seen_fraction: float = float("nan")
    overlap_removed: int = 0
    holes_filled: int = 0

    def as_dict(self) -> dict:
        return {k: ((round(v, 6) if np.isfinite(v) else None) if isinstance(v, float) else v)
                for k, v in self.__dict__.items()}


def check_view(name: str, view, min_vertices: int) -> None:
    if not isinstance(view, dict) or "mesh" not in view or "body" not in view:
        raise CaptureError("view_missing", f"the {name} view is missing")
    m = view["mesh"]
    nv = len(m.get("vertices_m", ())) if isinstance(m, dict) else 0
    if nv < min_vertices or len(m.get("faces", ())) == 0:
        raise CaptureError("view_missing", f"the {name} view has {nv} vertices (< {min_vertices}): no surface")
    for k in ("uv", "texture_jpeg"):
        if m.get(k) is None or (k == "uv" and len(m[k]) != nv):
            raise CaptureError("no_texture", f"the {name} view has no {k}")
    p = np.asarray(view["body"]["position_m"])
    if p.shape != (25, 3) or not np.isfinite(p).all():
        raise CaptureError("bad_skeleton", f"the {name} view's skeleton is not 25 finite joints")


def build_model(capture: dict, p: Params = Params(), scan_id: int | None = None) -> tuple[BodyModel, Report]:
    """scan_capture field map -> (BodyModel, Report). Raises CaptureError (reason, detail) for a
    capture no model can be built from: view_missing, no_texture, bad_skeleton, untracked,
    different_people, alignment_failed, surface_failed."""
    t_all = time.perf_counter()
    rep = Report()
    tm = rep.timings_s

    def lap(name, t0):
        tm[name] = round(time.perf_counter() - t0, 4)
        return time.perf_counter()

    t = time.perf_counter()
    if not isinstance(capture, dict):
        raise CaptureError("view_missing", "no capture")
    front, back = capture.get("front"), capture.get("back")
    check_view("front", front, p.min_view_vertices)
    if p.method == "template" and back is None:  # one view is enough for the template
        return _template_model(front, None, None, p, rep, t_all, scan_id)
    check_view("back", back, p.min_view_vertices)
    rep.bone_diff = skeleton_fit.check_same_person(front["body"], back["body"], p.max_bone_diff)
    al = align.align_views(front, back, p.max_joint_rmse_m, p.max_icp_rmse_m, use_icp=p.icp,
                          use_silhouette=p.silhouette, max_sil_rmse_m=p.max_sil_rmse_m)
    rep.joint_rmse_m, rep.icp_rmse_m, rep.icp_pairs, rep.skeleton_swapped = (al.joint_rmse_m, al.icp_rmse_m,
                                                                             al.icp_pairs, al.swapped)
    rep.silhouette_rmse_m, rep.silhouette_points, rep.silhouette_shift_m = al.sil_rmse_m, al.sil_points, al.sil_shift_m
    t = lap("align", t)
    T = al.T
    if p.method == "template":
        return _template_model(front, back, T, p, rep, t_all, scan_id, al)
    parts = None
    if p.method == "cages":  # the thesis's construction: its own mesh from the two views
        cm = cages.build_cages(front, back, T, al.swapped)
        V, F = cm.vertices_m, cm.faces
        if len(F) < 1000:
            raise CaptureError("surface_failed", f"the cage model has only {len(F)} faces")
        rep.overlap_removed = cm.overlap_removed
        rep.boundary_length_m = cm.boundary_length_m
        rep.holes_filled = cm.prefabs
        rep.fit_rmse_m = surface.rms_distance(cm.observed_m, V, F)
        rep.surface_vertices = len(V)
        Vn = vertex_normals(V, F)
        t = lap("cages", t)
        joints_m, bind_q = bones.bind_pose(front["body"])
        sj, sw = cages.cage_weights(cm.parts)
        parts = cm.parts
    elif p.method == "skin":
        fm, bm = front["mesh"], back["mesh"]
        Pf = np.asarray(fm["vertices_m"], np.float64)
        Nf = view_mesh.normals(fm)
        Pb = rigid.apply(T, bm["vertices_m"])
        Nb = view_mesh.normals(bm) @ T[:3, :3].T
        kf, kb = surface.remove_overlap(Pf, Nf, np.zeros(3), Pb, Nb, T[:3, 3], p.overlap_radius_m)
        rep.overlap_removed = int((~kf).sum() + (~kb).sum())
        P = np.concatenate([Pf[kf], Pb[kb]])
        N = np.concatenate([Nf[kf], Nb[kb]])
        srf = surface.reconstruct(P, N, p.poisson_depth, p.trim_m)
        if len(srf.faces) < 1000:
            raise CaptureError("surface_failed", f"the reconstructed surface has only {len(srf.faces)} faces")
        rep.boundary_length_m = srf.boundary_length_m
        rep.holes_filled = srf.holes_filled
        rep.fit_rmse_m = surface.rms_distance(P, srf.vertices_m, srf.faces)
        rep.surface_vertices = len(srf.vertices_m)
        V, F = srf.vertices_m, srf.faces
        Vn = vertex_normals(V, F)
        t = lap("surface", t)
        joints_m, bind_q = bones.bind_pose(front["body"])
        sj, sw, _ = weights.bone_heat(V, F, Vn, joints_m, solve_voxel_m=p.heat_voxel_m)
    else:
        raise ValueError(f"unknown method {p.method!r}: skin, cages or template")
    t = lap("weights", t)
    at = atlas.build_atlas(V, F, Vn, front, back, T, p.atlas_px, p.jpeg_quality)
    rep.seen_fraction = at.seen_fraction
    t = lap("atlas", t)
    src = at.source
    build_s = time.perf_counter() - t_all
    tm["total"] = round(build_s, 4)
    model = BodyModel(scan_id=new_scan_id() if scan_id is None else int(scan_id), method=p.method,
                      vertices_m=at.vertices_m, faces=at.faces, uv=at.uv, texture_jpeg=at.texture_jpeg,
                      joints_m=joints_m, bind_rotation_xyzw=bind_q, skin_joints=sj[src], skin_weights=sw[src],
                      normals=Vn[src].astype(np.float32), parts=None if parts is None else parts[src],
                      build_s=build_s, icp_rmse_m=al.icp_rmse_m if np.isfinite(al.icp_rmse_m) else None,
                      boundary_length_m=rep.boundary_length_m,
                      silhouette_rmse_m=al.sil_rmse_m if np.isfinite(al.sil_rmse_m) else None)
    rep.vertices, rep.faces = len(model.vertices_m), len(model.faces)
    return model, rep


def _template_model(front: dict, back: dict | None, T: np.ndarray | None, p: Params, rep: Report, t_all: float,
                    scan_id: int | None, al=None) -> tuple[BodyModel, Report]:
    """The ``template`` method's model (back and T None for a front-only capture)."""
    from bodycast import template_body
    from .template.build import build_template_body

    try:
        tmpl = template_body.load()
    except template_body.TemplateMissing as e:
        raise CaptureError("surface_failed", str(e)) from e
    joints_m, bind_q = bones.bind_pose(front["body"])
    tb = build_template_body(tmpl, front, back, T, joints_m, bind_q, p.template_px, p.jpeg_quality)
    rep.timings_s.update(tb.timings_s)
    rep.fit_rmse_m = tb.fit_rmse_m
    rep.seen_fraction = tb.seen_fraction
    rep.boundary_length_m = 0.0  # the template's mesh is closed and the layer only moves vertices
    rep.surface_vertices = template_body.N_BODY
    build_s = time.perf_counter() - t_all
    rep.timings_s["total"] = round(build_s, 4)
    sil = al.sil_rmse_m if al is not None and np.isfinite(al.sil_rmse_m) else None
    icp = al.icp_rmse_m if al is not None and np.isfinite(al.icp_rmse_m) else None
    model = BodyModel(scan_id=new_scan_id() if scan_id is None else int(scan_id), method="template",
                      vertices_m=tb.vertices_m, faces=tb.faces, uv=tb.uv, texture_jpeg=tb.texture_jpeg,
                      joints_m=joints_m, bind_rotation_xyzw=bind_q, skin_joints=tb.skin_joints,
                      skin_weights=tb.skin_weights, normals=tb.normals, build_s=build_s, icp_rmse_m=icp,
                      boundary_length_m=0.0, silhouette_rmse_m=sil, template=tb.template)
    rep.vertices, rep.faces = len(model.vertices_m), len(model.faces)
    return model, rep
