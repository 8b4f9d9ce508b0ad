"""``bodycast bench fidelity``: the moving body a receiver shows, against the ground truth.

The whole pipeline, in one process with the services' own plain functions and the real codecs
(no sockets; nothing is re-implemented):

1. the synthetic sensor (:class:`services.sensor.synthetic.SyntheticSource`, ``truth=True``) plays
   the session (``default``: front, turn, back, turn, 21 s of motion) with the chosen person;
2. its frames at the middle of the front and back phases go through the segmenter and the
   operator's manual capture (:func:`benchmarks.rigger.capture_views`);
3. the rigger builds the body model (:func:`services.rigger.build.build_model`, ``--method``);
4. the streamer encodes it for ``net.scan`` (:func:`services.streamer.stream.net_scan_fields`) and
   every ``sensor.bodies`` message of the motion phase for ``net.skeleton``
   (:class:`services.streamer.stream.SkeletonStream`);
5. the receiver decodes both as the viewer does (``bodycast.scancodec.decode``,
   ``bodycast.skelcodec.Decoder``) and skins the model with the decoded skeleton
   (:class:`services.viewer.animate.Skinner`, ``--skinning dqs|lbs``; cages always rigid LBS);
6. the animated vertices are compared with the ``sensor.truth`` posed mesh of the same frame (the
   decoded stamp is checked against it).

Figures per frame: the symmetric surface distance (``samples`` area-weighted points on each
surface, each one's exact distance to the other surface, both directions pooled:
:func:`bodycast.surface_distance.symmetric_samples`) mean and p95 in mm, overall and per body part
(:data:`PARTS`: truth points by their vertex's main skin bone, carried up to the Kinect joint whose
segment it moves; model points by their vertex's main skin influence), and the silhouette IoU of
the two meshes rasterised by the sensor's own renderer (``render.person_depth``) from the depth
camera (its calibration) and from a side camera at 90 degrees (the same intrinsics, looking along
the sensor's +x axis at the body's centre from the sensor's distance). The bind-pose model (as
received) against the front frame's truth gives ``bind_pose``, split into the near half (surface
facing the sensor: the front view) and the far half (facing away: the back view).

``--frames N`` evaluates N frames spread evenly over the motion phase (all of them by default);
the skeleton stream then carries only those frames (a receiver on a lossy link). Timing targets
are not asserted here; the targets to report against (issue 12): mean <= 5 mm without
imperfections, <= 10 mm with them, silhouette IoU >= 0.97.

In-process use (``bodycast bench report``): :func:`measure` returns the JSON dict plus
``_worst`` (the worst frame's meshes, numpy, not JSON) for :func:`render_worst`; drop the keys that
start with ``_`` (:func:`public`) before writing JSON.
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from bodycast.errors import ReasonError
from bodycast.skeleton import INDEX, N_JOINTS, TOPO_ORDER

from .lib.options import input_file, positive_int
from .lib.output import add_json_flag, emit

PARTS = ("head", "torso", "arms", "hands", "legs", "feet")
_PART_JOINTS = {
    "head": ("Neck", "Head"), "torso": ("SpineBase", "SpineMid", "SpineShoulder"),
    "arms": ("ShoulderLeft", "ElbowLeft", "ShoulderRight", "ElbowRight"),
    "hands": ("WristLeft", "HandLeft", "HandTipLeft", "ThumbLeft", "WristRight", "HandRight", "HandTipRight", "ThumbRight"),
    "legs": ("HipLeft", "KneeLeft", "HipRight", "KneeRight"),
    "feet": ("AnkleLeft", "FootLeft", "AnkleRight", "FootRight"),
}
#: (25,) part index of each Kinect joint / skin influence (the bone that starts at the joint)
PART_OF_JOINT = np.zeros(N_JOINTS, np.int64)
for _p, _js in _PART_JOINTS.items():
    for _j in _js:
        PART_OF_JOINT[INDEX[_j]] = PARTS.index(_p)

#: histogram bins of the pooled distances (for the p95 over all frames): 0.02 mm up to 0.5 m
_BINS_MM = np.arange(0.0, 500.0 + 0.02, 0.02)


class FidelityError(ReasonError):
    """The pipeline could not produce a body to compare (``reason``: capture_failed, no_motion, stream_failed)."""


def public(result: dict) -> dict:
    """``result`` without the in-process keys (those starting with ``_``): what the JSON holds."""
    return {k: v for k, v in result.items() if not k.startswith("_")}


# -- body parts ------------------------------------------------------------------------------------
def truth_vertex_parts(person, rig) -> np.ndarray:
    """(N,) int64 part (index into PARTS) of each vertex of the synthetic person: its main skin
    bone, carried up the bone tree to the first bone that carries a Kinect joint (``rig.joint_bone``);
    that joint's part. Vertices whose bones reach the root without one count as torso."""
    carried: dict[int, int] = {}
    for j in TOPO_ORDER:  # a bone carrying several joints belongs to the one nearest the root
        carried.setdefault(int(rig.joint_bone[j]), int(j))
    parents = np.asarray(rig.parents)
    bone_part = np.full(len(parents), PARTS.index("torso"), np.int64)
    for b in range(len(parents)):
        a = b
        while a >= 0 and a not in carried:
            a = int(parents[a])
        if a >= 0:
            bone_part[b] = PART_OF_JOINT[carried[a]]
    main = np.asarray(person.skin_joints)[np.arange(len(person.skin_joints)), np.argmax(person.skin_weights, 1)]
    return bone_part[main]


