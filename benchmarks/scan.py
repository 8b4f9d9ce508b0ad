"""``bodycast bench scan [--runs N] [--imperfections] [--json]``: the body scan from capture to the
first animated pose at a receiver, every stage a real process on loopback.

The capture is the rigger benchmark's (:func:`benchmarks.rigger.synthetic_capture`: the synthetic
sensor's ``quick`` session through the segmenter's view builder). ``bodycast rigger`` and
``bodycast streamer`` run as processes on a private ``BODYCAST_PORT_OFFSET``; this process stands
in for the segmenter (publishes the capture on ``scan.capture``, latched), for the sensor
(publishes the capture's front skeleton on ``sensor.bodies`` at 30 Hz, wall-clock stamped) and
for a receiver (subscribes ``net.scan`` and ``net.skeleton`` as the viewer does, decodes the scan
with :mod:`bodycast.scancodec`, makes its :class:`services.viewer.animate.Skinner`, and skins the
first skeleton frame decoded after it). It also taps ``scan.body`` to time the rigger. Each of
``--runs`` runs publishes the capture again (the rigger builds a new model, new ``scan_id``).

Fields (times are medians over the runs; ``runs`` holds each):

* ``scan_bytes``: the ``net.scan`` message as it crossed the receiver's socket (topic, transport,
  msgpack body: the whole message); ``scan_payload_bytes`` the scancodec payload inside it,
  ``scan_body_bytes`` the uncompressed ``scan.body`` message the rigger sent.
* ``process_s``: capture published -> ``scan.body`` sent by the rigger (transport stamp): the
  rigger's build from a front+back capture, plus the capture's hop into it.
* ``transmit_loopback_s``: ``scan.body`` sent -> ``net.scan`` decoded at the receiver (the
  streamer's decode and scancodec encode, the hop, the receiver's decode and skinner set-up).
* ``to_first_pose_s``: capture published -> first pose skinned at the receiver.
* ``vertices``, ``triangles``, ``closed`` of the model as the receiver decoded it; closed =
  watertight: no open edge once coincident vertices are welded (:func:`open_edges`).
* ``corrupt_skeleton_frames``: {reason: count} of ``net.skeleton`` payloads the receiver's decoder
  refused (counted and skipped, as a receiver must; empty on a sound codec).
* ``scan_at_6_38_mbit_s``: COMPUTED, not measured: ``transmit_loopback_s`` + scan_bytes x 8 /
  6.38 Mbit/s (the thesis's reference link, its "transmitting the body scan").
* ``to_first_pose_at_6_38_mbit_s``: COMPUTED, not measured: ``to_first_pose_s`` + scan_bytes x 8 /
  6.38 Mbit/s. The link's delay and loss are not in it (``tests/test_netem.py`` measures the
  scan over a shaped 6.38 Mbit/s, 20 ms, 1 % loss link: see the README).
"""
from __future__ import annotations

import statistics
import sys
import time

import numpy as np
import zmq

from bodycast import registry, scancodec, skelcodec
from bodycast.bus import Bus, receiver_hook

from .lib.options import positive_int
from .lib.output import add_json_flag, emit
from .lib.ports import PortClash, with_free_offset
from .lib.processes import loopback_env, spawn, stop

LINK_MBIT_S = 6.38  # the thesis's target connection (South Africa's mean internet speed, 2018)
SKELETON_HZ = 30.0


def at_link_s(nbytes: int, mbit_s: float = LINK_MBIT_S) -> float:
    """Seconds to serialize ``nbytes`` onto a ``mbit_s`` link (no delay, no loss, no headers)."""
    return nbytes * 8 / (mbit_s * 1e6)


def open_edges(vertices: np.ndarray, faces: np.ndarray) -> int:
    """Edges of the mesh, its coincident vertices welded, used by an odd number of triangles
    (a hole's rim, 0 when watertight). Welding first: the atlas splits vertices along UV seams
    (same position, two UVs), which is no hole."""
    from services.rigger.surface import edges_of

    faces = np.asarray(faces, np.int64)
    if len(faces) == 0:
        return 0
    _, weld = np.unique(np.asarray(vertices), axis=0, return_inverse=True)
    return int(np.count_nonzero(edges_of(weld.reshape(-1)[faces])[1] % 2))


