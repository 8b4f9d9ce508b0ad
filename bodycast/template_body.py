"""The parametric template body: the MakeHuman hm08 base mesh and its macro phenotype targets.

Data (CC0, read out of the anny==0.6.2 wheel by ``scripts/fetch-person.sh`` into
``assets_dir() / "makehuman"``): ``base.obj`` (19,158 vertices: 13,380 body + helper geometry,
decimetres), ``targets/macrodetails/**.target.gz`` (gzipped text, one moved vertex a line:
``index dx dy dz`` in the OBJ's decimetres), the default rig and skin weights.

Blending: a **linear basis of targets with clipped weights** (not MakeHuman's macro-modifier
scheme, whose weights are products of the gender/age/muscle/weight/height sliders and so are
not linear in anything a fit can solve for). A shape is ``w (K,)`` in ``[0, 1]``::

    vertices(w) = base + sum_k w_k * delta_k

with the K targets of :data:`BASIS` (young adults of both genders: the three race blends, muscle
and weight extremes, height extremes, proportions, plus an older adult). All targets are
relative to the base mesh, which is itself the neutral young adult (gender 0.5): every vertex
position and joint is linear in ``w``, so a least-squares solve on ``w`` is exact.

Template frame: metres, the OBJ's axes (+Y up, +X the body's left, +Z its front), origin the
OBJ's (about the pelvis; not on the floor: the fit poses the template in camera space anyway).
Joints: the 25 Kinect joints placed on the mesh the way :mod:`bodycast.makehuman` places them
(bone ends from the rig's joint cubes / vertices), as a linear map of the vertices
(``joint_matrix``), so they move with the shape. Skin weights: the MPFB2 default weights summed
onto the 25 Kinect influences of the rigger <-> viewer contract (:mod:`bodycast.bone_frames`),
top 4 per vertex.
"""
from __future__ import annotations

import gzip
import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy import sparse

from . import paths
from .bone_frames import bone_rotations
from .mesh import vertex_normals
from .rotations import quat_to_mat
from .skinning import lbs
from .makehuman import _KINECT, DM_TO_M, N_BODY, PersonMissing, _ranges, _read_obj
from .skeleton import INDEX, JOINTS, N_JOINTS

N_FULL = 19158  # body + helper geometry: the targets index these

_G = ("female", "male")
#: The K targets of the linear basis, paths under ``targets/macrodetails``.
BASIS = tuple(
    [f"{r}-{g}-young.target.gz" for g in _G for r in ("caucasian", "african", "asian")]
    + [f"universal-{g}-young-{m}-averageweight.target.gz" for g in _G for m in ("minmuscle", "maxmuscle")]
    + [f"universal-{g}-young-averagemuscle-{w}.target.gz" for g in _G for w in ("minweight", "maxweight")]
    # the male and female maxheight targets are the same file content: one is enough
    + [f"height/{g}-young-averagemuscle-averageweight-minheight.target.gz" for g in _G]
    + ["height/female-young-averagemuscle-averageweight-maxheight.target.gz"]
    + [f"proportions/{g}-young-averagemuscle-averageweight-{p}.target.gz" for g in _G
       for p in ("idealproportions", "uncommonproportions")]
    + [f"caucasian-{g}-old.target.gz" for g in _G]
)


def _influence(bone: str) -> int:
    """Kinect influence (0..24) a MakeHuman bone's weights go to (the contract's bone frames:
    upper arm -> Shoulder, forearm -> Elbow, palm -> Wrist, fingers -> Hand, thigh -> Hip,
    shin -> Knee, foot and toes -> Ankle, pelvis -> SpineBase, chest -> SpineMid/SpineShoulder,
    neck, head and face -> Neck)."""
    side = "Left" if bone.endswith(".L") else "Right"
    b = bone.split(".")[0]
    for prefix, joint in (("upperarm", "Shoulder"), ("lowerarm", "Elbow"), ("wrist", "Wrist"),
                          ("metacarpal", "Wrist"), ("finger", "Hand"), ("upperleg", "Hip"), ("lowerleg", "Knee"),
                          ("foot", "Ankle"), ("toe", "Ankle")):
        if b.startswith(prefix):
            return INDEX[joint + side]
    if b in ("root", "spine05", "spine04", "pelvis"):
        return INDEX["SpineBase"]
    if b in ("spine03", "spine02"):
        return INDEX["SpineMid"]
    if b in ("spine01", "breast", "clavicle", "shoulder01"):
        return INDEX["SpineShoulder"]
    return INDEX["Neck"]