def model_vertex_parts(model) -> np.ndarray:
    """(N,) int64 part of each model vertex: its main skin influence's part."""
    sj, sw = np.asarray(model.skin_joints, np.int64), np.asarray(model.skin_weights)
    return PART_OF_JOINT[sj[np.arange(len(sj)), np.argmax(sw, 1)]]


def _sample_parts(vertex_parts: np.ndarray, faces: np.ndarray, face: np.ndarray, bary: np.ndarray) -> np.ndarray:
    """Part of each surface sample: that of its face's corner with the largest barycentric weight."""
    return vertex_parts[np.asarray(faces)[face, np.argmax(bary, 1)]]


# -- silhouettes -----------------------------------------------------------------------------------
def side_camera(centre: np.ndarray, distance_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(R (3, 3), eye (3,)) of a camera looking along the sensor's +x axis at ``centre`` (sensor
    camera space, metres) from ``distance_m``: ``p_side = R @ (p - eye)``. A proper rotation (the
    sensor turned 90 degrees about its y axis), so triangle winding keeps its meaning."""
    R = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    return R, np.asarray(centre, np.float64) - distance_m * np.array([1.0, 0.0, 0.0])


def masks(V: np.ndarray, F: np.ndarray, intr, side: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """((H, W) bool sensor-view silhouette, (H, W) bool side-view silhouette) of a mesh in the
    sensor's camera space, rasterised by the synthetic sensor's renderer."""
    from services.sensor.synthetic.render import person_depth

    return tuple(np.isfinite(person_depth(_in(V, view, *side), F, intr)) for view in ("sensor", "side"))


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean masks (1.0 when both are empty)."""
    u = np.count_nonzero(a | b)
    return 1.0 if u == 0 else float(np.count_nonzero(a & b) / u)


