"""Skeleton wire codec (net.skeleton payloads), format 2: one tracked body per frame, positions on
the body-centred cubic lattice, orientations reduced to what the positions do not already say,
predicted from the previous frame of the same body, range-coded with adaptive models, a keyframe
every N frames.

Used by the streamer (:class:`Encoder`) and every receiver (:class:`Decoder`); the errors of a
decoded frame against its input are measured by :mod:`bodycast.skelmetrics`.

Quantization (the only loss)
----------------------------
* Positions: each joint is rounded to the nearest point of the body-centred cubic (BCC) lattice
  of cube edge ``a`` (points ``a * i`` and ``a * (i + 1/2)``, i integer vectors: the thinnest
  covering of space by a lattice). It is carried as doubled coordinates ``D = 2 p / a`` (three
  integers of one parity). Max joint error = the covering radius ``a * sqrt(5) / 4``: the
  encoder's ``position_error_m`` (default 1.73 mm, as format 1's 2 mm cube lattice, at 54 %
  of its points per volume).
* Orientations (bodies with orientations), per joint one of three modes, fixed from one
  keyframe to the next:

  - ``masked``: a zero quaternion (Kinect's leaf joints): nothing is sent, it decodes as zeros;
  - ``twist``: the orientation's +Y axis runs along the joint's bone (parent -> joint; the root:
    SpineBase -> SpineMid), which is how the Kinect SDK defines it (measured on the real
    recordings: 0.00 deg on every joint). Its two swing degrees of freedom are then the bone's
    direction, which the receiver has from the decoded positions; only the twist about the bone
    is sent, as an integer ``k`` of ``n`` steps per turn (``n = ceil(180 / rotation_error_deg)``,
    max twist error 180/n deg: 0.87 deg by default). The decoded orientation is
    ``ref_j * (0, sin(t/2), 0, cos(t/2))``, ``t = 2 pi k / n``, where ``ref_j`` is the decoded
    parent orientation carried onto the decoded bone direction by the shortest arc (the root:
    the identity carried from camera +Y; a bone of length zero keeps the parent's frame). So its
    +Y is the decoded bone, exactly as in Kinect's convention; against the float input it
    differs by the twist error and by how far the decoded bone's direction is from the float
    one (position quantization: up to a few degrees on 5 cm hand bones). A joint is ``twist``
    when its input +Y is within ``TWIST_AXIS_DEG`` (0.5 deg) of its input bone;
  - ``full``: any other orientation, the whole rotation: at the keyframe its rotation vector
    ``log(q)`` (degrees) on a cube lattice of step ``s = 2 e / sqrt(3)`` (``e`` =
    rotation_error_deg), integers ``K``, keyframe rotation ``R = exp(K s)``; later frames send
    ``A = round(log(R^-1 q) / s)`` (sign of ``R^-1 q`` chosen so w >= 0: q and -q give the same
    integers), decoded ``q' = R exp(A s)``; max rotation error ``e`` whatever the prediction.

  A twist-mode joint whose input stops following its bone, or a change of the zero mask, forces a
  keyframe (which sets the modes again).

Prediction
----------
Delta frames send integer residuals, lossless on the integers above:

* position: ``R_j = D_j - D_parent(j)`` (the root: ``D_root``), residual ``R_j(t) - R_j(t-1)``
  (a body that moves as a whole costs almost nothing below the root). On the recordings,
  linear extrapolation, smoothing and kinematic (parent-rotation) predictors all did worse:
  Kinect's per-frame joint noise dominates the motion at 30 Hz.
* twist: ``k_j(t) - k_j(t-1)`` wrapped to ``[-(n // 2), n - 1 - n // 2]``; it is relative to the
  parent, so a body turning as a whole moves the root's twist only.
* full: ``A_j(t) - A_j(t-1)``.
* time: ``dt`` in stamp units (1, 10, 100 or 1000 us: the largest dividing the keyframe's stamp;
  a later stamp off that grid forces a keyframe), residual ``dt - previous dt`` (0 after a
  keyframe).

Entropy coding (:mod:`bodycast.bitio`: range coder, integer-only tables)
-----------------------------------------------------------------------
Every residual is coded with a discrete Laplacian whose scale comes from context, so no side
information is sent: per joint and kind an exponential moving average of its recent magnitudes
(``bitio.ctx_update``, reset at each keyframe to a default), mapped to one of
``bitio.N_CLASSES`` classes; a joint's position context also takes 1/4 of its parent's residual
magnitude in the same frame (coded just before it: moving limbs move their children). A BCC
residual ``d`` (3 integers of one parity) is its parity ``b = d_x & 1`` (a binary symbol,
``P(odd) = (2 theta)^3 / ((2 theta)^3 + (1 + theta^2)^3)``) then its three halves
``h = (d - b) / 2``, zigzag-mapped, each from the Laplacian on that parity's sub-lattice
(``theta^2`` per half step; odd halves pair up: ``P ~ theta^(2 floor(u/2))``). This is the
separable Laplacian ``P(d) ~ prod theta^|d_i|`` restricted to the lattice. Keyframes code the
bone offsets with one wide model (mean ``KEY_MEAN`` doubled units), the twists uniformly.

Frame layout (bytes)
--------------------
::

    0      1  high nibble 0xC: format 2 (format 1 frames start with 0xB1: they are refused as
              bad_magic, and format 1 decoders refuse these); low nibble flags: bit0 keyframe,
              bit1 has_orientation, bit2 gone (body left), bit3 zero
    1      1  bits 5-7 body id 0-5; bits 0-4 seq bits 8-12
    2      1  seq bits 0-7 (13-bit sequence per body, wraps at 8192)
    3      .  keyframe: uvarint stamp_us, uvarint tracking_id, uvarint a_um (BCC cube edge, um),
              [uvarint n (twist steps per turn), uvarint s_mdeg (full-mode step)] if has_orientation
              gone:     uvarint stamp_us
    .      .  range-coded stream (keyframes and deltas; absent for gone), symbols in this order:
              keyframe: 2-bit stamp unit; 1 bit "all joints tracked" [else 25 x 2 bits tracking
                        state]; [25 x 1 bit zero mask, then 1 bit "full" per unmasked joint];
                        root D as 3 x 20-bit two's complement; R_j of joints 1..24 (BCC, wide
                        fixed model); [per unmasked joint, index order: twist k uniform over n,
                        or full K x 3 (wide model)]
              delta:    dt residual; 1 bit "tracking state changed" (P = 1/128) [+ 25 x 2 bits];
                        BCC residual of every joint, parents first (TOPO_ORDER); [per unmasked
                        joint, index order: twist residual, or full residual x 3]
    -2     2  CRC: low 16 bits of zlib.crc32 of all preceding bytes, little-endian

A delta frame is decodable only right after frame ``seq - 1`` of the same body: a receiver that
joins late or loses a frame gets ``None`` until the next keyframe (at most ``keyframe_interval``
frames). A frame up to 2048 seqs behind the last decoded one and stamped no later (a late copy
from the second TCP path; :mod:`bodycast.freshness`, the one duplicate rule) is ignored without
disturbing the state. The decoded ``seq`` counts on across the 13-bit wrap as a 16-bit number
(as format 1's was), so receivers' gap counters work unchanged. Source
timestamps travel at microsecond resolution (``stamp_ns`` decodes as a multiple of 1000). Corrupt
input raises :class:`CorruptFrame` with a short ``reason`` for drop counters; :func:`peek` checks
a frame's framing and CRC without decoding it (for what only counts frames: ``bodycast bench
probe``'s passive receiver).

Transport: net.skeleton has a second endpoint (its registry ``alt_port``), so receivers can take
every frame over two TCP connections (``two_paths=True`` in :mod:`bodycast.bus`), and
:func:`bodycast.bus.receiver_hook` gives a receiver's sockets small receive buffers so the scan's
TCP window stays near the path's bandwidth-delay product (see services/streamer/README.md).

Sizes on the real Kinect v2 recordings (``bodycast bench skeleton --input FILE``): 45.9 bytes per
frame mean with orientations (kinectron; keyframes 121 B), 30.2-32.6 positions only
(LabanotationSuite); format 1 gave 72.3 and 35.0-36.6.
"""
from __future__ import annotations

