"""``bodycast bench segmenter``: mask + mesh + texture + quality time per frame (target <= 33 ms).

Renders runs of consecutive frames of the synthetic session (sensor imperfections on: one run in
the front stance, one in the back stance, as the live stream has them) once, then runs the
segmenter's per-frame work on them repeatedly: ``build`` = ViewBuilder.build (mask cleaning,
mesh, normals, colour lookup with the occlusion z-buffer, texture crop + JPEG, sharpness,
scan-pose test, facing cues), ``encode`` = the scan.view message encoding with validation (what
publishing adds). Wall-clock and process CPU time are both reported: on a machine shared with
other busy processes the wall time includes waiting for a core, the CPU time does not.
Prints one JSON object with --json.
"""
from __future__ import annotations

import os
import sys
import time

import numpy as np

from .lib.options import positive_int
from .lib.output import add_json_flag, emit


def add_arguments(p):
    p.add_argument("--frames", type=positive_int, default=6, help="consecutive frames per run (two runs: front and back stance)")
    p.add_argument("--repeat", type=positive_int, default=5, help="passes over the frames")
    p.add_argument("--session", default="quick", help="synthetic session name")
    p.add_argument("--color-jpeg", action="store_true", help="time decoding the colour from JPEG too (as a k4a source sends it)")
    p.add_argument("--color-reduce", type=positive_int, default=2, help="decode the JPEG colour at 1/N size (segmenter setting color_reduce, default 2)")
    p.add_argument("--save", metavar="DIR", help="also write view.ply, texture.jpg and preview.png of the first frame")
    add_json_flag(p)


def run(args) -> int:
    import cv2

    from bodycast import codec
    from services.segmenter.pairing import FrameSet
    from services.segmenter.pipeline import Params, ViewBuilder
    from services.sensor.synthetic import SyntheticSource

    src = SyntheticSource(session=args.session, imperfections=True, truth=False, seed=0)
    starts = [0.5 * (t0 + t1) for name, t0, t1, _ in src.phases if name in ("front", "back")][:2]
    print(f"bench segmenter: rendering {2 * args.frames} frames ...", file=sys.stderr)
    frames = [src.frame(int(round(t * src.fps)) + k) for t in starts for k in range(args.frames)]
    jpegs = [cv2.imencode(".jpg", f.color_bgr, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes() for f in frames] \
        if args.color_jpeg else None
    vb = ViewBuilder(src.calibration, Params(color_reduce=args.color_reduce))
    build, cpu, enc, stages, sizes = [], [], [], {}, []
    for r in range(args.repeat + 1):  # pass 0 warms up
        for i, f in enumerate(frames):
            t0, c0 = time.perf_counter(), time.process_time()
            fs = FrameSet(seq=f.seq, stamp_ns=f.stamp_ns, bodies=f.bodies, depth_mm=f.depth_mm,
                          body_index=f.body_index, color_bgr=None if jpegs else f.color_bgr,
                          color_jpeg=jpegs[i] if jpegs else None)
            b = vb.build(fs, f.bodies[0])
            t1, c1 = time.perf_counter(), time.process_time()
            parts = codec.encode(codec.make_header("scan_view", f.seq, f.stamp_ns, "kinect_camera"),
                                 {"view": b.view, "scan_pose": bool(b.scan_pose)})
            t2 = time.perf_counter()
            if r:
                build.append((t1 - t0) * 1e3)
                cpu.append((c1 - c0) * 1e3)
                enc.append((t2 - t1) * 1e3)
                for k, v in b.timings_ms.items():
                    stages.setdefault(k, []).append(v)
                sizes.append((len(b.mesh.vertices_m), len(b.mesh.faces), sum(len(memoryview(p).cast("B")) for p in parts)))
        print(f"  pass {r}/{args.repeat}", file=sys.stderr)
    if args.save:
        save_view(args.save, vb.build(FrameSet(seq=frames[0].seq, stamp_ns=frames[0].stamp_ns, bodies=frames[0].bodies,
                                               depth_mm=frames[0].depth_mm, body_index=frames[0].body_index,
                                               color_bgr=frames[0].color_bgr), frames[0].bodies[0]))
    s = np.array(sizes)
    out = {"bench": "segmenter", "frames": len(build), "build_ms_median": round(float(np.median(build)), 2),
           "build_ms_p95": round(float(np.percentile(build, 95)), 2),
           "build_cpu_ms_median": round(float(np.median(cpu)), 2),
           "encode_ms_median": round(float(np.median(enc)), 2),
           "total_ms_median": round(float(np.median(np.add(build, enc))), 2),
           "stages_ms_median": {k: round(float(np.median(v)), 2) for k, v in stages.items()},
           "vertices_median": int(np.median(s[:, 0])), "faces_median": int(np.median(s[:, 1])),
           "scan_view_bytes_median": int(np.median(s[:, 2])), "target_ms": 33.0, "color_jpeg": bool(args.color_jpeg),
           "color_reduce": args.color_reduce}
    out["meets_target"] = out["total_ms_median"] <= 33.0
    return emit(out, args.json)


def save_view(folder: str, b) -> None:
    """view.ply (vertex colours sampled from the texture), texture.jpg, preview.png."""
    import cv2
    import trimesh
    os.makedirs(folder, exist_ok=True)
    tex = cv2.imdecode(np.frombuffer(b.tex.jpeg, np.uint8), cv2.IMREAD_COLOR)
    h, w = tex.shape[:2]
    uv = b.view["mesh"]["uv"]
    col = tex[np.clip((uv[:, 1] * h).astype(int), 0, h - 1), np.clip((uv[:, 0] * w).astype(int), 0, w - 1)]
    rgba = np.concatenate([col[:, ::-1], np.full((len(col), 1), 255, np.uint8)], 1)
    trimesh.Trimesh(b.mesh.vertices_m, b.mesh.faces, vertex_normals=b.mesh.normals, vertex_colors=rgba,
                    process=False).export(os.path.join(folder, "view.ply"))
    with open(os.path.join(folder, "texture.jpg"), "wb") as f:
        f.write(b.tex.jpeg)
    H, W = b.mask.mask.shape
    img = np.zeros((H, W, 3), np.uint8)
    r, c = b.mesh.pix[:, 0], b.mesh.pix[:, 1]
    img[r, c] = col
    bnd = img.copy()
    on = b.mesh.boundary.astype(bool)
    bnd[r[on], c[on]] = (0, 0, 255)
    nrm = np.zeros_like(img)
    nrm[r, c] = ((0.5 - 0.5 * b.mesh.normals[:, ::-1]) * 255).astype(np.uint8)
    cv2.imwrite(os.path.join(folder, "preview.png"), np.hstack([img, bnd, nrm]))
    print(f"bench segmenter: wrote {folder}/view.ply, texture.jpg, preview.png", file=sys.stderr)
