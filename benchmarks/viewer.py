"""``bodycast bench viewer``: skinning ms per frame (LBS, DQS, bone frames) and offscreen render
fps at 1280x720 for the default person (the MakeHuman body, 13,380 vertices; also subdivided to
~53,500 vertices, the size of a Poisson-depth-9 scan), animated with the real Kinect v2 recording.

Render fps counts what a video frame costs: skin + render + read the image back (llvmpipe
renders asynchronously, so a render without the read-back is not a frame). With a still camera
the room is drawn once and copied under each frame (``services.viewer.room_cache``);
``*_room_each_frame`` is the 13k person with the room drawn every frame (a moving camera, and
every frame before the cache). Besides wall-clock medians the output has CPU-time medians
(``*_cpu_ms``): the cost on an idle core, which is what to compare when other processes share
the machine (``load_avg_1m`` says how busy it was).
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from bodycast import demo_person

from .lib.options import kinectron_recording, positive_int
from .lib.output import add_json_flag, emit


def add_arguments(p):
    add_json_flag(p)
    p.add_argument("--frames", type=positive_int, default=60, help="frames per measurement")
    p.add_argument("--size", default="1280x720", help="render size WxH")
    p.add_argument("--no-render", action="store_true", help="skinning only")
    p.add_argument("--subdivided", action=argparse.BooleanOptionalAction, default=True,
                   help="also measure the ~53k-vertex model")


def _recording(model):
    """(frames, 25, 3) joint positions moved onto the model's root, (frames, 25, 4) xyzw
    orientations: the kinectron recording, read straight from its JSON (float64)."""
    with open(kinectron_recording()) as f:
        d = json.load(f)
    P = np.array([[[j["cameraX"], j["cameraY"], j["cameraZ"]] for j in f["joints"]] for f in d])
    Q = np.array([[[j["orientationX"], j["orientationY"], j["orientationZ"], j["orientationW"]] for j in f["joints"]]
                  for f in d])
    return P - P[0, 0] + model.joints_m[0], Q


def _median_ms(fn, n, cpu_clock=time.thread_time):
    """(wall median, wall p95, CPU-time median) in ms. The CPU time is what a frame costs on an
    idle core: on a shared machine (other processes on the cores) the wall figures inflate."""
    ts, cs = [], []
    for k in range(n):
        c = cpu_clock()
        t = time.perf_counter()
        fn(k)
        ts.append(time.perf_counter() - t)
        cs.append(cpu_clock() - c)
    return float(np.median(ts) * 1e3), float(np.percentile(ts, 95) * 1e3), float(np.median(cs) * 1e3)


def run(args) -> int:
    from services.viewer.animate import Skinner, single_thread_blas
    from services.viewer.settings import parse_size

    size = None if args.no_render else parse_size(args.size)  # a bad --size fails before any work
    single_thread_blas()  # as the viewer does
    out = {"person": "makehuman (bodycast.demo_person)", "frames": args.frames}
    models = [("13k", demo_person.body_model())]
    if args.subdivided:
        models.append(("53k", demo_person.body_model(subdivisions=1)))
    P, Q = _recording(models[0][1])
    n = args.frames
    for tag, m in models:
        sk = Skinner(m)
        Ms = [sk.matrices(P[k % len(P)], Q[k % len(P)], True) for k in range(n)]
        out[f"vertices_{tag}"] = int(len(m.vertices_m))
        for method in ("lbs", "dqs"):
            sk.skin(Ms[0], method)  # warm
            med, p95, cpu = _median_ms(lambda k: sk.skin(Ms[k], method), n)
            out[f"skin_{method}_ms_{tag}"] = round(med, 3)
            out[f"skin_{method}_p95_ms_{tag}"] = round(p95, 3)
            out[f"skin_{method}_cpu_ms_{tag}"] = round(cpu, 3)
        print(f"bench viewer: {tag} skinning done", file=sys.stderr)
    sk = Skinner(models[0][1])
    med, _, cpu = _median_ms(lambda k: sk.matrices(P[k % len(P)], Q[k % len(P)], True), n)
    out["bone_frames_ms"] = round(med, 3)
    out["bone_frames_cpu_ms"] = round(cpu, 3)
    if not args.no_render:
        from services.viewer.render import Renderer
        from services.viewer.room import Navigator, Room
        w, h = size
        out["render_size"] = f"{w}x{h}"
        runs = [(tag, m, True) for tag, m in models] + [(f"{models[0][0]}_room_each_frame", models[0][1], False)]
        for tag, m, cache_room in runs:
            sk = Skinner(m)
            room = Room.around(m.vertices_m)
            r = Renderer((w, h), off_screen=True, room=room, cache_room=cache_room)
            v, nrm = sk.pose(m.joints_m)
            a = r.set_person(m, v, nrm)
            r.set_camera(*Navigator(room, target=m.joints_m[0]).camera())
            r.set_texts("", ["render 00 fps (dqs)", "skeleton latency 1.0 ms", "skeleton 12.0 kbit/s",
                             "frames lost 0", f"scan 1: {len(m.vertices_m)} vertices"])

            def frame(k):
                pts, nn = a.buffers()
                sk.skin(sk.matrices(P[k % len(P)], Q[k % len(P)], True), out=pts, out_normals=nn)
                a.modified()
                r.render()
                r.image()

            for k in range(3):
                frame(k)
            med, p95, cpu = _median_ms(frame, n, time.process_time)
            out[f"render_fps_{tag}"] = round(1000.0 / med, 1)
            out[f"frame_p95_ms_{tag}"] = round(p95, 1)
            out[f"frame_cpu_ms_{tag}"] = round(cpu, 1)  # all threads (llvmpipe renders on several)
            r.close()
            print(f"bench viewer: {tag} render done", file=sys.stderr)
    return emit(out, args.json)
