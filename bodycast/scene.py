"""bodycast messages as things to look at: images, skeletons, meshes and frames, tool-neutral.

The Foxglove and Rerun taps and converters (:mod:`bodycast.foxglove_map`, :mod:`bodycast.rerun_map`)
both start here, so they show the same content. :class:`Scene` keeps what a viewer of the stream
needs across messages and turns each decoded message into :class:`Item` s:

* ``sensor.calibration`` -> a ``calibration`` item (the :class:`bodycast.camera.Calibration`);
  every later depth / body-index / colour item carries the newest one, so a tool that joins late
  (or seeks in a recording) has the camera model beside each image.
* ``sensor.color`` -> ``color`` (JPEG bytes as they are, or the (H, W, 3) uint8 BGR array);
  ``sensor.depth`` -> ``depth`` ((H, W) uint16 mm); ``sensor.body_index`` -> ``body_index``
  ((H, W) uint8, 0-5 body, 255 background).
* ``sensor.bodies`` and ``net.skeleton`` (decoded with :class:`bodycast.skelcodec.Decoder`) ->
  ``skeletons``: bodies with (25, 3) float32 joints (metres, Kinect camera space) and their
  tracking states; a body that left comes as ``gone``.
* ``scan.view``, ``scan.capture`` (front, back), ``scan.body``, ``net.scan`` (decoded with
  :func:`bodycast.scancodec.decode`) and ``sensor.truth`` -> ``mesh`` items: :class:`Mesh`
  (vertices (N, 3) float32 metres, faces (F, 3) int32, per-vertex RGB from the texture).
* The animated body: with a body model held (``scan.body`` or ``net.scan``, the newest) each new
  skeleton poses it (:mod:`bodycast.bone_frames` bone frames, :mod:`bodycast.skinning` DQS; rigid LBS
  for cages models) -> a ``mesh`` item ``body/animated``. ``net.skeleton`` drives it once seen
  (what a receiver shows), else the first body of ``sensor.bodies``.
* Every message -> a ``meta`` item: its header, the counters the caller passes and a summary of
  its fields (scalars as they are, arrays as dtype and shape, bytes as a length).

Meshes are heavy to draw and to send (a 13k-vertex body is ~1.8 MB as a Foxglove triangle list),
so mesh items of one name are limited to ``mesh_hz`` per second of sensor time (0 = all); the
ones left out are counted in :attr:`Scene.skipped` (``mesh_rate``). Undecodable ``net.*``
payloads are counted drops (``drops``, a :class:`bodycast.drops.DropCounter`), never raised.

Frames: geometry is in Kinect camera space (frame ``kinect``: +X sensor's left, +Y up, +Z
forward). :data:`KINECT_TO_WORLD` puts it upright in a Z-up ``world`` (x forward, y left, z up);
images use optical frames (x right, y down, z forward), which in Kinect space are a half turn
about X (:data:`OPTICAL_IN_KINECT_XYZW`) because Kinect images are mirrored (u grows with +X).
"""
from __future__ import annotations

import argparse
from collections import Counter
from dataclasses import dataclass, field

import cv2
import numpy as np

from . import bone_frames, scancodec, skelcodec, skinning
from .camera import Calibration
from .drops import DropCounter
from .model import BodyModel
from .rotations import mat_to_quat
from .skeleton import INFERRED, TRACKED, bones

WORLD, KINECT, DEPTH_OPTICAL, COLOR, COLOR_OPTICAL = "world", "kinect", "kinect_depth_optical", "kinect_color", \
    "kinect_color_optical"
#: (3, 3) rotation, columns = Kinect X, Y, Z axes in the Z-up world (x forward, y left, z up).
KINECT_TO_WORLD = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
#: optical frame (x right, y down, z forward) in Kinect camera space: (X, -Y, Z), a half turn about X.
OPTICAL_IN_KINECT_XYZW = (1.0, 0.0, 0.0, 0.0)
BONES = bones()
DEFAULT_MESH_HZ = 5.0


def mesh_hz_arg(s: str) -> float:
    """The ``--mesh-hz`` argument type of the taps and the converter: a rate >= 0 (0 = no limit)."""
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} is not a number") from None
    if not 0 <= v < float("inf"):
        raise argparse.ArgumentTypeError(f"{s} must be a rate >= 0 (0 = every mesh)")
    return v


