"""The segmenter's work, socket-free: one capture instant in, a view (and maybe a capture) out.

:class:`ViewBuilder` turns a :class:`~services.segmenter.pairing.FrameSet` into a ``view``
field map (schemas/view.json) — mask, mesh, texture, quality, facing — or raises
:class:`Reject` with a counted reason. :class:`Segmenter` adds the state across frames: the
tracked body, motion, automatic stance selection and the manual ``front|back|reset`` commands,
and produces ``scan.view`` and ``scan.capture`` field maps. ``main.py`` only wires the bus.

Reject reasons (the counter keys): ``no_calibration``, ``depth_missing``, ``depth_empty`` (all
zero), ``no_body`` (no tracked body, or the chosen one is missing), ``nan_joints``,
``body_index_missing``, ``mask_empty`` (no pixel of the body), ``too_few_px`` (fewer than
``min_valid_px`` after cleaning), ``mesh_empty``, ``no_color``, ``size_mismatch``.
"""
from __future__ import annotations

import dataclasses
import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from bodycast.camera import Calibration
from bodycast.errors import ReasonError

from . import depth_mesh, facing, mask as masks, quality, texture
from .mirror import mirror_body
from .pairing import FrameSet
from .selector import Candidate, Selector, SelectorParams, Stance, check_scanning_pose, pair_stances


class Reject(ReasonError):
    """A frame set the segmenter cannot make a view of; ``reason`` is one of the keys above."""


@dataclass
class Params:
    """Tuning knobs (main.py fills them from its SETTINGS)."""
    body_number: int = -1  # -1: follow the tracked body automatically
    mask_rule: str = "opencv"
    mask_kernel_px: int = 3
    mask_open_iters: int = 1
    mask_close_iters: int = 1
    depth_gate_m: float = 0.4
    jump_rel: float = 0.02
    min_valid_px: int = 500
    occlusion_tol_rel: float = 0.012
    texture_scale: float = 1.0
    texture_margin_px: int = 8
    jpeg_quality: int = 90
    face_cascade: str = "haarcascade_frontalface_default.xml"
    color_reduce: int = 2  # decode JPEG colour at 1/N size (1, 2, 4, 8); captured views are rebuilt at full size
    face_every: int = 3  # run the face detector every N frames (seq), reuse its answer in between
    auto_capture: bool = True
    selector: SelectorParams = field(default_factory=SelectorParams)
    facing: facing.FacingParams = field(default_factory=facing.FacingParams)


@dataclass
class BuiltView:
    """One built view plus what the selector and tests need."""
    view: dict  # view.json field map
    scan_pose: bool
    pose_why: str
    mask: masks.MaskResult
    mesh: depth_mesh.GridMesh
    tex: texture.Texture
    visible: np.ndarray  # (N,) bool colour visibility of each vertex
    cues: facing.FacingCues | None
    timings_ms: dict


def _finite_joints(b: dict) -> bool:
    p = np.asarray(b["position_m"])
    return bool(np.isfinite(p).all())