def spread(xs: list[float], nd: int = 4) -> dict:
    """{min, max, mean, median} of samples, rounded (Table 9.4 gives min / max / mean)."""
    return {"min": round(min(xs), nd), "max": round(max(xs), nd), "mean": round(statistics.fmean(xs), nd),
            "median": round(statistics.median(xs), nd)}


class _Run:
    def __init__(self, k: int, t0: int):
        self.k, self.t0 = k, t0
        self.body_ns = self.decoded_ns = self.pose_ns = None
        self.scan_id = None

    def as_dict(self) -> dict:
        return {"process_s": round((self.body_ns - self.t0) / 1e9, 4),
                "transmit_loopback_s": round((self.decoded_ns - self.body_ns) / 1e9, 4),
                "to_first_pose_s": round((self.pose_ns - self.t0) / 1e9, 4), "scan_id": self.scan_id}


def measure(runs: int = 3, imperfections: bool = False, offset: int | None = None, timeout_s: float = 120.0,
            progress=None, on_model=None, method: str = "skin") -> dict:
    """The fields of the module docstring. ``progress(done_runs, runs)`` after each run;
    ``on_model(BodyModel)`` gets the last ``scan.body`` model the rigger sent. ``offset``: the
    children's port offset (default: a free one, :mod:`benchmarks.lib.ports`)."""
    from .rigger import synthetic_capture

    cap, _, _ = synthetic_capture(bool(imperfections))
    out = with_free_offset(lambda off: _pipeline(cap, runs, off, timeout_s, progress, on_model, method), offset)
    out["imperfections"] = bool(imperfections)
    return out