# -- one comparison --------------------------------------------------------------------------------
def compare(V, F, model_parts, gt_V, gt_F, truth_parts, intr, side, samples: int, rng) -> dict:
    """Posed model (V, F) against the truth (gt_V, gt_F), sensor camera space, metres -> figures
    of one instant: ``mean_mm``, ``p95_mm``, ``silhouette_iou``, ``side_silhouette_iou``, and
    (arrays, not JSON) ``_d_mm`` pooled distances, ``_parts`` their parts, ``_near`` whether each
    sample's surface faces the sensor."""
    from bodycast.surface_distance import symmetric_samples

    s = symmetric_samples(V, F, gt_V, gt_F, samples, rng)
    d_mm = 1000.0 * s.distances_m.astype(np.float64)
    parts = np.concatenate([_sample_parts(model_parts, F, s.model_face, s.model_bary),
                            _sample_parts(truth_parts, gt_F, s.truth_face, s.truth_bary)])
    near = np.concatenate([np.einsum("ij,ij->i", s.model_normals, s.model_points) < 0,
                           np.einsum("ij,ij->i", s.truth_normals, s.truth_points) < 0])
    ms, ss = masks(V, F, intr, side)
    gs, gss = masks(gt_V, gt_F, intr, side)
    return {"mean_mm": round(float(d_mm.mean()), 3), "p95_mm": round(float(np.percentile(d_mm, 95)), 3),
            "silhouette_iou": round(iou(ms, gs), 5), "side_silhouette_iou": round(iou(ss, gss), 5),
            "_d_mm": d_mm, "_parts": parts, "_near": near}


def _p95_of_hist(h: np.ndarray) -> float | None:
    n = h.sum()
    if n == 0:
        return None
    k = int(np.searchsorted(np.cumsum(h), 0.95 * n))
    return round(float(_BINS_MM[min(k + 1, len(_BINS_MM) - 1)]), 3)


