"""Rotations: quaternions, rotation matrices, rotation vectors and dual quaternions, in one place.

Conventions (every function, unless its name says otherwise):

* quaternions are ``(..., 4)`` float64 **(x, y, z, w)**, like the Kinect SDK, scipy and the wire
  formats; the few ``*_wxyz`` functions (dual quaternion skinning) take and give (w, x, y, z);
* products are Hamilton products (``qmul(a, b)`` rotates by ``b`` first, then by ``a``);
* rotation matrices are ``(..., 3, 3)`` float64 acting on column vectors (``v' = R @ v``), their
  columns the rotated X, Y, Z axes;
* rotation vectors are axis * angle in radians (``*_deg``: degrees).

Everything is vectorised over leading batch dimensions except where a docstring says one vector,
and the ``*1`` functions at the end: one quaternion as a tuple of floats (the skeleton codec's
per-frame paths).
Matrix <-> quaternion and rotation-vector conversions go through scipy where they always did, so
every caller keeps its numbers bit for bit.
"""
from __future__ import annotations

import math

import numpy as np

_CONJ = np.array([-1.0, -1.0, -1.0, 1.0])


# ---------------------------------------------------------------- quaternion algebra (x, y, z, w)
def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (..., 4) xyzw quaternions (broadcast), float64."""
    a, b = np.broadcast_arrays(np.asarray(a, np.float64), np.asarray(b, np.float64))
    ax, ay, az, aw = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bx, by, bz, bw = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    out = np.empty(a.shape, np.float64)
    out[..., 0] = aw * bx + ax * bw + ay * bz - az * by
    out[..., 1] = aw * by - ax * bz + ay * bw + az * bx
    out[..., 2] = aw * bz + ax * by - ay * bx + az * bw
    out[..., 3] = aw * bw - ax * bx - ay * by - az * bz
    return out


def qconj(a: np.ndarray) -> np.ndarray:
    """Conjugate of (..., 4) xyzw quaternions (the inverse rotation for unit ones)."""
    return a * _CONJ


def qrotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """One (3,) vector v rotated by one unit xyzw quaternion q (q v q*), (3,) float64."""
    qv = np.array([v[0], v[1], v[2], 0.0])
    return qmul(qmul(q, qv), qconj(q))[:3]


def qlog_deg(q: np.ndarray) -> np.ndarray:
    """(..., 4) unit xyzw -> (..., 3) rotation vectors in degrees (hemisphere w >= 0, angle <= 180)."""
    q = np.where(q[..., 3:4] < 0, -q, q)
    v = q[..., :3]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    th = 2.0 * np.arctan2(s, q[..., 3:4])
    return np.degrees(np.where(s > 1e-12, v / np.maximum(s, 1e-12) * th, 2.0 * v))


def qexp_deg(w: np.ndarray) -> np.ndarray:
    """(..., 3) rotation vectors in degrees -> (..., 4) unit xyzw quaternions."""
    w = np.radians(w)
    th = np.linalg.norm(w, axis=-1, keepdims=True)
    s = np.where(th > 1e-12, np.sin(th / 2) / np.maximum(th, 1e-12), 0.5)
    return np.concatenate([w * s, np.cos(th / 2)], -1)


def rotation_error_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(...) angle in degrees between (..., 4) xyzw quaternions a and b (normalised here; q and
    -q are the same rotation)."""
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(2 * np.arccos(np.clip(np.abs((a * b).sum(-1)), 0.0, 1.0)))