def _pipeline(cap: dict, runs: int, offset: int, timeout_s: float, progress, on_model, method: str = "skin") -> dict:
    from bodycast.model import BodyModel
    from services.viewer.animate import Skinner

    bodies = {"bodies": [cap["front"]["body"]]}  # the scanning pose, as the sensor sees it meanwhile
    env = loopback_env(offset)
    env["BODYCAST_RIGGER_METHOD"] = method
    net = registry.Network.from_env(env)
    procs = [spawn(["-m", "bodycast.cli", name], env) for name in ("rigger", "streamer")]
    tx = Bus("segmenter", net=net)  # stands in for the segmenter and the sensor, taps scan.body
    rx = Bus("viewer", net=net, hook=receiver_hook())  # the receiver, socket options as the viewer's
    try:
        try:
            pub_cap = tx.publisher("scan.capture")
            pub_bodies = tx.publisher("sensor.bodies")
        except zmq.ZMQError as e:
            raise PortClash(f"bench scan: {e}") from None
        tx.subscribe("scan.body", validate=False)
        rx.subscribe("net.scan")
        rx.subscribe("net.skeleton", two_paths=True)
        dec = skelcodec.Decoder()
        corrupt: dict[str, int] = {}
        seq, t_next = 0, time.monotonic()
        done: list[_Run] = []
        run: _Run | None = None
        live = False  # a skeleton frame made it through the streamer: every process is up
        skinner, model, scan_bytes, payload_bytes, body_bytes, built = None, None, 0, 0, 0, None
        deadline = time.monotonic() + timeout_s
        while len(done) < runs:
            if time.monotonic() > deadline:
                raise RuntimeError(f"bench scan: run {len(done) + 1} gave no first pose within {timeout_s} s")
            dead = [n for n, p in zip(("rigger", "streamer"), procs) if p.poll() is not None]
            if dead:  # before anything went through: most likely a port another system holds
                raise (RuntimeError if live else PortClash)(f"bench scan: {', '.join(dead)} exited (port offset {offset})")
            if time.monotonic() >= t_next:
                seq += 1
                pub_bodies.publish(bodies, seq=seq, stamp_ns=time.time_ns())
                t_next += 1.0 / SKELETON_HZ
            if live and run is None and pub_cap.has_subscribers:
                run = _Run(len(done) + 1, time.time_ns())
                pub_cap.publish({**cap, "capture_id": run.k}, seq=run.k, stamp_ns=run.t0)
                deadline = time.monotonic() + timeout_s
            for m in tx.poll(0):
                if m.topic == "scan.body" and run is not None and run.body_ns is None:
                    run.body_ns, run.scan_id, body_bytes = m.transport["wall_ns"], int(m["scan_id"]), m.nbytes
                    built = BodyModel.from_msg(m.fields) if on_model is not None else None
            for m in rx.poll(max(0.0, min(5.0, (t_next - time.monotonic()) * 1000))):
                if m.topic == "net.scan":
                    if run is None or m["scan_id"] != run.scan_id:
                        continue  # the previous run's latched scan re-sent on a reconnect
                    model = scancodec.decode(m["codec"], m["payload"], m["scan_id"])
                    skinner = Skinner(model, "dqs")
                    run.decoded_ns = time.time_ns()
                    scan_bytes, payload_bytes = m.nbytes, len(m["payload"])
                    continue
                try:
                    d = dec.decode(m["payload"])
                except skelcodec.CorruptFrame as e:  # counted, as a receiver must; it resyncs at a keyframe
                    corrupt[e.reason] = corrupt.get(e.reason, 0) + 1
                    continue
                if d is None or d.get("gone"):
                    continue
                live = True
                if run is not None and run.decoded_ns is not None:
                    skinner.pose(d["position_m"], d["orientation_xyzw"], d["has_orientation"])
                    run.pose_ns = time.time_ns()
                    done.append(run)
                    print(f"bench scan: run {run.k}/{runs}: first pose {(run.pose_ns - run.t0) / 1e9:.2f} s "
                          f"after the capture", file=sys.stderr)
                    if progress:
                        progress(len(done), runs)
                    run = None
    finally:
        tx.close()
        rx.close()
        for p in procs:
            stop(p)
    if on_model is not None:
        on_model(built)
    rows = [r.as_dict() for r in done]
    med = {k: round(statistics.median(r[k] for r in rows), 4) for k in ("process_s", "transmit_loopback_s", "to_first_pose_s")}
    wire = at_link_s(scan_bytes)
    return {"bench": "scan", "runs_n": len(rows),
            "scan_bytes": scan_bytes, "scan_payload_bytes": payload_bytes, "scan_body_bytes": body_bytes,
            **med, "vertices": int(len(model.vertices_m)), "triangles": int(len(model.faces)),
            "closed": open_edges(model.vertices_m, model.faces) == 0, "method": model.method,
            "scan_at_6_38_mbit_s": round(med["transmit_loopback_s"] + wire, 4),
            "to_first_pose_at_6_38_mbit_s": round(med["to_first_pose_s"] + wire, 4),
            "link_mbit_s": LINK_MBIT_S,
            "spread": {k: spread([r[k] for r in rows]) for k in ("process_s", "transmit_loopback_s", "to_first_pose_s")},
            "scan_at_6_38_mbit_s_spread": spread([r["transmit_loopback_s"] + wire for r in rows]),
            "corrupt_skeleton_frames": corrupt, "runs": rows}


def add_arguments(p):
    p.add_argument("--runs", type=positive_int, default=3, help="captures to send through the pipeline, one after another")
    p.add_argument("--imperfections", action="store_true", help="sensor noise, flying pixels, joint jitter on")
    p.add_argument("--method", default="skin", choices=("skin", "cages", "template"), help="the rigger's method")
    add_json_flag(p)


def run(args) -> int:
    print(f"bench scan: {args.runs} captures through rigger -> streamer -> receiver processes", file=sys.stderr)
    return emit(measure(args.runs, args.imperfections, method=args.method), args.json)