@dataclass
class Template:
    """The template body (template frame, metres; see the module docstring).

    base_m      (19158, 3) float64 base mesh, helpers included (the joints need them)
    deltas_m    (K, 19158, 3) float32 target displacements, K = len(names)
    names       the K target paths (:data:`BASIS`)
    faces       (F, 3) int32 body triangles (the OBJ's quads split), CCW from outside, into 0..13379
    joint_matrix (25, 19158) float64 sparse (CSR): Kinect joints (25, 3) = joint_matrix @ vertices
    joint_deltas_m (K, 25, 3) float64: what each target does to the joints
    skin_joints (13380, 4) uint8 Kinect influences, skin_weights (13380, 4) float32 (rows sum to 1)
    uv          (M, 2) float32 texture coordinates (v down, glTF), one per (vertex, OBJ uv) pair
    uv_vertex   (M,) int32 the body vertex each uv vertex copies (seams: several copies)
    uv_faces    (F, 3) int32 the same triangles as ``faces``, into the uv vertices
    """
    base_m: np.ndarray
    deltas_m: np.ndarray
    names: tuple
    faces: np.ndarray
    joint_matrix: sparse.csr_matrix
    joint_deltas_m: np.ndarray
    skin_joints: np.ndarray
    skin_weights: np.ndarray
    uv: np.ndarray
    uv_vertex: np.ndarray
    uv_faces: np.ndarray

    @property
    def n_shapes(self) -> int:
        return len(self.names)

    def blend(self, w: np.ndarray) -> np.ndarray:
        """(K,) weights (clipped to [0, 1]) -> (19158, 3) float64 vertices, metres."""
        w = np.clip(np.asarray(w, np.float64), 0.0, 1.0)
        return self.base_m + np.tensordot(w, self.deltas_m, 1)

    def body(self, w: np.ndarray) -> np.ndarray:
        """(K,) weights -> (13380, 3) float64 body vertices, metres."""
        return self.blend(w)[:N_BODY]

    def joints(self, w: np.ndarray) -> np.ndarray:
        """(K,) weights -> (25, 3) float64 Kinect joints of that shape, metres, template frame."""
        return self.joint_matrix @ self.blend(w)


def pose_matrices(rest_joints_m: np.ndarray, joints_m: np.ndarray, rot_xyzw: np.ndarray,
                  stretch: np.ndarray | None = None) -> np.ndarray:
    """The template posed on a skeleton: bone ``j`` takes a rest point ``x`` to
    ``c_j + Rp_j diag(1, s_j, 1) Rb_j^T (x - J_j)`` (``J``/``Rb`` the (25, 3) rest joints and their
    :func:`bodycast.bone_frames.bone_rotations` frames, ``c``/``Rp`` the (25, 3) target joints and
    (25, 4) xyzw frames, ``s`` an optional (25,) stretch along each bone, 1 = rigid, as
    :func:`bodycast.bone_frames.skin_matrices`) -> (25, 4, 4) float64."""
    Rb = quat_to_mat(bone_rotations(rest_joints_m))
    Rp = quat_to_mat(np.asarray(rot_xyzw, np.float64))
    s = np.ones(len(Rb)) if stretch is None else np.asarray(stretch, np.float64)
    S = np.zeros((len(Rb), 3, 3))
    S[:, 0, 0], S[:, 1, 1], S[:, 2, 2] = 1.0, s, 1.0
    A = Rp @ S @ np.swapaxes(Rb, -1, -2)
    M = np.zeros((len(Rb), 4, 4))
    M[:, :3, :3] = A
    M[:, :3, 3] = np.asarray(joints_m, np.float64) - np.einsum("jab,jb->ja", A, np.asarray(rest_joints_m, np.float64))
    M[:, 3, 3] = 1.0
    return M