import zlib
from collections import Counter
from dataclasses import dataclass
from math import atan2, cos, isfinite, pi, radians, sin, sqrt

import numpy as np

from . import freshness
from .bitio import (CLASS_OF, MAG_CAP, N_CLASSES, THETA_BITS, TOTAL, BitstreamError, RangeReader, RangeWriter, Table,
                    class_theta, ctx_class, ctx_update, geometric_weights, read_uvarint, signed_table, theta_for_mean,
                    unzigzag, write_uvarint, zigzag)
from .errors import ReasonError
from .rotations import qexp_deg1, qlog_deg1, qmul1, shortest_arc1, y_axis1
from .skeleton import MAX_BODIES, N_JOINTS, PARENTS, TOPO_ORDER

FORMAT = 2
MAGIC_NIBBLE = 0xC
SEQ_BITS = 13
SEQ_MOD = 1 << SEQ_BITS
STALE_WINDOW = 2048  # a frame up to this many seqs behind the last decoded one is a late copy
FLAG_KEY, FLAG_ORIENT, FLAG_GONE = 1, 2, 4
ROOT_BITS = 20
TWIST_AXIS_DEG = 0.5  # a joint is twist-mode when its input +Y is this close to its input bone
ESC = 64  # zigzag values at or past this escape to Elias gamma
UNITS_US = (1, 10, 100, 1000)
MASKED, TWIST, FULL = 0, 1, 2
_PAR = [int(p) for p in PARENTS]
_TOPO = list(TOPO_ORDER)
_STATE2 = [2] * N_JOINTS
_COS_TWIST = cos(radians(TWIST_AXIS_DEG))
_MAG16_CAP = MAG_CAP << 4
# context defaults after a keyframe (16 x mean magnitude): positions in doubled lattice units
_A_POS, _A_TWIST, _A_FULL, _A_DT = 64, 32, 32, 16


class CorruptFrame(ReasonError):
    """A payload that is not a valid skeleton frame. ``reason``: a drop-counter key
    (truncated, bad_magic, bad_crc, bad_body_id, bad_bitstream)."""