class ViewBuilder:
    def __init__(self, calib: Calibration, p: Params = Params()):
        self.calib = calib
        self.p = p
        self.rays = depth_mesh.ray_grid(calib.depth)
        self._cal_k = {k: texture.reduced_color(calib, k) for k in (1, 2, 4, 8)}
        self.face = facing.FaceCue(p.face_cascade) if p.face_cascade else None
        self._face_last: tuple | None = None  # (seq, head (3,), faces found or None)

    def _color_scale(self, shape) -> int | None:
        """1 when a colour image matches the calibration, k when it is 1/k of it, else None."""
        for k, c in self._cal_k.items():
            if tuple(shape[:2]) == (c.color.height_px, c.color.width_px):
                return k
        return None

    def _face_for(self, seq: int, joints: np.ndarray):
        """The face search for this frame: a fresh detection every ``face_every`` frames, else the
        last answer while the head stayed within 5 cm (facing changes slowly; the detector is
        the costliest step). Returns a callable for facing.facing_cues or None."""
        if self.face is None:
            return None
        head = joints[facing.HEAD]
        last = self._face_last
        if last is not None and 0 < seq - last[0] < self.p.face_every and np.linalg.norm(head - last[1]) < 0.05:
            return facing.CachedFace(last[2])
        return facing.RecordingFace(self.face, lambda n: setattr(self, "_face_last", (seq, head.copy(), n)))

    def build(self, fs: FrameSet, body: dict, prev_joints: np.ndarray | None = None) -> BuiltView:
        """Build the view of ``body`` (a body.json field map) in ``fs``; raise :class:`Reject`."""
        p, cal = self.p, self.calib
        t0 = time.perf_counter()
        tm = {}
        depth = fs.depth_mm
        if depth is None:
            raise Reject("depth_missing")
        if depth.shape != (cal.depth.height_px, cal.depth.width_px):
            raise Reject("size_mismatch", f"depth {depth.shape} vs calibration {cal.depth.width_px}x{cal.depth.height_px}")
        if fs.body_index is None:
            raise Reject("body_index_missing")
        if fs.body_index.shape != depth.shape:
            raise Reject("size_mismatch", f"body_index {fs.body_index.shape} vs depth {depth.shape}")
        joints = np.asarray(body["position_m"], np.float64)
        state = np.asarray(body["tracking_state"])
        zj = joints[:, 2][state > 0] if (state > 0).any() else joints[:, 2]
        gate = (float(zj.min()) - p.depth_gate_m, float(zj.max()) + p.depth_gate_m) if p.depth_gate_m > 0 else None
        m = masks.clean_mask(fs.body_index, int(body["body_number"]), depth, rule=p.mask_rule,
                             kernel_px=p.mask_kernel_px, open_iters=p.mask_open_iters,
                             close_iters=p.mask_close_iters, depth_range_m=gate)
        if m.raw_px == 0:
            raise Reject("mask_empty", f"no pixel of body {body['body_number']}")
        if m.valid_px < p.min_valid_px:
            raise Reject("too_few_px", f"{m.valid_px} valid pixels < {p.min_valid_px}")
        t1 = time.perf_counter()
        tm["mask"] = (t1 - t0) * 1e3
        mesh = depth_mesh.grid_mesh(depth, m.valid, self.rays, m.bbox, p.jump_rel)
        if len(mesh.faces) == 0:
            raise Reject("mesh_empty")
        t2 = time.perf_counter()
        tm["mesh"] = (t2 - t1) * 1e3
        color = fs.color(p.color_reduce)
        if color is None:
            raise Reject("no_color")
        k = self._color_scale(color.shape)
        if k is None:
            raise Reject("size_mismatch", f"colour {color.shape[:2]} vs calibration {cal.color.width_px}x{cal.color.height_px}")
        cal = self._cal_k[k]
        uv_px, zc = texture.project_to_color(mesh.vertices_m, cal)
        # occluder candidates: every valid depth pixel around the body nearer than its far side
        r0, r1, c0, c1 = m.bbox
        pad = 24
        R0, R1, C0, C1 = max(0, r0 - pad), min(depth.shape[0], r1 + pad), max(0, c0 - pad), min(depth.shape[1], c1 + pad)
        dz = depth[R0:R1, C0:C1]
        zmax = int(mesh.vertices_m[:, 2].max() * 1000) + 1
        occ = (dz > 0) & (dz <= zmax) & ~m.valid[R0:R1, C0:C1]  # the mesh's own vertices are added below
        rr, cc = np.nonzero(occ)
        occ_pts = depth_mesh.backproject(dz[rr, cc].astype(np.float32) * np.float32(0.001), self.rays[R0 + rr, C0 + cc])
        o_uv, o_z = texture.project_to_color(occ_pts, cal)
        occ_uv, occ_z = np.concatenate([uv_px, o_uv]), np.concatenate([zc, o_z])
        vis = texture.zbuffer_visible(uv_px, zc, occ_uv, occ_z, (cal.color.width_px, cal.color.height_px),
                                      texture.default_cell_px(cal), p.occlusion_tol_rel)
        uv_fill = texture.fill_hidden(uv_px, vis, mesh.grid_index, mesh.vertices_m[:, 2])
        tex = texture.crop_texture(color, uv_fill, keep=vis if vis.any() else None,
                                   margin_px=max(1, round(p.texture_margin_px / k)), scale=p.texture_scale,
                                   jpeg_quality=p.jpeg_quality)
        t3 = time.perf_counter()
        tm["texture"] = (t3 - t2) * 1e3
        ch, cw = tex.crop_bgr.shape[:2]
        at = np.stack([tex.uv[vis, 0] * cw, tex.uv[vis, 1] * ch], -1) if vis.any() else None
        sharp = quality.sharpness(tex.crop_bgr, at)
        mot = quality.motion(joints, prev_joints, state)
        pose = check_scanning_pose(joints, state, intr=cal.depth, depth_mm=depth, mask=m.mask, bbox=m.bbox)
        cues = facing.facing_cues(color, joints, mesh.vertices_m, cal, self._face_for(fs.seq, joints), p.facing)
        t4 = time.perf_counter()
        tm["quality"] = (t4 - t3) * 1e3
        mesh_msg = {"vertices_m": mesh.vertices_m, "faces": mesh.faces, "normals": mesh.normals, "uv": tex.uv,
                    "texture_jpeg": tex.jpeg, "boundary": mesh.boundary}
        view = {"seq": int(fs.seq), "stamp_ns": int(fs.stamp_ns), "mesh": mesh_msg, "body": _clean_body(body),
                "facing": facing.classify(cues.score, p.facing.threshold) if cues else "unknown",
                "valid_px": m.valid_px, "holes": m.holes, "motion_m": float(mot), "sharpness": float(sharp),
                "occluded_px": int(np.count_nonzero(~vis)),
                "texture_box_px": (np.array(tex.box_px, np.int32) * k).astype(np.int32)}
        tm["total"] = (time.perf_counter() - t0) * 1e3
        return BuiltView(view=view, scan_pose=pose.ok, pose_why=pose.why, mask=m, mesh=mesh, tex=tex, visible=vis,
                     cues=cues, timings_ms=tm)