# -- the measurement -------------------------------------------------------------------------------
def measure(person=None, joint_map=None, imperfections: bool = True, method: str = "skin", skinning: str = "dqs",
            session: str = "default", frames: int | None = None, progress=None, gait: str = "procedural",
            seed: int = 0, samples: int = 10000) -> dict:
    """Run the pipeline once and compare every evaluated frame (see the module docstring).

    person: None (MakeHuman) or a skinned glTF path; joint_map: its JSON path or dict (CesiumMan's
    is found by name). frames: how many motion-phase frames to evaluate, spread evenly (None: all).
    progress: None or ``progress(done, total, what)``, called as the work advances.
    Raises ValueError / FileNotFoundError (bad person, joint map, session), CaptureError (a
    person the rigger cannot model) or FidelityError (the segmenter gave no capture); all are
    one-line errors (exit 2) at the CLI. Returns the result dict (JSON-serialisable but for the
    ``_worst`` key: see :func:`public`, :func:`render_worst`)."""
    from services.rigger.build import Params, build_model
    from services.sensor.publish import frame_messages
    from services.sensor.synthetic import SyntheticSource
    from services.streamer.stream import SkeletonStream, net_scan_fields
    from services.viewer.animate import Skinner

    from bodycast import scancodec, skelcodec

    from .rigger import capture_views

    if method not in ("skin", "cages", "template"):
        raise ValueError(f"method {method!r}: skin, cages or template")
    if skinning not in ("dqs", "lbs"):
        raise ValueError(f"skinning {skinning!r}: dqs or lbs")
    note = progress or (lambda done, total, what: None)
    t_all = time.perf_counter()
    src = SyntheticSource(session=session, imperfections=bool(imperfections), truth=True, seed=seed, person=person,
                          joint_map=joint_map, gait=gait)
    motion = [(a, b) for n, a, b, _ in src.phases if n == "motion"]
    if not motion:
        raise FidelityError("no_motion", f"session {session!r} has no motion phase (the default session has)")
    ks = np.arange(int(np.ceil(motion[0][0] * src.fps - 1e-9)), min(int(round(motion[0][1] * src.fps)), src.n_frames))
    if frames is not None and frames < len(ks):
        ks = ks[np.unique(np.round(np.linspace(0, len(ks) - 1, int(frames))).astype(int))]
    total = len(ks) + 3
    note(0, total, "capture")
    try:
        cap, front = capture_views(src)
    except RuntimeError as e:  # the segmenter rejected a frame or gave no capture
        raise FidelityError("capture_failed", f"{getattr(src.person, 'name', 'person')}: {e}") from None
    note(1, total, "rig")
    t = time.perf_counter()
    model, rep = build_model(cap, Params(method=method))  # CaptureError: a person the rigger cannot model
    build_s = time.perf_counter() - t
    note(2, total, "stream")
    body_fields = model.to_msg()
    net = net_scan_fields(body_fields, raw_bytes=0)
    received = scancodec.decode(net["codec"], bytes(net["payload"]), int(net["scan_id"]))
    skinner = Skinner(received, skinning)
    stream, decoder = SkeletonStream(), skelcodec.Decoder()
    intr = src.calibration.depth
    gt_F = np.asarray(src.faces, np.int64)
    truth_parts = truth_vertex_parts(src.person, src.rig)
    model_parts = model_vertex_parts(received)
    RV, RF = np.asarray(received.vertices_m, np.float64), np.asarray(received.faces, np.int64)
    front_truth = np.asarray(front.truth["vertices_m"], np.float64)
    side = side_camera(front_truth.mean(0), src.distance_m)
    rng = np.random.default_rng(seed)
    b = compare(RV, RF, model_parts, front_truth, gt_F, truth_parts, intr, side, samples, rng)
    bind = {"mean_mm": b["mean_mm"], "p95_mm": b["p95_mm"],
            "near_mean_mm": round(float(b["_d_mm"][b["_near"]].mean()), 3),
            "far_mean_mm": round(float(b["_d_mm"][~b["_near"]].mean()), 3),
            # the two directions apart (the first half of the pooled samples lie on the model)
            "model_to_truth_mean_mm": round(float(b["_d_mm"][:samples].mean()), 3),
            "truth_to_model_mean_mm": round(float(b["_d_mm"][samples:].mean()), 3),
            "silhouette_iou": b["silhouette_iou"], "side_silhouette_iou": b["side_silhouette_iou"]}
    note(3, total, "frames")
    src.color = False  # the motion frames need no colour image (the skeleton's noise does not depend on it)
    hist = np.zeros(len(_BINS_MM) - 1, np.int64)
    part_hist = np.zeros((len(PARTS), len(_BINS_MM) - 1), np.int64)
    part_sum, part_n = np.zeros(len(PARTS)), np.zeros(len(PARTS), np.int64)
    per_frame, worst, skeleton_bytes = [], None, 0
    for i, k in enumerate(ks):
        fr = src.frame(int(k))
        msgs = {topic: fields for topic, fields, _ in frame_messages(fr)}
        payloads = stream.payloads(msgs["sensor.bodies"], fr.stamp_ns)
        skeleton_bytes += sum(map(len, payloads))
        d = None
        for p in payloads:
            d = decoder.decode(p) or d
        if d is None or d.get("gone"):
            raise FidelityError("stream_failed", f"frame {int(k)}: the skeleton stream gave no pose")
        if abs(int(d["stamp_ns"]) - fr.stamp_ns) > 1000:  # the codec sends microseconds
            raise FidelityError("stream_failed", f"frame {int(k)}: decoded stamp {d['stamp_ns']} is not the truth's {fr.stamp_ns}")
        V, _ = skinner.pose(d["position_m"], d["orientation_xyzw"], bool(d["has_orientation"]))
        gt_V = np.asarray(msgs["sensor.truth"]["vertices_m"], np.float64)
        c = compare(V, RF, model_parts, gt_V, gt_F, truth_parts, intr, side, samples, rng)
        hist += np.histogram(c["_d_mm"], _BINS_MM)[0]
        for p in range(len(PARTS)):
            sel = c["_d_mm"][c["_parts"] == p]
            part_hist[p] += np.histogram(sel, _BINS_MM)[0]
            part_sum[p] += sel.sum()
            part_n[p] += len(sel)
        row = {"frame": int(k), "stamp_ns": int(fr.stamp_ns), "t_s": round(int(k) / src.fps, 4),
               "mean_mm": c["mean_mm"], "p95_mm": c["p95_mm"], "silhouette_iou": c["silhouette_iou"],
               "side_silhouette_iou": c["side_silhouette_iou"]}
        per_frame.append(row)
        if worst is None or row["mean_mm"] > worst[0]["mean_mm"]:
            worst = (row, {"model_vertices": np.asarray(V, np.float32), "model_faces": RF.astype(np.int32),
                           "truth_vertices": gt_V.astype(np.float32), "truth_faces": gt_F.astype(np.int32)})
        note(4 + i, total, "frames")
    means = np.array([r["mean_mm"] for r in per_frame])
    ious = np.array([r["silhouette_iou"] for r in per_frame])
    side_ious = np.array([r["side_silhouette_iou"] for r in per_frame])
    per_part = {}
    for p, name in enumerate(PARTS):
        per_part[name] = {"mean_mm": round(float(part_sum[p] / part_n[p]), 3) if part_n[p] else None,
                          "p95_mm": _p95_of_hist(part_hist[p]), "samples": int(part_n[p])}
    per = src.person
    return {
        "bench": "fidelity", "person": getattr(per, "name", "person"), "person_height_m": round(float(per.height_m), 4),
        "person_file": None if person is None else str(person),
        "method": method, "skinning": skinning, "skinning_used": skinner.method,
        "imperfections": bool(imperfections), "session": session, "seed": int(seed), "samples_per_surface": int(samples),
        "frames": len(per_frame), "motion_frames": int(round((motion[0][1] - motion[0][0]) * src.fps)),
        "mean_surface_error_mm": round(float(means.mean()), 3), "p95_surface_error_mm": _p95_of_hist(hist),
        "max_frame_mean_mm": round(float(means.max()), 3),
        "silhouette_iou": round(float(ious.mean()), 5), "silhouette_iou_min": round(float(ious.min()), 5),
        "side_silhouette_iou": round(float(side_ious.mean()), 5), "side_silhouette_iou_min": round(float(side_ious.min()), 5),
        "per_part": per_part, "bind_pose": bind,
        "worst_frame": worst[0],
        "rigger": {"build_s": round(build_s, 3), "vertices": rep.vertices, "faces": rep.faces,
                   "joint_rmse_m": round(rep.joint_rmse_m, 6), "silhouette_shift_m": round(rep.silhouette_shift_m, 6),
                   "icp_pairs": rep.icp_pairs,
                   "icp_rmse_m": None if not np.isfinite(rep.icp_rmse_m) else round(rep.icp_rmse_m, 6)},
        "net_scan_bytes": len(net["payload"]), "skeleton_bytes_mean": round(skeleton_bytes / len(per_frame), 2),
        "elapsed_s": round(time.perf_counter() - t_all, 2),
        "per_frame": per_frame,
        "_worst": dict(worst[1], side=side, intr=intr),
    }