def kinect_to_world_xyzw() -> tuple[float, float, float, float]:
    return tuple(float(x) for x in mat_to_quat(KINECT_TO_WORLD))


def color_pose_in_depth(cal: Calibration) -> tuple[np.ndarray, np.ndarray]:
    """The colour camera's pose in depth-camera space (both Kinect convention): (3, 3) rotation
    and (3,) translation, metres, mapping colour-camera points to depth-camera points
    (p_depth = R^T (p_color - t), the inverse of p_color = R p_depth + t)."""
    R = np.asarray(cal.R, np.float64)
    return R.T, -R.T @ np.asarray(cal.t_m, np.float64)


@dataclass
class Mesh:
    """A triangle mesh to draw. vertices (N, 3) float32 metres in ``frame``; faces (F, 3) int32;
    texture: the JPEG the (N, 2) uv index (u right, v down from the top-left), when there is one."""
    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray | None = None
    texture_jpeg: bytes = b""
    frame: str = KINECT
    _colors: np.ndarray | None = field(default=None, repr=False)

    def colors(self) -> np.ndarray | None:
        """(N, 3) float32 RGB in [0, 1] sampled from the texture at each vertex's uv (nearest
        texel); None without a texture."""
        if self._colors is None and self.uv is not None and len(self.texture_jpeg) and len(self.uv) == len(self.vertices):
            img = cv2.imdecode(np.frombuffer(self.texture_jpeg, np.uint8), cv2.IMREAD_COLOR)
            if img is not None:
                h, w = img.shape[:2]
                uv = np.clip(np.nan_to_num(np.asarray(self.uv, np.float32)), 0.0, 1.0)
                x = np.rint(uv[:, 0] * (w - 1)).astype(np.int64)
                y = np.rint(uv[:, 1] * (h - 1)).astype(np.int64)
                self._colors = img[y, x, ::-1].astype(np.float32) / 255.0
        return self._colors


@dataclass
class Item:
    """One thing to show. kind: calibration | color | depth | body_index | skeletons | mesh | meta.
    name: the stream it belongs to, '/'-separated (e.g. ``sensor/depth``, ``body/animated``);
    stamp_ns: the sensor capture time (the header's ``stamp_ns``); data: per kind (see Scene)."""
    kind: str
    name: str
    topic: str
    stamp_ns: int
    seq: int
    data: dict


def summary(fields: dict) -> dict:
    """A message's fields as small JSON values: scalars as they are, arrays as "uint16 (424, 512)",
    bytes as "<n bytes>", nested maps recursively, lists by length and first item."""
    def one(v):
        if isinstance(v, dict):
            return {k: one(x) for k, x in v.items()}
        if isinstance(v, np.ndarray):
            return f"{v.dtype} {tuple(v.shape)}"
        if isinstance(v, (bytes, bytearray, memoryview)):
            return f"<{memoryview(v).nbytes} bytes>"
        if isinstance(v, (list, tuple)):
            return {"items": len(v), **({"first": one(v[0])} if v else {})}
        if isinstance(v, np.generic):
            return v.item()
        return v
    return {k: one(v) for k, v in fields.items()}


def body_item(b: dict) -> dict:
    """A skeleton body for drawing: {id, tracking_id, joints (25, 3) float32, state (25,) uint8}."""
    return {"id": int(b.get("body_number", b.get("body_id", 0))), "tracking_id": int(b.get("tracking_id", 0)),
            "joints": np.asarray(b["position_m"], np.float32), "state": np.asarray(b["tracking_state"], np.uint8)}


def bone_state(state: np.ndarray) -> list[int]:
    """Per bone (:data:`BONES`): TRACKED when both ends are tracked, INFERRED when one is only
    inferred, NOT_TRACKED (0) when either end is not tracked (not drawn)."""
    return [min(int(state[a]), int(state[b])) for a, b in BONES]


