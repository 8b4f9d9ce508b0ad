"""The thesis's 21 rigid parts: which part each vertex of a view belongs to, and the bone it hangs on.

Parts (ids, :data:`PART_NAMES`): 0 head, 1 upper torso, 2 lower torso, then for the left side
3 shoulder, 4 upper arm, 5 elbow, 6 lower arm, 7 hand, 8 upper leg, 9 knee, 10 lower leg, 11 foot,
and the right side the same at 12..20. A vertex goes to its nearest visible bone (the bone-heat
attachment of :mod:`weights`), and the limb bones are split along their length into the joint caps
(shoulder, elbow, knee) and the segments between them; what lies past the wrist or ankle along
the forearm or shin (the heel) goes to the hand or foot. Every part is rigid with one skin
influence (:data:`PART_INFLUENCE`) and sits in a "container" on one bone (:data:`PART_BONE`: the
joint it starts at and the joint it points to), as the thesis placed its sub-meshes.

Shapes: vertices ``(N, 3)`` metres in one camera space, faces ``(F, 3)`` int, joints ``(25, 3)``
metres in the same space (Kinect JointType order, anatomical left/right labels).
"""
from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse.csgraph import connected_components

from bodycast.bone_frames import CHILD
from bodycast.skeleton import INDEX

from .weights import attach

_I = INDEX
PART_NAMES = ("head", "upper torso", "lower torso") + tuple(
    f"{s} {p}" for s in ("left", "right")
    for p in ("shoulder", "upper arm", "elbow", "lower arm", "hand", "upper leg", "knee", "lower leg", "foot"))
N_PARTS = 21
HEAD = 0
#: part ids of the hands and feet (replaced by prefabricated shapes, :mod:`prefab`)
HANDS = (7, 16)
FEET = (11, 20)


def _side(s):  # part id offset and joint names of one side
    return (3 if s == "Left" else 12), {k: _I[f"{k}{s}"] for k in ("Shoulder", "Elbow", "Wrist", "Hip", "Knee", "Ankle")}


#: (21,) skin influence (Kinect joint index) each part is rigid with.
PART_INFLUENCE = np.zeros(N_PARTS, np.int64)
PART_INFLUENCE[:3] = (_I["Neck"], _I["SpineMid"], _I["SpineBase"])
for _s in ("Left", "Right"):
    _o, _j = _side(_s)
    PART_INFLUENCE[_o:_o + 9] = (_j["Shoulder"], _j["Shoulder"], _j["Elbow"], _j["Elbow"], _j["Wrist"],
                                 _j["Hip"], _j["Knee"], _j["Knee"], _j["Ankle"])
#: (21, 2) the bone (start joint, end joint) of each part's container: its influence's bone.
PART_BONE = np.stack([PART_INFLUENCE, CHILD[PART_INFLUENCE]], 1)


def _along(P, a, b):
    ab = b - a
    return np.einsum("ij,j->i", P - a, ab) / max(float(ab @ ab), 1e-12)


def parts_of_influences(P: np.ndarray, inf: np.ndarray, joints_m: np.ndarray, cap: float = 0.15) -> np.ndarray:
    """(N,) uint8 part per point from its attached influence (N,) (Kinect joint index of its
    nearest bone) and its position (N, 3). ``cap``: fraction of the upper arm / thigh at each end
    (and of the forearm / shin at the elbow / knee) that forms the joint caps."""
    J = np.asarray(joints_m, np.float64)
    part = np.full(len(P), 1, np.int64)
    part[np.isin(inf, [_I["Neck"], _I["Head"]])] = 0
    part[np.isin(inf, [_I["SpineMid"], _I["SpineShoulder"]])] = 1
    part[inf == _I["SpineBase"]] = 2
    for s in ("Left", "Right"):
        o, j = _side(s)
        for up, lo, ids in ((j["Shoulder"], j["Elbow"], (0, 1, 2, 3)), (j["Hip"], j["Knee"], (None, 5, 6, 7))):
            m = inf == up
            t = _along(P[m], J[up], J[CHILD[up]])
            p = np.where(t >= 1 - cap, ids[2], ids[1])
            if ids[0] is not None:
                p = np.where(t < cap, ids[0], p)
            part[np.flatnonzero(m)] = o + p
            m = inf == lo
            t = _along(P[m], J[lo], J[CHILD[lo]])
            # past the wrist / ankle (the heel, which is as near the ankle as the foot bone is): hand / foot
            part[np.flatnonzero(m)] = o + np.where(t < cap, ids[2], np.where(t > 1, ids[3] + 1, ids[3]))
        part[np.isin(inf, [j["Wrist"], _I[f"Hand{s}"], _I[f"HandTip{s}"], _I[f"Thumb{s}"]])] = o + 4
        part[np.isin(inf, [j["Ankle"], _I[f"Foot{s}"]])] = o + 8
    return part.astype(np.uint8)


def _edges(F: np.ndarray) -> np.ndarray:
    F = np.asarray(F, np.int64)
    return np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])


def merge_islands(part: np.ndarray, F: np.ndarray, rounds: int = 4) -> np.ndarray:
    """Each part one connected piece: a part's smaller pieces (connected through edges inside
    the part) take the part most of their outside neighbours have. (N,) uint8 -> (N,) uint8."""
    part = np.asarray(part, np.int64).copy()
    n = len(part)
    e = _edges(F)
    for _ in range(rounds):
        same = part[e[:, 0]] == part[e[:, 1]]
        G = sparse.csr_matrix((np.ones(int(same.sum())), (e[same, 0], e[same, 1])), shape=(n, n))
        nc, comp = connected_components(G, directed=False)
        size = np.bincount(comp, minlength=nc)
        comp_part = np.zeros(nc, np.int64)
        comp_part[comp] = part
        best = np.full(N_PARTS, -1)
        for c in np.argsort(size):  # ascending: the largest piece of each part is written last
            best[comp_part[c]] = c
        bad = np.ones(nc, bool)
        bad[best[best >= 0]] = False
        x = e[~same]
        x = x[bad[comp[x[:, 0]]]]
        if len(x) == 0:
            break
        key = comp[x[:, 0]] * N_PARTS + part[x[:, 1]]
        k, cnt = np.unique(key, return_counts=True)
        order = np.lexsort((-cnt, k // N_PARTS))
        k = k[order]
        first = np.r_[True, k[1:] // N_PARTS != k[:-1] // N_PARTS]
        new = np.full(nc, -1)
        new[k[first] // N_PARTS] = k[first] % N_PARTS
        moved = new[comp] >= 0
        part[moved] = new[comp][moved]
    return part.astype(np.uint8)


def partition(V: np.ndarray, N: np.ndarray, F: np.ndarray, joints_m: np.ndarray) -> np.ndarray:
    """(N,) uint8 part of every vertex of a view mesh: nearest visible bone of its own skeleton
    (``joints_m`` in the view's camera space), split into the 21 parts, islands merged."""
    inf, _ = attach(np.asarray(V, np.float64), np.asarray(N, np.float64), F, joints_m)
    return merge_islands(parts_of_influences(np.asarray(V, np.float64), inf, joints_m), F)