# -- the worst frame as a picture ------------------------------------------------------------------
def render_worst(result: dict, path) -> str:
    """Write a PNG of the worst frame of a :func:`measure` result: truth and received body
    overlaid (truth only blue, received only orange, both grey, shaded by the truth's depth) from
    the sensor's view and the side view. Returns the path. ValueError for a result without the
    in-process ``_worst`` meshes (one read back from JSON)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    from services.sensor.synthetic.render import person_depth

    w = result.get("_worst")
    if not w:
        raise ValueError("render_worst needs the result of benchmarks.fidelity.measure in this process (its _worst meshes)")
    intr, (R, eye) = w["intr"], w["side"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 5.6), dpi=110)
    for ax, view in zip(axes, ("sensor", "side")):
        zt = person_depth(_in(w["truth_vertices"], view, R, eye), w["truth_faces"], intr)
        zm = person_depth(_in(w["model_vertices"], view, R, eye), w["model_faces"], intr)
        t, m = np.isfinite(zt), np.isfinite(zm)
        z = np.where(t, zt, np.where(m, zm, np.nan))
        lo, hi = np.nanmin(z) if np.isfinite(z).any() else 0, np.nanmax(z) if np.isfinite(z).any() else 1
        shade = 1.0 - 0.5 * np.nan_to_num((z - lo) / max(hi - lo, 1e-6))
        img = np.ones(t.shape + (3,))
        img[t & m] = (0.75 * shade[t & m])[:, None] * [1, 1, 1]
        img[t & ~m] = [0.15, 0.35, 0.9]
        img[m & ~t] = [1.0, 0.55, 0.1]
        ys, xs = np.nonzero(t | m)
        ax.imshow(img)
        if len(xs):
            pad = 12
            ax.set_xlim(max(xs.min() - pad, 0), min(xs.max() + pad, img.shape[1] - 1))
            ax.set_ylim(min(ys.max() + pad, img.shape[0] - 1), max(ys.min() - pad, 0))
        key = "silhouette_iou" if view == "sensor" else "side_silhouette_iou"
        ax.set_title(f"{view} view: IoU {result['worst_frame'][key]:.3f}")
        ax.axis("off")
    wf = result["worst_frame"]
    fig.suptitle(f"{result['person']} ({result['method']}, {result['skinning_used']}, imperfections "
                 f"{'on' if result['imperfections'] else 'off'}): worst frame t = {wf['t_s']:.2f} s, "
                 f"{wf['mean_mm']:.1f} mm mean, {wf['p95_mm']:.1f} mm p95")
    fig.legend(handles=[Patch(color=(0.15, 0.35, 0.9), label="truth only"), Patch(color=(1.0, 0.55, 0.1), label="received only"),
                        Patch(color=(0.6, 0.6, 0.6), label="both")], loc="lower center", ncol=3)
    fig.tight_layout(rect=(0, 0.06, 1, 0.95))
    fig.savefig(str(path))
    plt.close(fig)
    return str(path)


def _in(V, view: str, R, eye) -> np.ndarray:
    """Vertices (sensor camera space) in the view's camera space, float32."""
    V = np.asarray(V, np.float64)
    return (V if view == "sensor" else (V - eye) @ R.T).astype(np.float32)