def shortest_arc(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(4,) unit xyzw quaternion of the smallest rotation taking one direction u (3,) to one
    direction v (3,) (any length; opposite directions: 180 degrees about an axis perpendicular
    to u, the one from u x X, or u x Y when u is along X)."""
    u = u / (np.linalg.norm(u) or 1.0)
    v = v / (np.linalg.norm(v) or 1.0)
    c = float(np.dot(u, v))
    if c < -0.999999:  # opposite: any axis perpendicular to u
        axis = np.cross(u, [1.0, 0, 0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(u, [0, 1.0, 0])
        axis /= np.linalg.norm(axis)
        return np.array([*axis, 0.0])
    q = np.array([*np.cross(u, v), 1.0 + c])
    return q / np.linalg.norm(q)


# ---------------------------------------------------------------- matrices, rotation vectors
def quat_to_mat(q_xyzw: np.ndarray) -> np.ndarray:
    """(..., 4) xyzw (normalised here; a zero quaternion gives the identity) -> (..., 3, 3) float64."""
    q = np.asarray(q_xyzw, np.float64)
    q = q / np.maximum(np.linalg.norm(q, axis=-1, keepdims=True), 1e-9)
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
                     np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
                     np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], -2)


def mat_to_quat(R: np.ndarray, positive_w: bool = True) -> np.ndarray:
    """(..., 3, 3) rotations -> (..., 4) float64 unit xyzw quaternions (scipy). ``positive_w``:
    pick the sign with w >= 0 (deterministic); False keeps scipy's choice."""
    from scipy.spatial.transform import Rotation
    R = np.asarray(R)
    shp = R.shape[:-2]
    q = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat()
    if positive_w:
        q[q[:, 3] < 0] *= -1
    return q.reshape(*shp, 4)


def axis_angle_to_mat(axis: np.ndarray, ang: np.ndarray) -> np.ndarray:
    """Unit axis (..., 3), angle (...) radians -> (..., 3, 3) float64 rotation (Rodrigues' formula,
    written out: no scipy, cheap on large batches)."""
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    c, s = np.cos(ang), np.sin(ang)
    C = 1 - c
    out = np.empty((*np.shape(c), 3, 3))
    out[..., 0, 0] = c + x * x * C
    out[..., 0, 1] = x * y * C - z * s
    out[..., 0, 2] = x * z * C + y * s
    out[..., 1, 0] = y * x * C + z * s
    out[..., 1, 1] = c + y * y * C
    out[..., 1, 2] = y * z * C - x * s
    out[..., 2, 0] = z * x * C - y * s
    out[..., 2, 1] = z * y * C + x * s
    out[..., 2, 2] = c + z * z * C
    return out


def rotvec_to_mat(r: np.ndarray) -> np.ndarray:
    """(..., 3) rotation vectors (radians) -> (..., 3, 3) float64 (scipy)."""
    from scipy.spatial.transform import Rotation
    return Rotation.from_rotvec(np.asarray(r, np.float64)).as_matrix()


def mat_to_rotvec(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations -> (..., 3) float64 rotation vectors, radians, angle <= pi (scipy)."""
    from scipy.spatial.transform import Rotation
    return Rotation.from_matrix(R).as_rotvec()


# ---------------------------------------------------------------- (w, x, y, z) and dual quaternions
def xyzw_to_wxyz(q: np.ndarray) -> np.ndarray:
    """(..., 4) x, y, z, w -> (..., 4) w, x, y, z (a copy)."""
    return np.concatenate([q[..., 3:], q[..., :3]], -1)


def wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    """(..., 4) w, x, y, z -> (..., 4) x, y, z, w (a copy)."""
    return np.concatenate([q[..., 1:], q[..., :1]], -1)


def qmul_wxyz(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (..., 4) wxyz quaternions, float64 (:func:`qmul` in the other order)."""
    return xyzw_to_wxyz(qmul(wxyz_to_xyzw(a), wxyz_to_xyzw(b)))


def mat_to_quat_wxyz(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations -> (..., 4) float64 unit quaternions (w, x, y, z), w >= 0."""
    return xyzw_to_wxyz(mat_to_quat(R))


def dual_quats_wxyz(mats: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(B, 4, 4) rigid transforms -> real (B, 4) and dual (B, 4) float64 unit dual quaternions,
    both (w, x, y, z); real parts with w >= 0, dual part ``0.5 * (0, t) * real``."""
    mats = np.asarray(mats)
    q = mat_to_quat_wxyz(mats[:, :3, :3])
    t = mats[:, :3, 3]
    tq = np.concatenate([np.zeros((len(t), 1)), t], 1)
    d = 0.5 * qmul_wxyz(tq, q)
    return q, d


# ---------------------------------------------------------------- one quaternion at a time (tuples)
# The skeleton codec's per-frame paths are plain Python on one xyzw tuple at a time: on 25 joints,
# numpy's per-call overhead, and above all the cost of bringing its code back into the caches when
# a process wakes for each frame, outweighs its speed (measured: a cold numpy version took ~2x
# longer per frame; `bodycast bench latency`). These are the same formulas as the array functions
# above, on floats; the codec's output depends on their exact arithmetic (its payloads are checked
# byte for byte in tests/test_skelcodec.py), so change them only with a new wire format.
_DEG2 = 2.0 * 180.0 / math.pi
_RAD = math.pi / 180.0


def qmul1(a: tuple, b: tuple) -> tuple[float, float, float, float]:
    """Hamilton product of two xyzw tuples (:func:`qmul`)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def qlog_deg1(x: float, y: float, z: float, w: float) -> tuple[float, float, float]:
    """One unit xyzw quaternion -> its rotation vector in degrees, hemisphere w >= 0 (:func:`qlog_deg`)."""
    if w < 0:
        x, y, z, w = -x, -y, -z, -w
    s = math.sqrt(x * x + y * y + z * z)
    f = _DEG2 * math.atan2(s, w) / s if s > 1e-12 else _DEG2
    return x * f, y * f, z * f


def qexp_deg1(rx: float, ry: float, rz: float) -> tuple[float, float, float, float]:
    """One rotation vector in degrees -> unit xyzw tuple (:func:`qexp_deg`)."""
    wx, wy, wz = rx * _RAD, ry * _RAD, rz * _RAD
    h = math.sqrt(wx * wx + wy * wy + wz * wz) * 0.5  # half angle
    s = math.sin(h) / (2.0 * h) if h > 5e-13 else 0.5
    return wx * s, wy * s, wz * s, math.cos(h)


def y_axis1(q: tuple) -> tuple[float, float, float]:
    """+Y axis of the rotation of one unit xyzw tuple (the second column of :func:`quat_to_mat`)."""
    x, y, z, w = q
    return 2 * (x * y - z * w), 1 - 2 * (x * x + z * z), 2 * (y * z + x * w)


def shortest_arc1(ax: float, ay: float, az: float,
                  bx: float, by: float, bz: float) -> tuple[float, float, float, float]:
    """xyzw tuple of the smallest rotation taking unit direction a onto unit direction b
    (:func:`shortest_arc`; opposite directions: a half turn about X x a, or Y x a when a is near
    X: the codec's choice, part of its wire format)."""
    d = ax * bx + ay * by + az * bz
    if d < -1.0 + 1e-12:  # half turn about an axis perpendicular to a
        cx, cy, cz = (0.0, -az, ay) if abs(ax) < 0.9 else (az, 0.0, -ax)
        m = math.sqrt(cx * cx + cy * cy + cz * cz)
        return (cx / m, cy / m, cz / m, 0.0)
    cx, cy, cz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    w = 1.0 + d
    m = math.sqrt(cx * cx + cy * cy + cz * cz + w * w)
    return (cx / m, cy / m, cz / m, w / m)