# ---------------------------------------------------------------- models (integer tables)
def _bcc_tables(theta_q: int, esc: int) -> tuple[Table, Table, Table]:
    """(parity, even halves, odd halves) tables of the separable Laplacian theta**|d_i| on the
    BCC lattice in doubled coordinates (see the module docstring)."""
    one = 1 << THETA_BITS
    even1 = one * one + theta_q * theta_q  # (1 + theta^2), scaled by one^2
    odd1 = 2 * theta_q * one  # 2 theta, scaled by one^2
    parity = Table.from_weights([even1 ** 3, odd1 ** 3])
    t2 = (theta_q * theta_q) >> THETA_BITS
    even = signed_table(t2, esc)
    g = geometric_weights(t2, esc // 2 + 2)
    w = [g[u >> 1] for u in range(esc)]
    tail = (2 * g[esc // 2] << THETA_BITS) // max(1, one - t2)
    w.append(max(tail, sum(w) >> 10))
    return parity, even, Table.from_weights(w, esc)


_SIGNED = [signed_table(class_theta(c), ESC) for c in range(N_CLASSES)]
_BCC = [_bcc_tables(class_theta(c), ESC) for c in range(N_CLASSES)]
# keyframe bone offsets (2-35 cm per component: up to ~230 doubled units at 1.73 mm): one wide
# model (its mean chosen on the recordings: 48 gave the smallest keyframes)
KEY_MEAN, KEY_ESC = 48, 512
_KEY_BCC = _bcc_tables(theta_for_mean(KEY_MEAN, 1), KEY_ESC)
_KEY_SIGNED = _SIGNED[N_CLASSES - 1]
_CHANGED = Table([TOTAL - 128, 128])  # "tracking state changed": P = 1/128
_TWIST_TABLES: dict = {}


def _twist_model(n: int) -> tuple[Table, list]:
    """(uniform table over n twist steps, [(sin(t/2), cos(t/2)) for each step])."""
    m = _TWIST_TABLES.get(n)
    if m is None:
        m = (Table.uniform(n), [(sin(pi * k / n), cos(pi * k / n)) for k in range(n)])
        _TWIST_TABLES[n] = m
    return m


# ---------------------------------------------------------------- joint frames
# The per-frame paths below are plain Python on lists of ints and floats, one xyzw tuple at a
# time (bodycast.rotations' ``*1`` functions say why).

def _ref(D: list, j: int, parent_q) -> tuple:
    """Reference frame of joint j's twist: ``parent_q`` (identity for the root) carried by the
    shortest arc from its +Y onto the bone of j in the doubled lattice coordinates ``D``."""
    p = _PAR[j]
    i, k = (3 * j, 3 * p) if p >= 0 else (3, 0)  # the root's bone: SpineBase -> SpineMid
    bx, by, bz = D[i] - D[k], D[i + 1] - D[k + 1], D[i + 2] - D[k + 2]
    if not (bx or by or bz):
        return parent_q
    n = sqrt(bx * bx + by * by + bz * bz)
    return qmul1(shortest_arc1(*y_axis1(parent_q), bx / n, by / n, bz / n), parent_q)


def _twisted(ref: tuple, s: float, c: float) -> tuple:
    """``ref * (0, s, 0, c)``: the frame ``ref`` turned about its +Y (s, c = sin, cos of half the twist)."""
    rx, ry, rz, rw = ref
    return (rx * c - rz * s, ry * c + rw * s, rz * c + rx * s, rw * c - ry * s)


_IDENTITY = (0.0, 0.0, 0.0, 1.0)
_NEEDED: dict = {}


def _needed(modes) -> tuple:
    """Joints whose frame must be computed, parents first: every unmasked joint and its
    ancestors (Kinect's masked leaves are skipped)."""
    key = tuple(modes)
    out = _NEEDED.get(key)
    if out is None:
        need = set()
        for j in range(N_JOINTS):
            if modes[j] != MASKED:
                while j >= 0 and j not in need:
                    need.add(j)
                    j = _PAR[j]
        out = _NEEDED[key] = tuple(j for j in _TOPO if j in need)
    return out


# ---------------------------------------------------------------- lattice and input checks
def _lattice(flat: list, a: float) -> list:
    """75 joint coordinates (metres, joint-major) -> 75 doubled BCC coordinates; raises ValueError."""
    D = [0] * (3 * N_JOINTS)
    inv = 1.0 / a
    for i in range(0, 3 * N_JOINTS, 3):
        x, y, z = flat[i] * inv, flat[i + 1] * inv, flat[i + 2] * inv
        if not (isfinite(x) and isfinite(y) and isfinite(z)):
            raise ValueError("non-finite joint positions")
        ix, iy, iz = round(x), round(y), round(z)  # the cube lattice a Z^3 ...
        fx, fy, fz = int(x // 1), int(y // 1), int(z // 1)  # ... and its shifted copy a (Z^3 + 1/2)
        ux, uy, uz = x - ix, y - iy, z - iz
        vx, vy, vz = x - fx - 0.5, y - fy - 0.5, z - fz - 0.5
        ea = ux * ux + uy * uy + uz * uz
        eb = vx * vx + vy * vy + vz * vz
        if ea <= eb:
            D[i], D[i + 1], D[i + 2] = 2 * ix, 2 * iy, 2 * iz
        else:
            D[i], D[i + 1], D[i + 2] = 2 * fx + 1, 2 * fy + 1, 2 * fz + 1
    lim = 1 << (ROOT_BITS - 1)
    if max(abs(D[0]), abs(D[1]), abs(D[2])) >= lim or max(map(abs, D)) >= 1 << 26:
        raise ValueError("joint positions out of the codec's range")
    return D


def _orientations(body: dict, pos_m: list) -> tuple[list, tuple, tuple]:
    """body orientation_xyzw -> (25 unit xyzw tuples or None, mask: True = norm < 0.5, not coded,
    twistable: True where the input +Y is within TWIST_AXIS_DEG of the input bone)."""
    flat = np.asarray(body["orientation_xyzw"], np.float64).reshape(N_JOINTS * 4).tolist()
    q, mask, twistable = [], [], []
    for j in range(N_JOINTS):
        x, y, z, w = flat[4 * j:4 * j + 4]
        n = sqrt(x * x + y * y + z * z + w * w)
        if not isfinite(n):
            raise ValueError("non-finite joint orientations")
        if n < 0.5:
            q.append(None)
            mask.append(True)
            twistable.append(False)
            continue
        qj = (x / n, y / n, z / n, w / n)
        q.append(qj)
        mask.append(False)
        p = _PAR[j]
        i, k = (3 * j, 3 * p) if p >= 0 else (3, 0)
        bx, by, bz = pos_m[i] - pos_m[k], pos_m[i + 1] - pos_m[k + 1], pos_m[i + 2] - pos_m[k + 2]
        bn = sqrt(bx * bx + by * by + bz * bz)
        ax, ay, az = y_axis1(qj)
        twistable.append(bn > 1e-6 and (ax * bx + ay * by + az * bz) >= _COS_TWIST * bn)
    return q, tuple(mask), tuple(twistable)


# ---------------------------------------------------------------- position contexts
def _position_tables(ctx: list, now: list, j: int) -> tuple[Table, Table, Table]:
    """BCC tables of joint j's position residual: its context ``ctx[j]`` (own history) moved 1/4
    of the way to its parent's residual magnitude in this frame, ``now[parent]`` (coded just before)."""
    a = ctx[j]
    p = _PAR[j]
    return _BCC[CLASS_OF[a + ((now[p] - a) >> 2) if p >= 0 else a]]


def _position_seen(ctx: list, now: list, j: int, dx: int, dy: int, dz: int) -> None:
    """After joint j's residual (dx, dy, dz): its magnitude (16x the mean of the three, capped
    as :func:`bodycast.bitio.ctx_update` caps it) into ``now[j]`` for its children, and its context
    updated."""
    m16 = ((abs(dx) + abs(dy) + abs(dz)) << 4) // 3
    now[j] = m16 if m16 < _MAG16_CAP else _MAG16_CAP
    ctx[j] = ctx_update(ctx[j], m16)


# ---------------------------------------------------------------- BCC residual coding
def _put_bcc(rw: RangeWriter, tables, dx: int, dy: int, dz: int) -> None:
    parity, even, odd = tables
    b = dx & 1
    rw.put(parity, b)
    t = odd if b else even
    for v in (dx, dy, dz):
        h = (v - b) >> 1
        rw.value(t, 2 * h if h >= 0 else -2 * h - 1)


def _get_bcc(rr: RangeReader, tables) -> tuple[int, int, int]:
    parity, even, odd = tables
    b = rr.get(parity)
    t = odd if b else even
    return (2 * unzigzag(rr.value(t)) + b, 2 * unzigzag(rr.value(t)) + b, 2 * unzigzag(rr.value(t)) + b)


# ---------------------------------------------------------------- encoder
@dataclass
class _EncState:
    tracking_id: int
    has_orientation: bool
    seq: int
    since_key: int
    stamp_us: int
    unit: int  # stamp unit, us
    dt: int  # previous dt in units (0 after a keyframe)
    R: list  # 75 ints: parent-relative doubled lattice coordinates (root: absolute)
    state: list  # 25 tracking states
    mask: tuple | None  # 25 bools, True = zero quaternion (not coded)
    modes: list | None  # 25 of MASKED / TWIST / FULL
    k: list | None  # 25 twist steps (twist joints)
    Rinv: list | None  # per full joint: inverse keyframe rotation (xyzw tuple)
    A: list | None  # 75 ints: full joints' rotation integers relative to their keyframe rotation
    ctx: list  # contexts: 25 positions, 25 orientations, 1 dt


def _stamp_unit(stamp_us: int) -> int:
    """Index into UNITS_US of the largest unit dividing the stamp."""
    for u in (3, 2, 1):
        if stamp_us % UNITS_US[u] == 0:
            return u
    return 0


class Encoder:
    """Skeleton frames of up to 6 bodies -> payload bytes (one body per payload).

    ``keyframe_interval``: frames between keyframes of a body (a receiver that joins or loses a
    frame resynchronises within that many frames). ``position_error_m``: max joint position error
    (the BCC lattice's covering radius; default 1.73 mm). ``rotation_error_deg``: max twist error
    of twist-mode joints and max rotation error of full-mode ones (default 0.87 deg).
    ``derive_swing``: False sends every orientation whole (``full`` mode), for sources whose
    orientations should survive exactly rather than follow the decoded bones.
    """

    def __init__(self, keyframe_interval: int = 30, position_error_m: float = 0.00173, rotation_error_deg: float = 0.87,
                 derive_swing: bool = True):
        if keyframe_interval < 1:
            raise ValueError("keyframe_interval must be >= 1")
        if not 1e-5 <= position_error_m <= 1.0:
            raise ValueError("position_error_m must be in 1e-5..1 m")
        if not 0.05 <= rotation_error_deg <= 90:
            raise ValueError("rotation_error_deg must be in 0.05..90")
        self.keyframe_interval = int(keyframe_interval)
        self.a_um = max(1, int(4.0 * position_error_m / sqrt(5.0) * 1e6))  # covering radius a sqrt(5)/4 <= error
        self.twist_steps = int(-(-180.0 // rotation_error_deg))  # 180 / n <= error
        self.rot_step_mdeg = max(1, int(2.0 * rotation_error_deg / sqrt(3.0) * 1000))
        self._a = self.a_um * 1e-6
        self._half = self._a / 2.0
        self._rot_step = self.rot_step_mdeg * 1e-3
        self.derive_swing = bool(derive_swing)
        self._bodies: dict[int, _EncState] = {}
        self._force: set[int] = set()
        self._seq: dict[int, int] = {}
        #: set to a list to see each delta frame's residuals, [(stream key, integer), ...]
        #: (``bodycast bench skeleton`` takes their zero-order entropy); None: not recorded
        self.residuals: list | None = None

    @property
    def max_position_error_m(self) -> float:
        """The lattice's covering radius (the max joint error)."""
        return self._a * sqrt(5.0) / 4.0

    @property
    def max_twist_error_deg(self) -> float:
        return 180.0 / self.twist_steps

    # public ------------------------------------------------------
    def force_keyframe(self, body_id: int | None = None) -> None:
        """Make the next frame of ``body_id`` (all bodies when None) a keyframe."""
        self._force.update(range(MAX_BODIES) if body_id is None else [int(body_id)])

    def encode(self, body: dict, stamp_ns: int) -> bytes:
        """One body (body.json fields: body_number, tracking_id, position_m (25, 3) float32 metres,
        orientation_xyzw (25, 4), tracking_state (25,) uint8, has_orientation) -> payload bytes."""
        bid = int(body.get("body_number", 0))
        if not 0 <= bid < MAX_BODIES:
            raise ValueError(f"body_number {bid} outside 0..{MAX_BODIES - 1}")
        pos = np.asarray(body["position_m"], np.float64).reshape(N_JOINTS * 3).tolist()
        D = _lattice(pos, self._a)
        has_or = bool(body.get("has_orientation", False))
        ts = body.get("tracking_state")
        state = _STATE2 if ts is None else np.asarray(ts, np.uint8).reshape(N_JOINTS).tolist()
        if max(state) > 2:
            raise ValueError("tracking_state outside 0..2")
        tid = int(body.get("tracking_id", 0))
        if tid < 0:
            raise ValueError("negative tracking_id")
        stamp_us = int(stamp_ns) // 1000
        if stamp_us < 0:
            raise ValueError("negative stamp")
        q = mask = twistable = None
        if has_or:
            q, mask, twistable = _orientations(body, pos)
            if not self.derive_swing:
                twistable = (False,) * N_JOINTS
        st = self._bodies.get(bid)
        seq = (self._seq.get(bid, -1) + 1) % SEQ_MOD
        self._seq[bid] = seq
        key = (st is None or bid in self._force or st.since_key + 1 >= self.keyframe_interval
               or st.tracking_id != tid or st.has_orientation != has_or
               or stamp_us < st.stamp_us or (stamp_us - st.stamp_us) % UNITS_US[st.unit]
               or abs((stamp_us - st.stamp_us) // UNITS_US[st.unit] - st.dt) >= 1 << 28  # an escape's range
               or (has_or and (st.mask != mask or any(m == TWIST and not t for m, t in zip(st.modes, twistable)))))
        self._force.discard(bid)
        if key:
            return self._keyframe(bid, seq, tid, stamp_us, D, state, has_or, q, mask, twistable)
        return self._delta(st, bid, seq, stamp_us, D, state, q)

    def gone(self, body_id: int, stamp_ns: int) -> bytes:
        """A frame telling receivers that body ``body_id`` is no longer tracked."""
        bid = int(body_id)
        self._bodies.pop(bid, None)
        seq = (self._seq.get(bid, -1) + 1) % SEQ_MOD
        self._seq[bid] = seq
        out = _header(FLAG_GONE, bid, seq)
        write_uvarint(int(stamp_ns) // 1000, out)
        return _finish(out)

    def encode_all(self, bodies: list[dict], stamp_ns: int) -> list[bytes]:
        """Payloads for one capture instant: each body, then a gone frame for every body that was
        tracked at the previous call and is missing now."""
        out = [self.encode(b, stamp_ns) for b in bodies]
        now = {int(b.get("body_number", 0)) for b in bodies}
        for bid in sorted(set(self._bodies) - now):
            out.append(self.gone(bid, stamp_ns))
        return out

    # internals ---------------------------------------------------
    def _keyframe(self, bid, seq, tid, stamp_us, D, state, has_or, q, mask, twistable) -> bytes:
        out = _header(FLAG_KEY | (FLAG_ORIENT if has_or else 0), bid, seq)
        write_uvarint(stamp_us, out)
        write_uvarint(tid, out)
        write_uvarint(self.a_um, out)
        rw = RangeWriter()
        unit = _stamp_unit(stamp_us)
        rw.bits(unit, 2)
        if state == _STATE2:
            rw.bits(1, 1)
        else:
            rw.bits(0, 1)
            for s in state:
                rw.bits(s, 2)
        modes = k = Rinv = A = None
        if has_or:
            write_uvarint(self.twist_steps, out)
            write_uvarint(self.rot_step_mdeg, out)
            for mk in mask:
                rw.bits(1 if mk else 0, 1)
            modes = [MASKED if mask[j] else TWIST if twistable[j] else FULL for j in range(N_JOINTS)]
            for m in modes:
                if m != MASKED:
                    rw.bits(1 if m == FULL else 0, 1)
        R = _relative(D)
        rlim = (1 << ROOT_BITS) - 1
        for c in range(3):
            rw.bits(R[c] & rlim, ROOT_BITS)  # two's complement
        for i in range(3, 3 * N_JOINTS, 3):
            _put_bcc(rw, _KEY_BCC, R[i], R[i + 1], R[i + 2])
        if has_or:
            n = self.twist_steps
            utab, _ = _twist_model(n)
            k = [0] * N_JOINTS
            Rinv = [None] * N_JOINTS
            A = [0] * (3 * N_JOINTS)
            rs = self._rot_step
            self._frames(D, modes, q, k, Rinv, A, key=True)  # fills k: the twists against the decoded frames
            for j in range(N_JOINTS):
                if modes[j] == TWIST:
                    rw.put(utab, k[j])
                elif modes[j] == FULL:
                    K = [round(c / rs) for c in qlog_deg1(*q[j])]
                    for v in K:
                        rw.value(_KEY_SIGNED, zigzag(v))
                    rx, ry, rz, rw_ = qexp_deg1(K[0] * rs, K[1] * rs, K[2] * rs)
                    Rinv[j] = (-rx, -ry, -rz, rw_)
        self._bodies[bid] = _EncState(tid, has_or, seq, 0, stamp_us, unit, 0, R, list(state), mask, modes, k, Rinv, A,
                                      [_A_POS] * N_JOINTS + [_A_FULL if has_or and modes[j] == FULL else _A_TWIST
                                                              for j in range(N_JOINTS)] + [_A_DT])
        return _finish(out, rw)

    def _frames(self, D, modes, q, k, Rinv, A, key: bool):
        """Decoded orientation of every needed joint, parents first (what the decoder will
        compute), and the twist steps ``k`` of twist joints measured against them (written into
        ``k``). Full joints: at a keyframe their rotation's lattice value ``exp(K s)``, later the
        keyframe rotation times ``exp(A s)`` (``Rinv`` holds the keyframe rotations' inverses)."""
        n = self.twist_steps
        _, sc = _twist_model(n)
        turn = n / (2.0 * pi)
        rs = self._rot_step
        frame = [None] * N_JOINTS
        for j in _needed(modes):
            p = _PAR[j]
            ref = _ref(D, j, frame[p] if p >= 0 else _IDENTITY)
            m = modes[j]
            if m == TWIST:
                rx, ry, rz, rw = ref
                x, y, z, w = q[j]
                # r = conj(ref) * q: its twist about local +Y is 2 atan2(r_y, r_w)
                r_y = rw * y + rx * z - ry * w - rz * x
                r_w = rw * w + rx * x + ry * y + rz * z
                kj = round(2.0 * atan2(r_y, r_w) * turn) % n
                k[j] = kj
                frame[j] = _twisted(ref, *sc[kj])
            elif m == FULL:
                if key:
                    K = [round(v / rs) for v in qlog_deg1(*q[j])]
                    frame[j] = qexp_deg1(K[0] * rs, K[1] * rs, K[2] * rs)
                else:
                    i = 3 * j
                    Rk = (-Rinv[j][0], -Rinv[j][1], -Rinv[j][2], Rinv[j][3])
                    frame[j] = qmul1(Rk, qexp_deg1(A[i] * rs, A[i + 1] * rs, A[i + 2] * rs))
            else:
                frame[j] = ref
        return frame

    def _delta(self, st: _EncState, bid, seq, stamp_us, D, state, q) -> bytes:
        out = _header(FLAG_ORIENT if st.has_orientation else 0, bid, seq)
        rw = RangeWriter()
        ctx = list(st.ctx)  # committed with the rest of the state at the end
        trace = self.residuals
        dt = (stamp_us - st.stamp_us) // UNITS_US[st.unit]
        v = dt - st.dt
        rw.value(_SIGNED[ctx_class(ctx[50])], zigzag(v))
        ctx[50] = ctx_update(ctx[50], abs(v) << 4)
        if trace is not None:
            trace.clear()
            trace.append(("dt", v))
        if state == st.state:
            rw.put(_CHANGED, 0)
        else:
            rw.put(_CHANGED, 1)
            for s in state:
                rw.bits(s, 2)
        R = _relative(D)
        Ro = st.R
        now = [0] * N_JOINTS  # this frame's magnitudes (16x), parents first
        syms = rw.syms
        for j in _TOPO:
            i = 3 * j
            dx, dy, dz = R[i] - Ro[i], R[i + 1] - Ro[i + 1], R[i + 2] - Ro[i + 2]
            parity, even, odd = _position_tables(ctx, now, j)
            b = dx & 1
            syms.append((parity.freq[b], parity.cum[b]))
            t = odd if b else even
            for c, v in enumerate((dx, dy, dz)):
                h = (v - b) >> 1
                m = 2 * h if h >= 0 else -2 * h - 1
                if m < ESC:
                    syms.append((t.freq[m], t.cum[m]))
                else:
                    rw.value(t, m)
                if trace is not None:
                    trace.append((("pos", j, c, b), h))
            if trace is not None:
                trace.append((("parity", j), b))
            _position_seen(ctx, now, j, dx, dy, dz)
        if st.has_orientation:
            n = self.twist_steps
            half = n // 2
            rs = self._rot_step
            # full joints: this frame's rotation integers first (children's references use them)
            A = list(st.A)
            for j in range(N_JOINTS):
                if st.modes[j] == FULL:
                    rx, ry, rz = qlog_deg1(*qmul1(st.Rinv[j], q[j]))  # keyframe rotation^-1 * q
                    i = 3 * j
                    A[i], A[i + 1], A[i + 2] = round(rx / rs), round(ry / rs), round(rz / rs)
            k_old = st.k
            k = list(k_old)
            self._frames(D, st.modes, q, k, st.Rinv, A, key=False)
            for j in range(N_JOINTS):
                m = st.modes[j]
                c = 25 + j
                if m == TWIST:
                    r = (k[j] - k_old[j] + half) % n - half  # wrapped to [-n/2, n/2)
                    rw.value(_SIGNED[ctx_class(ctx[c])], zigzag(r))
                    ctx[c] = ctx_update(ctx[c], abs(r) << 4)
                    if trace is not None:
                        trace.append((("twist", j), r))
                elif m == FULL:
                    i = 3 * j
                    mag = 0
                    for a in range(i, i + 3):
                        r = A[a] - st.A[a]
                        rw.value(_SIGNED[ctx_class(ctx[c])], zigzag(r))
                        mag += abs(r)
                        if trace is not None:
                            trace.append((("full", j, a - i), r))
                    ctx[c] = ctx_update(ctx[c], (mag << 4) // 3)
        payload = _finish(out, rw)
        if st.has_orientation:
            st.k, st.A = k, A
        st.seq, st.since_key, st.dt, st.stamp_us = seq, st.since_key + 1, dt, stamp_us
        st.R, st.ctx, st.state = R, ctx, list(state)
        return payload


def _relative(D: list) -> list:
    """Absolute doubled coordinates -> parent-relative (the root absolute)."""
    R = list(D)
    for j in range(1, N_JOINTS):
        i, k = 3 * j, 3 * _PAR[j]
        R[i], R[i + 1], R[i + 2] = D[i] - D[k], D[i + 1] - D[k + 1], D[i + 2] - D[k + 2]
    return R


def _absolute(R: list) -> list:
    D = list(R)
    for j in _TOPO:
        p = _PAR[j]
        if p >= 0:
            i, k = 3 * j, 3 * p
            D[i], D[i + 1], D[i + 2] = R[i] + D[k], R[i + 1] + D[k + 1], R[i + 2] + D[k + 2]
    return D


def _header(flags: int, bid: int, seq: int) -> bytearray:
    return bytearray([(MAGIC_NIBBLE << 4) | flags, (bid << 5) | (seq >> 8), seq & 0xFF])


def _finish(out: bytearray, rw: RangeWriter | None = None) -> bytes:
    """Header bytes + range-coded stream + CRC."""
    if rw is not None:
        out += rw.tobytes()
    crc = zlib.crc32(out) & 0xFFFF
    out += bytes([crc & 0xFF, crc >> 8])
    return bytes(out)


# ---------------------------------------------------------------- decoder
@dataclass
class _DecState:
    tracking_id: int
    has_orientation: bool
    seq: int
    stamp_us: int
    unit: int
    dt: int
    half: float  # metres per doubled lattice unit (a / 2)
    twist_steps: int
    rot_step: float
    R: list
    state: list
    mask: tuple | None
    modes: list | None
    k: list | None
    Rkey: list | None  # per full joint: keyframe rotation (xyzw tuple)
    A: list | None
    ctx: list


def peek(payload: bytes) -> dict:
    """Header of a payload without decoding it: body_id, seq (13-bit, as on the wire), keyframe,
    gone, has_orientation. Checks magic, length and CRC (raises :class:`CorruptFrame`)."""
    b = _check(payload)
    f = b[0]
    return {"body_id": b[1] >> 5, "seq": ((b[1] & 0x1F) << 8) | b[2], "keyframe": bool(f & FLAG_KEY),
            "gone": bool(f & FLAG_GONE), "has_orientation": bool(f & FLAG_ORIENT)}


def _check(payload) -> bytes:
    b = bytes(payload)
    if len(b) < 5:
        raise CorruptFrame("truncated", f"{len(b)} bytes")
    if b[0] >> 4 != MAGIC_NIBBLE:
        raise CorruptFrame("bad_magic", f"first byte 0x{b[0]:02x}, want 0x{MAGIC_NIBBLE:x}_ (skeleton format {FORMAT})")
    crc = zlib.crc32(b[:-2]) & 0xFFFF
    if crc != b[-2] | (b[-1] << 8):
        raise CorruptFrame("bad_crc", f"{len(b)} bytes")
    if b[1] >> 5 >= MAX_BODIES or b[0] & 0x08:
        raise CorruptFrame("bad_body_id", f"bytes 0x{b[0]:02x} 0x{b[1]:02x}")
    return b


def _judge(seq: int, stamp_us: int, st: _DecState) -> freshness.Verdict:
    """The duplicate rule (:mod:`bodycast.freshness`) on a frame (13-bit wire seq, stamp in us)
    against the body's last decoded one: up to ``STALE_WINDOW`` seqs behind it and stamped no
    later is a repeat."""
    return freshness.judge(seq, stamp_us, st.seq, st.stamp_us, modulus=SEQ_MOD, window=STALE_WINDOW)


class Decoder:
    """Payload bytes -> body dict, keeping per-body prediction state.

    :meth:`decode` returns None for a valid frame that cannot be shown yet or is not new, counted
    in ``waiting`` by reason: ``no_keyframe`` (joined mid-stream), ``gap`` (a frame was lost: wait
    for the next keyframe), ``duplicate`` (a copy or an older frame). It raises
    :class:`CorruptFrame` for bad input (the caller counts its reason).
    """

    def __init__(self):
        self._bodies: dict[int, _DecState] = {}
        self._seq16: dict[int, tuple[int, int]] = {}  # body -> (last wire seq, its 16-bit count)
        self.waiting: Counter = Counter()
        self.decoded = 0
        self.keyframes = 0

    def reset(self) -> None:
        self._bodies.clear()

    def decode(self, payload: bytes) -> dict | None:
        """Returns {body_id, body_number, tracking_id, stamp_ns, seq, keyframe, gone, has_orientation,
        position_m (25, 3) float32 metres camera space, orientation_xyzw (25, 4) float32 (zero rows
        for leaf joints and positions-only bodies), swing_from_bone (25,) bool (True where the
        orientation's +Y is the decoded bone and only its twist was sent), tracking_state (25,)
        uint8}; a ``gone`` frame returns only body_id, body_number, stamp_ns, seq and gone=True
        (the body left). ``seq`` is the body's 16-bit frame count (the wire's 13 bits, extended)."""
        b = _check(payload)
        flags = b[0]
        bid = b[1] >> 5
        seq = ((b[1] & 0x1F) << 8) | b[2]
        end = len(b) - 2
        pos = 3
        try:
            if flags & FLAG_GONE:
                stamp_us, pos = read_uvarint(b, pos, end)
                self._bodies.pop(bid, None)
                return {"body_id": bid, "body_number": bid, "stamp_ns": stamp_us * 1000, "seq": self._count(bid, seq),
                        "gone": True, "keyframe": False}
            if flags & FLAG_KEY:
                out = self._keyframe(b, pos, end, bid, seq, bool(flags & FLAG_ORIENT))
            else:
                out = self._delta(b, pos, end, bid, seq, bool(flags & FLAG_ORIENT))
        except CorruptFrame:
            raise
        except BitstreamError as e:  # truncated / bad_bitstream from the bit reader
            raise CorruptFrame(e.reason, e.detail) from None
        except (ValueError, IndexError, OverflowError, ZeroDivisionError) as e:
            raise CorruptFrame("bad_bitstream", f"{type(e).__name__}: {e}") from None
        if out is not None:
            self.decoded += 1
            out["seq"] = self._count(bid, seq)
        return out

    def _count(self, bid: int, seq: int) -> int:
        last = self._seq16.get(bid)
        n = seq if last is None else (last[1] + (seq - last[0]) % SEQ_MOD) & 0xFFFF
        self._seq16[bid] = (seq, n)
        return n

    def _keyframe(self, b, pos, end, bid, seq, has_or):
        stamp_us, pos = read_uvarint(b, pos, end)
        old = self._bodies.get(bid)
        if old is not None and _judge(seq, stamp_us, old).kind == freshness.REPEAT:
            self.waiting["duplicate"] += 1  # late copy of a keyframe we are past (a restart stamps later)
            return None
        tid, pos = read_uvarint(b, pos, end)
        a_um, pos = read_uvarint(b, pos, end)
        n = s_mdeg = 0
        if has_or:
            n, pos = read_uvarint(b, pos, end)
            s_mdeg, pos = read_uvarint(b, pos, end)
            if not 2 <= n <= 3600 or s_mdeg == 0:
                raise CorruptFrame("bad_bitstream", "bad orientation steps")
        if a_um == 0:
            raise CorruptFrame("bad_bitstream", "zero lattice step")
        rr = RangeReader(b[pos:end])
        unit = rr.bits(2)
        state = _STATE2 if rr.bits(1) else [rr.bits(2) for _ in range(N_JOINTS)]
        if max(state) > 2:
            raise CorruptFrame("bad_bitstream", "tracking state > 2")
        mask = modes = k = Rkey = A = None
        if has_or:
            mask = tuple(bool(rr.bits(1)) for _ in range(N_JOINTS))
            modes = [MASKED if mask[j] else (FULL if rr.bits(1) else TWIST) for j in range(N_JOINTS)]
        lim = 1 << ROOT_BITS
        R = [v - lim if v >= lim >> 1 else v for v in (rr.bits(ROOT_BITS) for _ in range(3))]
        for _ in range(1, N_JOINTS):
            R += _get_bcc(rr, _KEY_BCC)
        rot_step = s_mdeg * 1e-3
        if has_or:
            utab, _ = _twist_model(n)
            k = [0] * N_JOINTS
            Rkey = [None] * N_JOINTS
            A = [0] * (3 * N_JOINTS)
            for j in range(N_JOINTS):
                if modes[j] == TWIST:
                    k[j] = rr.get(utab)
                elif modes[j] == FULL:
                    K = [unzigzag(rr.value(_KEY_SIGNED)) for _ in range(3)]
                    Rkey[j] = qexp_deg1(K[0] * rot_step, K[1] * rot_step, K[2] * rot_step)
        rr.finish()
        if not R[0] & 1 == R[1] & 1 == R[2] & 1:
            raise CorruptFrame("bad_bitstream", "root off the lattice")
        st = _DecState(tid, has_or, seq, stamp_us, unit, 0, a_um * 0.5e-6, n, rot_step, R, state, mask, modes, k, Rkey, A,
                       [_A_POS] * N_JOINTS + [_A_FULL if has_or and modes[j] == FULL else _A_TWIST
                                               for j in range(N_JOINTS)] + [_A_DT])
        self._bodies[bid] = st
        self.keyframes += 1
        return self._output(bid, st, True)

    def _delta(self, b, pos, end, bid, seq, has_or):
        st = self._bodies.get(bid)
        if st is None:
            self.waiting["no_keyframe"] += 1
            return None
        # a delta's stamp is known only once decoded; a restarted encoder starts with a keyframe, so
        # a delta at or behind the last one is judged as stamped no later: never a restart
        if _judge(seq, st.stamp_us, st).kind == freshness.REPEAT:
            self.waiting["duplicate"] += 1  # a copy we have (redundant paths) or an older frame
            return None
        if seq != (st.seq + 1) % SEQ_MOD or has_or != st.has_orientation:
            del self._bodies[bid]
            self.waiting["gap"] += 1
            return None
        rr = RangeReader(b[pos:end])
        ctx = list(st.ctx)
        v = unzigzag(rr.value(_SIGNED[ctx_class(ctx[50])]))
        ctx[50] = ctx_update(ctx[50], abs(v) << 4)
        dt = st.dt + v
        state = st.state
        if rr.get(_CHANGED):
            state = [rr.bits(2) for _ in range(N_JOINTS)]
            if max(state) > 2:
                raise CorruptFrame("bad_bitstream", "tracking state > 2")
        R = list(st.R)
        now = [0] * N_JOINTS
        for j in _TOPO:
            parity, even, odd = _position_tables(ctx, now, j)
            b = rr.get(parity)
            mx, my, mz = rr.values(odd if b else even, 3)
            dx = 2 * (mx >> 1 if not mx & 1 else -((mx + 1) >> 1)) + b  # 2 unzigzag(m) + b
            dy = 2 * (my >> 1 if not my & 1 else -((my + 1) >> 1)) + b
            dz = 2 * (mz >> 1 if not mz & 1 else -((mz + 1) >> 1)) + b
            i = 3 * j
            R[i] += dx
            R[i + 1] += dy
            R[i + 2] += dz
            _position_seen(ctx, now, j, dx, dy, dz)
        k = A = None
        if has_or:
            n = st.twist_steps
            k, A = list(st.k), list(st.A)
            for j in range(N_JOINTS):
                m = st.modes[j]
                c = 25 + j
                if m == TWIST:
                    r = unzigzag(rr.value(_SIGNED[ctx_class(ctx[c])]))
                    k[j] = (k[j] + r) % n
                    ctx[c] = ctx_update(ctx[c], abs(r) << 4)
                elif m == FULL:
                    mag = 0
                    for a in range(3 * j, 3 * j + 3):
                        r = unzigzag(rr.value(_SIGNED[ctx_class(ctx[c])]))
                        A[a] += r
                        mag += abs(r)
                    ctx[c] = ctx_update(ctx[c], (mag << 4) // 3)
        rr.finish()
        # commit only after the whole frame parsed
        st.R, st.ctx, st.state = R, ctx, state
        st.seq, st.dt, st.stamp_us = seq, dt, st.stamp_us + dt * UNITS_US[st.unit]
        if has_or:
            st.k, st.A = k, A
        return self._output(bid, st, False)

    @staticmethod
    def _output(bid, st: _DecState, key: bool) -> dict:
        D = _absolute(st.R)
        derived = np.zeros(N_JOINTS, bool)
        if st.has_orientation:
            q = [0.0] * (4 * N_JOINTS)
            _, sc = _twist_model(st.twist_steps)
            rs = st.rot_step
            frame = [None] * N_JOINTS
            for j in _needed(st.modes):
                p = _PAR[j]
                m = st.modes[j]
                if m == FULL:
                    a = 3 * j
                    f = qmul1(st.Rkey[j], qexp_deg1(st.A[a] * rs, st.A[a + 1] * rs, st.A[a + 2] * rs))
                    q[4 * j:4 * j + 4] = f
                else:
                    ref = _ref(D, j, frame[p] if p >= 0 else _IDENTITY)
                    if m == TWIST:
                        f = _twisted(ref, *sc[st.k[j]])
                        q[4 * j:4 * j + 4] = f
                        derived[j] = True
                    else:
                        f = ref
                frame[j] = f
            orient = np.array(q, np.float32).reshape(N_JOINTS, 4)
        else:
            orient = np.zeros((N_JOINTS, 4), np.float32)
        h = st.half
        return {"body_id": bid, "body_number": bid, "tracking_id": st.tracking_id, "stamp_ns": st.stamp_us * 1000,
                "seq": st.seq, "keyframe": key, "gone": False, "has_orientation": st.has_orientation,
                "position_m": np.array([v * h for v in D], np.float32).reshape(N_JOINTS, 3),
                "orientation_xyzw": orient, "swing_from_bone": derived, "tracking_state": np.array(st.state, np.uint8)}