# -- CLI -------------------------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser):
    add_json_flag(p)
    p.add_argument("--person", type=input_file, default=None, help="skinned glTF person (.glb/.gltf); default MakeHuman")
    p.add_argument("--joint-map", type=input_file, default=None,
                   help="the person's joint map JSON (Kinect joint -> node name; CesiumMan's is found by name)")
    p.add_argument("--imperfections", choices=("on", "off"), default="on", help="sensor noise, flying pixels, joint jitter")
    p.add_argument("--method", choices=("skin", "cages", "template"), default="skin", help="the rigger's skinning method")
    p.add_argument("--skinning", choices=("dqs", "lbs"), default="dqs", help="the receiver's skinning")
    p.add_argument("--session", default="default", help="synthetic session with a motion phase")
    p.add_argument("--gait", default="procedural", help="procedural, or a BVH walk (e.g. CMU 131_01.bvh)")
    p.add_argument("--frames", type=positive_int, default=None, help="motion-phase frames to evaluate (spread evenly; default all)")
    p.add_argument("--samples", type=positive_int, default=10000, help="area-weighted samples per surface per frame")
    p.add_argument("--seed", type=int, default=0, help="the sensor's noise seed")
    p.add_argument("--render-worst", default=None, metavar="PNG", help="also write the worst frame as a picture")


def run(args) -> int:
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn("bench fidelity: {task.description}"), BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), console=Console(stderr=True), transient=True,
                  disable=not sys.stderr.isatty()) as bar:  # a bar on a terminal; nothing in logs and pipes
        task = bar.add_task("starting", total=None)

        def progress(done, total, what):
            bar.update(task, completed=done, total=total, description=what)

        result = measure(person=args.person, joint_map=args.joint_map, imperfections=args.imperfections == "on",
                         method=args.method, skinning=args.skinning, session=args.session, frames=args.frames,
                         progress=progress, gait=args.gait, seed=args.seed, samples=args.samples)
    if args.render_worst:
        print(f"bench fidelity: worst frame -> {render_worst(result, args.render_worst)}", file=sys.stderr)
    out = public(result)
    if not args.json:
        out = {k: v for k, v in out.items() if k != "per_frame"}  # the series is for --json (bench report plots it)
    return emit(out, args.json)