def _clean_body(b: dict) -> dict:
    keys = ("tracking_id", "body_number", "position_m", "orientation_xyzw", "tracking_state", "has_orientation")
    return {k: b[k] for k in keys}


def choose_body(bodies: list[dict] | None, body_number: int, sticky_id: int | None) -> dict | None:
    """The body to follow: the configured body number; else the one tracked before (same
    tracking_id); else the one with most tracked joints (ties: nearest to the camera)."""
    if not bodies:
        return None
    if body_number >= 0:
        for b in bodies:
            if int(b["body_number"]) == body_number:
                return b
        return None
    if sticky_id is not None:
        for b in bodies:
            if int(b["tracking_id"]) == sticky_id:
                return b

    def key(b):
        st = np.asarray(b["tracking_state"])
        p = np.asarray(b["position_m"], np.float64)
        z = float(np.nanmedian(p[:, 2])) if np.isfinite(p).any() else 1e9
        return (-int(np.count_nonzero(st == 2)), z)

    return sorted(bodies, key=key)[0]


@dataclass
class FrameResult:
    scan_view: dict | None = None  # scan_view.json field map
    capture: dict | None = None  # scan_capture.json field map, when a (new) capture is ready
    reject: str | None = None
    built: BuiltView | None = None
    stance: Stance | None = None


