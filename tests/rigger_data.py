"""Rigger test data, cached per test session: the synthetic capture (real sensor + segmenter
pipeline), models built from it, and the ground-truth body part of every model vertex."""
from __future__ import annotations

import functools

import numpy as np
from scipy.spatial import cKDTree

from bodycast.cli.bench_rigger import synthetic_capture

# Body parts: 0 head/neck, 1 torso, 2/3 upper arm L/R, 4/5 forearm, 6/7 hand, 8/9 thigh,
# 10/11 shin, 12/13 foot. PART_OF_INFLUENCE: the part each skin influence (Kinect joint) moves.
PART_NAMES = ("head", "torso", "upperarm.L", "upperarm.R", "forearm.L", "forearm.R", "hand.L", "hand.R",
              "thigh.L", "thigh.R", "shin.L", "shin.R", "foot.L", "foot.R")
PART_OF_INFLUENCE = np.array([1, 1, 0, 0, 2, 4, 6, 6, 3, 5, 7, 7, 8, 10, 12, 12, 9, 11, 13, 13, 1, 6, 6, 7, 7])


def capture(imperfections: bool = False):
    """(capture field map, truth vertices (N, 3), truth faces (F, 3)) — see bench_rigger."""
    return synthetic_capture(imperfections)


@functools.lru_cache(maxsize=4)
def model(method: str = "skin", imperfections: bool = False):
    from services.rigger.build import Params, build_model
    cap, _, _ = capture(imperfections)
    return build_model(cap, Params(method=method))


def _mh_part(bone: str) -> int:
    s = 0 if bone.endswith(".L") else 1
    b = bone.split(".")[0]
    for prefix, p in (("upperarm", 2), ("lowerarm", 4), ("wrist", 6), ("metacarpal", 6), ("finger", 6),
                      ("upperleg", 8), ("lowerleg", 10), ("foot", 12), ("toe", 12)):
        if b.startswith(prefix):
            return p + s
    if b.startswith(("spine", "pelvis", "root", "breast", "clavicle", "shoulder")):
        return 1
    return 0  # neck, head, face


@functools.lru_cache(maxsize=1)
def truth_parts() -> np.ndarray:
    """(13380,) body part of each ground-truth vertex from the MakeHuman skin weights; -1 where
    no part holds 90 % of the vertex's weight (near joints)."""
    from bodycast import makehuman
    p = makehuman.load()
    partof = np.array([_mh_part(n) for n in p.bone_names])
    acc = np.zeros((len(p.skin_joints), len(PART_NAMES)))
    rows = np.arange(len(acc))
    for k in range(p.skin_joints.shape[1]):
        np.add.at(acc, (rows, partof[p.skin_joints[:, k]]), p.skin_weights[:, k])
    return np.where(acc.max(1) >= 0.9 * acc.sum(1), acc.argmax(1), -1)


def vertex_truth_parts(V: np.ndarray, imperfections: bool = False) -> np.ndarray:
    """Ground-truth body part of each model vertex: that of the nearest truth vertex."""
    _, gv, _ = capture(imperfections)
    _, j = cKDTree(gv).query(np.asarray(V, np.float64))
    return truth_parts()[j]