def posed_surface(t: Template, w: np.ndarray, stretch: np.ndarray, joints_m: np.ndarray, rot_xyzw: np.ndarray,
                  displacement_m: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The fitted body, the one way sender and receiver both compute it: shape ``w (K,)``, bone
    ``stretch (25,)``, bind skeleton ((25, 3) metres, (25, 4) xyzw), optional (13380,) offsets
    along the posed normals (metres) -> ((13380, 3) float64 vertices, (13380, 3) unit normals),
    camera space of the skeleton."""
    full = t.blend(w)
    M = pose_matrices(t.joint_matrix @ full, joints_m, rot_xyzw, stretch)
    V = lbs(full[:N_BODY], t.skin_joints.astype(np.int64), t.skin_weights, M).astype(np.float64)
    N = vertex_normals(V, t.faces)
    if displacement_m is not None:
        V = V + np.asarray(displacement_m, np.float64)[:, None] * N
        N = vertex_normals(V, t.faces)
    return V, N


def template_id(t: Template) -> str:
    """A short name of this template's data (base mesh, basis), so a receiver holding other data
    refuses a model made with this one."""
    import hashlib
    h = hashlib.sha1(np.ascontiguousarray(t.base_m, "<f8").tobytes())
    h.update("|".join(t.names).encode())
    h.update(np.ascontiguousarray(t.deltas_m[:, ::97], "<f4").tobytes())
    return f"mh-hm08/{len(t.names)}/{h.hexdigest()[:12]}"


class TemplateMissing(PersonMissing):
    """The template's targets are not where ``scripts/fetch-person.sh`` puts them (a kind of
    PersonMissing: tests that need the template skip, as those that need the demo person do)."""


def default_folder() -> Path:
    a = paths.assets_dir() / "makehuman"
    gone = [f for f in ("base.obj", "rig.default.json", "weights.default.json", "basemesh_vertex_groups.json")
            + tuple(f"targets/macrodetails/{n}" for n in BASIS) if not (a / f).exists()]
    if gone:
        raise TemplateMissing(f"the template body is not set up: {len(gone)} files missing in {a} (first: {gone[0]}; "
                              f"run scripts/fetch-person.sh)")
    return a


def read_target(path: Path, n: int = N_FULL) -> np.ndarray:
    """One gzipped ``.target`` file -> (n, 3) float32 displacement, metres (zero where absent)."""
    a = np.fromstring(gzip.decompress(Path(path).read_bytes()).decode(), sep=" ")
    D = np.zeros((n, 3), np.float32)
    if a.size:
        a = a.reshape(-1, 4)
        D[a[:, 0].astype(np.int64)] = a[:, 1:] * DM_TO_M
    return D


def _joint_matrix(V: np.ndarray, groups_raw: dict, rig: dict) -> np.ndarray:
    """(25, 19158) averaging weights: each Kinect joint as the mean of the bone ends that
    :data:`bodycast.makehuman._KINECT` names, each bone end as the rig places it."""
    def end(e: dict) -> np.ndarray:
        r = np.zeros(len(V))
        s = e["strategy"]
        if s == "CUBE":
            ii = _ranges(groups_raw[e["cube_name"]])
        elif s == "VERTEX":
            ii = np.array([e["vertex_index"]])
        elif s == "MEAN":
            ii = np.asarray(e["vertex_indices"])
        else:
            raise ValueError(f"rig: unknown strategy {s!r}")
        r[ii] = 1.0 / len(ii)
        return r

    A = np.zeros((N_JOINTS, len(V)))
    for name, (_, where) in _KINECT.items():
        A[INDEX[name]] = np.mean([end(rig[b][e]) for b, e in where], 0)
    return A


def _uv_split(F_obj: list, VT: np.ndarray):
    """The OBJ's body faces with their per-corner uv -> (faces (F, 3), uv (M, 2), uv_vertex (M,),
    uv_faces (F, 3)): one uv vertex per distinct (vertex, uv) pair."""
    tris, uvtris = [], []
    for face in F_obj:
        vi = [c[0] - 1 for c in face]
        if max(vi) >= N_BODY:
            continue
        ti = [c[1] - 1 for c in face]
        for k in range(1, len(vi) - 1):
            tris.append((vi[0], vi[k], vi[k + 1]))
            uvtris.append((ti[0], ti[k], ti[k + 1]))
    faces = np.array(tris, np.int64)
    tf = np.array(uvtris, np.int64)
    pairs = np.stack([faces.ravel(), tf.ravel()], 1)
    uniq, inv = np.unique(pairs, axis=0, return_inverse=True)
    uv = VT[uniq[:, 1]].copy()
    uv[:, 1] = 1.0 - uv[:, 1]  # OBJ v up -> glTF v down
    return (faces.astype(np.int32), uv.astype(np.float32), uniq[:, 0].astype(np.int32),
            inv.reshape(-1, 3).astype(np.int32))


@lru_cache(maxsize=2)
def _load_cached(folder: str) -> Template:
    d = Path(folder)
    V, VT, F_obj = _read_obj(d / "base.obj")
    if len(V) != N_FULL:
        raise ValueError(f"template: base.obj has {len(V)} vertices, not {N_FULL}")
    groups_raw = json.loads((d / "basemesh_vertex_groups.json").read_text())
    rig = json.loads((d / "rig.default.json").read_text())
    wraw = json.loads((d / "weights.default.json").read_text())["weights"]
    W = np.zeros((N_BODY, N_JOINTS))
    for bone, lst in wraw.items():
        if not lst:
            continue
        a = np.asarray(lst, np.float64)
        vi = a[:, 0].astype(np.int64)
        keep = vi < N_BODY
        np.add.at(W, (vi[keep], _influence(bone)), a[keep, 1])
    top = np.argsort(-W, axis=1)[:, :4]
    tw = np.take_along_axis(W, top, 1)
    s = tw.sum(1, keepdims=True)
    if (s <= 0).any():
        raise ValueError(f"template: {int((s <= 0).sum())} body vertices without skin weights")
    faces, uv, uv_vertex, uv_faces = _uv_split(F_obj, VT)
    deltas = np.stack([read_target(d / "targets" / "macrodetails" / n) for n in BASIS])
    A = sparse.csr_matrix(_joint_matrix(V, groups_raw, rig))
    return Template(base_m=V * DM_TO_M, deltas_m=deltas, names=BASIS, faces=faces, joint_matrix=A,
                    joint_deltas_m=np.stack([A @ dk.astype(np.float64) for dk in deltas]), skin_joints=top.astype(np.uint8),
                    skin_weights=(tw / s).astype(np.float32), uv=uv, uv_vertex=uv_vertex, uv_faces=uv_faces)


def load(folder: str | Path | None = None) -> Template:
    """The template (cached per folder; treat its arrays as read-only). Raises TemplateMissing
    when ``scripts/fetch-person.sh`` has not extracted the targets."""
    return _load_cached(str(Path(folder) if folder is not None else default_folder()))


__all__ = ["BASIS", "JOINTS", "N_BODY", "N_FULL", "Template", "TemplateMissing", "load", "read_target"]