class Segmenter:
    """Frame-to-frame state. ``on_reject(reason, detail)`` is called for every frame without a
    view (main.py counts them in bus.drops under ``scan.view``); ``rejected`` counts them too."""

    def __init__(self, p: Params = Params(), calib: Calibration | None = None, on_reject=None):
        self.p = p
        self.on_reject = on_reject or (lambda reason, detail: None)
        self.rejected: Counter = Counter()
        self.builder: ViewBuilder | None = None
        self.calib = None
        if calib is not None:
            self.set_calibration(calib)
        self.selector = Selector(p.selector, p.facing.threshold)
        self.sticky_id: int | None = None
        self.prev_joints: np.ndarray | None = None
        self.prev_seq: int | None = None
        self.last_view: dict | None = None
        self.last_source = None  # (FrameSet, body) to rebuild last_view at full colour size
        self.full_builder: ViewBuilder | None = None
        self.front: dict | None = None  # chosen views (front as is, back mirrored)
        self.back: dict | None = None
        self.front_mode = self.back_mode = "auto"
        self.unknown: list[Stance] = []
        self.front_stance: Stance | None = None
        self.back_stance: Stance | None = None
        self.capture_id = 0
        self.captured = False  # an auto capture was published: auto selection paused until reset
        self.views = 0
        self.frames = 0
        self.build_ms: list[float] = []

    def set_calibration(self, calib: Calibration) -> None:
        self.calib = calib
        self.builder = ViewBuilder(calib, self.p)
        self.full_builder = None

    def _reject(self, reason: str, detail: str = "", broken: FrameResult | None = None) -> FrameResult:
        """Count a frame without a view; ``broken`` carries a stance (and capture) it ended."""
        self.rejected[reason] += 1
        self.on_reject(reason, detail)
        out = broken or FrameResult()
        out.reject = reason
        return out

    def process(self, fs: FrameSet) -> FrameResult:
        self.frames += 1
        if self.builder is None:
            return self._reject("no_calibration", f"seq {fs.seq}")
        if fs.depth_mm is None:
            return self._reject("depth_missing", f"seq {fs.seq}")
        if not np.any(fs.depth_mm):
            return self._reject("depth_empty", f"seq {fs.seq}")
        body = choose_body(fs.bodies, self.p.body_number, self.sticky_id)
        if body is None:
            self.prev_joints = None
            return self._reject("no_body", f"seq {fs.seq}: {len(fs.bodies or [])} bodies", self._break_stance())
        if not _finite_joints(body):
            return self._reject("nan_joints", f"seq {fs.seq}", self._break_stance())
        if self.sticky_id is not None and int(body["tracking_id"]) != self.sticky_id:
            self.prev_joints = None
            self.selector.reset()
        self.sticky_id = int(body["tracking_id"])
        # JPEG colour decoded at reduced size: keep what a full-size rebuild of this view needs
        source = None
        if fs.color_jpeg is not None and fs.color_bgr is None and self.p.color_reduce > 1:
            source = (FrameSet(seq=fs.seq, stamp_ns=fs.stamp_ns, depth_mm=fs.depth_mm, body_index=fs.body_index,
                               color_jpeg=fs.color_jpeg, frame_id=fs.frame_id), body)
        try:
            b = self.builder.build(fs, body, self.prev_joints)
        except Reject as e:
            return self._reject(e.reason, f"seq {fs.seq}: {e.detail}", self._break_stance())
        self.prev_joints = np.asarray(body["position_m"], np.float64)
        self.build_ms.append(b.timings_ms["total"])
        del self.build_ms[:-300]
        self.views += 1
        self.last_view = b.view
        self.last_source = source
        out = FrameResult(scan_view={"view": b.view, "scan_pose": bool(b.scan_pose)}, built=b)
        st = self.selector.update(fs.stamp_ns / 1e9, self.prev_joints, b.scan_pose,
                                  b.cues.score if b.cues else 0.0,
                                  Candidate(t_s=fs.stamp_ns / 1e9, seq=fs.seq, valid_px=b.view["valid_px"],
                                            sharpness=b.view["sharpness"], holes=b.view["holes"],
                                            motion_m=b.view["motion_m"], view=b.view, source=source))
        if st is not None:
            out.stance = st
            out.capture = self._on_stance(st)
        return out

    def _break_stance(self) -> FrameResult:
        """The person left the pose or view (a frame without a usable body): end the open stance.
        Returns an FrameResult holding that stance and the capture it completed, if any."""
        st = self.selector.update(0.0, np.zeros((25, 3)), False, 0.0, None) if self.selector.open else None
        self.selector.window.clear()
        out = FrameResult(stance=st)
        if st is not None:
            out.capture = self._on_stance(st)
        return out

    def finish(self) -> FrameResult:
        """End of input: close an open stance (may complete a capture)."""
        st = self.selector.flush()
        out = FrameResult(stance=st)
        if st is not None:
            out.capture = self._on_stance(st)
        return out

    # --- choosing the capture -------------------------------------------------------------
    def _on_stance(self, st: Stance) -> dict | None:
        if not self.p.auto_capture or self.captured:
            return None
        if st.facing == "towards":
            if self.front_mode == "auto":
                self.front_stance = st
                self.front = _as_front(self._full_resolution(st.best.view, st.best.source))
        elif st.facing == "away":
            if self.back_mode == "auto":
                self.back_stance = st
                self.back = _as_back(self._full_resolution(st.best.view, st.best.source))
        else:
            self.unknown = (self.unknown + [st])[-2:]
        if (self.front is None) != (self.back is None) and self.unknown:
            f, bk = pair_stances(self.front_stance if self.front is not None else None,
                                 self.back_stance if self.back is not None else None, self.unknown)
            if self.front is None and f is not None:
                self.front_stance, self.front = f, _as_front(self._full_resolution(f.best.view, f.best.source))
            if self.back is None and bk is not None:
                self.back_stance, self.back = bk, _as_back(self._full_resolution(bk.best.view, bk.best.source))
        if self.front is not None and self.back is not None:
            self.captured = True
            return self._capture()
        return None

    def _full_resolution(self, view: dict, source) -> dict:
        """``view`` with its mesh rebuilt from full-size colour when the live view was made from a
        reduced JPEG decode (``source`` = (FrameSet, body)); else ``view`` itself. The skeleton,
        facing and motion stay those of the live view."""
        if source is None or self.calib is None:
            return view
        if self.full_builder is None:
            self.full_builder = ViewBuilder(self.calib, dataclasses.replace(self.p, color_reduce=1, face_cascade=""))
        fs, body = source
        try:
            b = self.full_builder.build(dataclasses.replace(fs), body)
        except Reject:
            return view
        out = dict(view)
        for k in ("mesh", "sharpness", "occluded_px", "texture_box_px", "valid_px", "holes"):
            out[k] = b.view[k]
        return out

    def _capture(self) -> dict:
        self.capture_id += 1
        mode = "manual" if "manual" in (self.front_mode, self.back_mode) else "auto"
        return {"capture_id": self.capture_id, "mode": mode, "front": self.front, "back": self.back}

    def command(self, cmd: str) -> tuple[dict, dict | None]:
        """Manual override: ``front`` / ``back`` take the latest view, ``reset`` clears both and
        re-arms automatic selection, ``status`` reports. Returns (reply, capture or None)."""
        cap = None
        if cmd in ("front", "back"):
            if self.last_view is None:
                return {"ok": False, "error": "no view yet (is the sensor running and a body in view?)"}, None
            v = self._full_resolution(self.last_view, self.last_source)
            if cmd == "front":
                self.front, self.front_mode = _as_front(v), "manual"
            else:
                self.back, self.back_mode = _as_back(v), "manual"
            if self.front is not None and self.back is not None:
                self.captured = True
                cap = self._capture()
        elif cmd == "reset":
            self.front = self.back = None
            self.front_stance = self.back_stance = None
            self.front_mode = self.back_mode = "auto"
            self.unknown = []
            self.captured = False
            self.selector.reset()
        elif cmd != "status":
            return {"ok": False, "error": f"unknown command {cmd!r}: expected front, back, reset or status"}, None
        return {"ok": True, "command": cmd, **self.summary(), "published": cap is not None}, cap

    def summary(self) -> dict:
        def brief(v):
            return None if v is None else {"seq": v["seq"], "facing": v["facing"], "valid_px": v["valid_px"]}
        ms = np.array(self.build_ms) if self.build_ms else np.zeros(1)
        return {"capture_id": self.capture_id, "front": brief(self.front), "back": brief(self.back),
                "front_mode": self.front_mode, "back_mode": self.back_mode, "auto_paused": self.captured,
                "frames": self.frames, "views": self.views, "rejected": dict(self.rejected),
                "stances": [{"facing": s.facing, "score": round(s.score, 3), "t0_s": round(s.t0_s, 3),
                             "t1_s": round(s.t1_s, 3), "seq": s.best.seq} for s in self.selector.stances[-6:]],
                "build_ms_median": round(float(np.median(ms)), 2), "build_ms_p95": round(float(np.percentile(ms, 95)), 2)}


def _as_front(v: dict) -> dict:
    out = dict(v)
    out["facing"] = "towards"
    return out


def _as_back(v: dict) -> dict:
    out = dict(v)
    out["facing"] = "away"
    out["body"] = mirror_body(v["body"])
    return out