class Scene:
    """Turn decoded bodycast messages into :class:`Item` s (see the module docstring)."""

    def __init__(self, mesh_hz: float = DEFAULT_MESH_HZ, drops: DropCounter | None = None, method: str = "dqs"):
        self.mesh_hz = float(mesh_hz)
        self.drops = drops if drops is not None else DropCounter()
        self.method = method
        self.calibration: Calibration | None = None
        self.decoder = skelcodec.Decoder()
        self.model: BodyModel | None = None
        self.model_mesh: Mesh | None = None
        self._rest_colors: np.ndarray | None = None
        self._driver = "sensor.bodies"  # which skeletons pose the model (net.skeleton once seen)
        self._truth_faces: np.ndarray | None = None
        self._last_mesh: dict[str, int] = {}
        self.skipped: Counter = Counter()  # items left out on purpose, by reason
        self.animate = True  # pose the model at all (a live tap turns it off while nobody looks)

    # ------------------------------------------------------------------ helpers
    def _mesh_due(self, name: str, stamp_ns: int) -> bool:
        """At most mesh_hz mesh items per name per second of sensor time (a stamp going back
        — a replay loop, a restart — starts afresh)."""
        if self.mesh_hz <= 0:
            return True
        last = self._last_mesh.get(name)
        if last is not None and 0 <= stamp_ns - last < 1e9 / self.mesh_hz:
            self.skipped["mesh_rate"] += 1
            return False
        self._last_mesh[name] = stamp_ns
        return True

    def _mesh(self, name, topic, h, mesh: Mesh, **extra) -> list[Item]:
        if not self._mesh_due(name, h["stamp_ns"]):
            return []
        return [Item("mesh", name, topic, h["stamp_ns"], h["seq"], {"mesh": mesh, **extra})]

    def _set_model(self, model: BodyModel) -> Mesh:
        self.model = model
        self.model_mesh = Mesh(np.asarray(model.vertices_m, np.float32), np.asarray(model.faces, np.int32),
                               model.uv, model.texture_jpeg or b"")
        self._rest_colors = self.model_mesh.colors()
        return self.model_mesh

    def _animated(self, topic: str, h: dict, body: dict) -> list[Item]:
        """The held model posed by one skeleton body (the raw decoded body dict)."""
        if self.model is None or topic != self._driver or not self.animate:
            return []
        name = "body/animated"
        if not self._mesh_due(name, h["stamp_ns"]):
            return []
        m = self.model
        has_or = bool(body.get("has_orientation"))
        rot = bone_frames.bone_rotations(body["position_m"], body.get("orientation_xyzw"), has_or, rest=m.bind_rotation_xyzw)
        M = bone_frames.skin_matrices(m.joints_m, m.bind_rotation_xyzw, body["position_m"], rot)
        skin = skinning.lbs if m.method == "cages" or self.method == "lbs" else skinning.dqs
        v = skin(np.asarray(m.vertices_m), np.asarray(m.skin_joints, np.int64), np.asarray(m.skin_weights), M)
        mesh = Mesh(v, self.model_mesh.faces, _colors=self._rest_colors)
        return [Item("mesh", name, topic, h["stamp_ns"], h["seq"], {"mesh": mesh, "scan_id": m.scan_id})]

    def _images(self, kind, topic, h, data, camera: str) -> list[Item]:
        return [Item(kind, topic.replace(".", "/"), topic, h["stamp_ns"], h["seq"],
                     {**data, "calibration": self.calibration, "camera": camera})]

    # ------------------------------------------------------------------ the mapping
    def items(self, topic: str, header: dict, fields: dict, counters: dict | None = None) -> list[Item]:
        """One decoded message (its topic, header dict and fields) -> the items to show. ``counters``:
        the caller's per-topic figures (messages, bytes, drops ...) for the ``meta`` item."""
        h = header
        out = [Item("meta", f"meta/{topic}", topic, h["stamp_ns"], h["seq"],
                    {"topic": topic, "header": dict(h), "counters": dict(counters or {}), "fields": summary(fields)})]
        f = fields
        if topic == "sensor.calibration":
            self.calibration = Calibration.from_msg(f)
            out.append(Item("calibration", "sensor/calibration", topic, h["stamp_ns"], h["seq"],
                            {"calibration": self.calibration}))
        elif topic == "sensor.color":
            data = {"width": int(f["width_px"]), "height": int(f["height_px"]), "encoding": f["encoding"]}
            if f["encoding"] == "jpeg":
                data["jpeg"] = bytes(f["jpeg"])
            else:
                data["bgr8"] = f["bgr8"]
            out += self._images("color", topic, h, data, "color")
        elif topic == "sensor.depth":
            out += self._images("depth", topic, h, {"depth_mm": f["depth_mm"]}, "depth")
        elif topic == "sensor.body_index":
            out += self._images("body_index", topic, h, {"body_index": f["body_index"]}, "depth")
        elif topic == "sensor.bodies":
            bodies = [body_item(b) for b in f["bodies"]]
            out.append(Item("skeletons", "sensor/bodies", topic, h["stamp_ns"], h["seq"],
                            {"bodies": bodies, "complete": True, "gone": []}))
            if f["bodies"]:
                out += self._animated(topic, h, f["bodies"][0])
        elif topic == "net.skeleton":
            out += self._net_skeleton(h, f)
        elif topic == "scan.view":
            v = f["view"]
            out += self._mesh("scan/view", topic, h, _view_mesh(v), facing=v["facing"])
        elif topic == "scan.capture":
            for side in ("front", "back"):
                v = f[side]
                out += self._mesh(f"scan/capture/{side}", topic, h, _view_mesh(v), facing=v["facing"])
        elif topic == "scan.body":
            mesh = self._set_model(BodyModel.from_msg(f))
            out += self._mesh("scan/body", topic, h, mesh, scan_id=int(f["scan_id"]))
        elif topic == "net.scan":
            try:
                model = scancodec.decode(f["codec"], f["payload"], int(f["scan_id"]))
            except scancodec.ScanCodecError as e:
                self.drops.drop(topic, e.reason, e.detail)
                return out
            mesh = self._set_model(model)
            out += self._mesh("net/scan", topic, h, mesh, scan_id=int(f["scan_id"]))
        elif topic == "sensor.truth":
            if "faces" in f:
                self._truth_faces = np.asarray(f["faces"], np.int32)
            if self._truth_faces is None or (len(self._truth_faces) and self._truth_faces.max() >= len(f["vertices_m"])):
                self.skipped["truth_without_faces"] += 1
            else:
                out += self._mesh("sensor/truth", topic, h, Mesh(np.asarray(f["vertices_m"], np.float32), self._truth_faces))
        return out

    def _net_skeleton(self, h: dict, f: dict) -> list[Item]:
        topic = "net.skeleton"
        self._driver = topic
        try:
            b = self.decoder.decode(bytes(f["payload"]))
        except skelcodec.CorruptFrame as e:
            self.drops.drop(topic, e.reason, e.detail)
            return []
        if b is None:  # waiting for a keyframe, or a copy: nothing new to show
            self.skipped["net_skeleton_waiting"] += 1
            return []
        if b["gone"]:
            return [Item("skeletons", "net/skeleton", topic, b["stamp_ns"], h["seq"],
                         {"bodies": [], "complete": False, "gone": [int(b["body_id"])]})]
        # the codec's own stamp is the sensor's (microsecond resolution): keyed on it, like the sensor topics
        hh = {**h, "stamp_ns": int(b["stamp_ns"])}
        return [Item("skeletons", "net/skeleton", topic, hh["stamp_ns"], h["seq"],
                     {"bodies": [body_item(b)], "complete": False, "gone": []}), *self._animated(topic, hh, b)]


def _view_mesh(view: dict) -> Mesh:
    m = view["mesh"]
    return Mesh(np.asarray(m["vertices_m"], np.float32), np.asarray(m["faces"], np.int32), m.get("uv"),
                bytes(m.get("texture_jpeg", b"")))


def joint_color(state: int) -> tuple[float, float, float, float]:
    """RGBA for a tracking state: tracked green, inferred amber (not-tracked joints are not drawn)."""
    return (0.15, 0.85, 0.3, 1.0) if state >= TRACKED else (1.0, 0.7, 0.1, 1.0) if state == INFERRED else (0.9, 0.2, 0.2, 1.0)
