"""The thesis's baseline: 21 rigid parts by nearest bone, joined by linking meshes.

Parts (ids): 0 head, 1 upper torso, 2 lower torso, then for the left side 3 shoulder, 4 upper arm,
5 elbow, 6 lower arm, 7 hand, 8 upper leg, 9 knee, 10 lower leg, 11 foot, and the right side the
same at 12..20. A vertex belongs to the part of its nearest visible bone (the bone-heat
attachment of :mod:`weights`), split along the limb bones into the joint caps (shoulder, elbow,
knee) and the segments between them. Every part moves rigidly with one skin influence
(:data:`PART_INFLUENCE`); the linking meshes are the bands of ``link_rings`` vertex rings on each
side of a border between parts of different influences: their vertices blend the two parts'
influences, from 1/2 at the border to their own part's at the band's edge, so the band's edge
vertices follow hooks on the neighbouring parts. Expressed in BodyModel skin arrays
(``method="cages"``, ``parts`` set).
"""
from __future__ import annotations

import numpy as np
from scipy import sparse

from bodycast.pose import CHILD
from bodycast.skeleton import INDEX

from .weights import attach

_I = INDEX
PART_NAMES = ("head", "upper torso", "lower torso") + tuple(
    f"{s} {p}" for s in ("left", "right")
    for p in ("shoulder", "upper arm", "elbow", "lower arm", "hand", "upper leg", "knee", "lower leg", "foot"))
N_PARTS = 21


def _side(s):  # part id offset and joint names of one side
    return (3 if s == "Left" else 12), {k: _I[f"{k}{s}"] for k in ("Shoulder", "Elbow", "Wrist", "Hip", "Knee", "Ankle")}


#: (21,) skin influence each part is rigid with.
PART_INFLUENCE = np.zeros(N_PARTS, np.int64)
PART_INFLUENCE[:3] = (_I["Neck"], _I["SpineMid"], _I["SpineBase"])
for _s in ("Left", "Right"):
    _o, _j = _side(_s)
    PART_INFLUENCE[_o:_o + 9] = (_j["Shoulder"], _j["Shoulder"], _j["Elbow"], _j["Elbow"], _j["Wrist"],
                                 _j["Hip"], _j["Knee"], _j["Knee"], _j["Ankle"])


def _along(P, a, b):
    ab = b - a
    return np.einsum("ij,j->i", P - a, ab) / max(float(ab @ ab), 1e-12)


def assign_parts(V: np.ndarray, N: np.ndarray, F: np.ndarray, joints_m: np.ndarray, cap: float = 0.15) -> np.ndarray:
    """(N,) uint8 part id per vertex. ``cap``: fraction of the upper arm / thigh at each end (and
    of the forearm / shin at the elbow / knee) that forms the joint caps."""
    J = np.asarray(joints_m, np.float64)
    inf, _ = attach(V, N, F, J)
    part = np.full(len(V), 1, np.int64)
    part[np.isin(inf, [_I["Neck"], _I["Head"]])] = 0
    part[np.isin(inf, [_I["SpineMid"], _I["SpineShoulder"]])] = 1
    part[inf == _I["SpineBase"]] = 2
    for s in ("Left", "Right"):
        o, j = _side(s)
        for up, lo, ids in ((j["Shoulder"], j["Elbow"], (0, 1, 2, 3)), (j["Hip"], j["Knee"], (None, 5, 6, 7))):
            m = inf == up
            t = _along(V[m], J[up], J[CHILD[up]])
            p = np.where(t >= 1 - cap, ids[2], ids[1])
            if ids[0] is not None:
                p = np.where(t < cap, ids[0], p)
            part[np.flatnonzero(m)] = o + p
            m = inf == lo
            t = _along(V[m], J[lo], J[CHILD[lo]])
            part[np.flatnonzero(m)] = o + np.where(t < cap, ids[2], ids[3])
        part[np.isin(inf, [j["Wrist"], _I[f"Hand{s}"]])] = o + 4
        part[inf == j["Ankle"]] = o + 8
    return part.astype(np.uint8)


def cage_weights(V: np.ndarray, N: np.ndarray, F: np.ndarray, joints_m: np.ndarray, link_rings: int = 2
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, 4) uint8 influences, (N, 4) float32 weights, (N,) uint8 parts for the cage baseline."""
    part = assign_parts(V, N, F, joints_m)
    own = PART_INFLUENCE[part]
    n = len(V)
    F = np.asarray(F, np.int64)
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    A = sparse.csr_matrix((np.ones(len(e) * 2), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n))
    A.data[:] = 1.0
    joints = np.zeros((n, 4), np.uint8)
    weights = np.zeros((n, 4), np.float32)
    joints[:, 0] = own
    weights[:, 0] = 1.0
    # ring distance to the nearest vertex of another influence, and that influence
    other = np.full(n, -1, np.int64)
    ring = np.full(n, np.inf)
    ei, ej = e[:, 0], e[:, 1]
    border = own[ei] != own[ej]
    for a, b in ((ei[border], ej[border]), (ej[border], ei[border])):
        ring[a] = 0.5
        other[a] = own[b]
    front = ring < np.inf
    for r in range(1, link_rings):
        nb = (A @ front.astype(np.float64)) > 0
        new = nb & ~(ring < np.inf)
        if not new.any():
            break
        # carry the neighbour's "other" influence outwards
        src = np.flatnonzero(front)
        M = A[new][:, src]
        pick = src[np.asarray(M.argmax(1)).ravel()]
        other[np.flatnonzero(new)] = other[pick]
        ring[new] = r + 0.5
        front = new
    link = (ring < np.inf) & (other >= 0) & (other != own)
    w_own = 0.5 + 0.5 * (ring[link] - 0.5) / max(link_rings, 1)
    joints[link, 1] = other[link]
    weights[link, 0] = w_own
    weights[link, 1] = 1.0 - w_own
    joints[~link, 1:] = joints[~link, :1]
    joints[link, 2:] = joints[link, :1]
    return joints, weights, part
