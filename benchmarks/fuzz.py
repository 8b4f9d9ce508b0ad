"""``bodycast bench fuzz [--count N] [--json]``: every decoder that takes outside bytes, fed N
generated and mutated inputs each, in a worker process under a per-input time limit.

Decoders (targets):

* ``skeleton``: :meth:`bodycast.skelcodec.Decoder.decode` (net.skeleton payloads). Seeds: three
  encoded streams (twist-mode orientations, full orientations, positions only; keyframes every 8
  frames, a ``gone`` frame). A delta frame is fuzzed on a decoder primed with the frames before
  it, so the delta paths are reached; half the mutations get their CRC recomputed, so they pass
  the CRC and reach the bit stream.
* ``scan``: :func:`bodycast.scancodec.decode` (net.scan payloads). Seeds: small body models
  encoded by :func:`bodycast.scancodec.encode` (JPEG and WebP textures, skin and cages). Besides
  byte mutations, one field of the payload map is mutated and the map packed again (reaches
  Draco, the texture and the array checks), and the codec name is sometimes garbage.
* ``envelope``: :func:`bodycast.codec.decode` (every bus message's frames). Seeds: a valid
  message of every message schema (inline and out-of-band arrays); frames are also dropped,
  added and swapped.
* ``mcap``: :func:`bodycast.mcapio.read` and :func:`bodycast.mcapio.channels` (what ``bodycast
  info`` and ``replay`` read). Seeds: small recordings made by :class:`bodycast.mcapio.Writer`
  (one chunk, several chunks, a truncated one); the input is written to a file and read back.

Mutations (from a seed, 1-3 stacked): bit flips, byte sets (0, 0xff, 0x7f, 0x80, random),
truncation, insertion and deletion of bytes, splices of two seeds, and length-field edits (the
format's own length fields: MCAP record lengths, msgpack str/bin/array/map/ext headers, the
skeleton header's varints) set to 0, +-1, 2**31, 2**32 - 1, 2**63; 1 input in 16 is random bytes.

An input is answered when the decoder returns or raises a :class:`bodycast.errors.ReasonError`
(its ``reason`` counted); anything else raised, or the worker dying (a crash in C code), is a
``crash``; an input not answered within its limit (``LIMITS_MS``: 2 s, the scan 20 s for Draco;
``--limit-ms`` for all; SIGALRM in the worker; the parent kills a worker stuck in C code after
30 s + 5 x the limit) is a ``hang``. Every error message must be one line,
at most ``MAX_MESSAGE`` characters, holding no 8-byte run of the input (``echoes``). ``worst_ms``
is the slowest answered input (wall time, this machine: noisy when it is busy). Inputs are drawn
from ``--seed`` and their index, so a failure is replayed with ``--only TARGET --start INDEX
--count 1``; the first few failures are listed with their index.
"""
from __future__ import annotations

import copy
import json
import multiprocessing as mp
import os
import random
import signal
import struct
import sys
import tempfile
import time
import traceback
import zlib
from collections import Counter

from bodycast.errors import ReasonError

MAX_MESSAGE = 300
ECHO_RUN = 8
TARGETS = ("skeleton", "scan", "envelope", "mcap")
#: the stated bound per input. The scan's is Draco's: its C++ decoder, which cannot be interrupted
#: in-process, spends seconds on some corrupt attribute sections (seen: up to 9 s on a 1.6 kB mesh
#: on a busy 2-core machine; a single flipped bit can do it), so its bound is 20 s, not 2.
LIMITS_MS = {"skeleton": 2000.0, "scan": 20000.0, "envelope": 2000.0, "mcap": 2000.0}
INTERESTING = (0, 1, 0x7F, 0x80, 0xFF, 2**31, 2**32 - 1, 2**63)


def add_arguments(p):
    p.add_argument("--count", type=int, default=100_000, metavar="N", help="inputs per decoder (default 100000)")
    p.add_argument("--only", nargs="+", choices=TARGETS, metavar="T", help=f"these decoders ({', '.join(TARGETS)})")
    p.add_argument("--seed", type=int, default=1, help="random seed (inputs are drawn from it and their index)")
    p.add_argument("--start", type=int, default=0, metavar="I", help="first input index (to replay one)")
    p.add_argument("--limit-ms", type=float, default=None, metavar="MS",
                   help="time limit per input (default: " + ", ".join(f"{k} {v:.0f}" for k, v in LIMITS_MS.items()) + ")")
    p.add_argument("--json", action="store_true", help="print one JSON object")


# ---------------------------------------------------------------- seeds
def _skeleton_streams() -> list[list[bytes]]:
    import numpy as np

    from bodycast import rotations, skelcodec
    from bodycast.skeleton import LEAVES, N_JOINTS, PARENTS

    rng = np.random.default_rng(7)
    offsets = rng.normal(scale=0.12, size=(N_JOINTS, 3))
    streams = []
    for kind in ("twist", "full", "positions"):
        enc = skelcodec.Encoder(keyframe_interval=8)
        frames = []
        for i in range(40):
            pos = np.zeros((N_JOINTS, 3))
            for j in range(N_JOINTS):  # parents come first in Kinect's joint order
                p = PARENTS[j]
                pos[j] = ([0.1 * np.sin(i / 9), 0.0, 2.5] if p < 0 else pos[p] + offsets[j]) + rng.normal(scale=0.002, size=3)
            q = np.zeros((N_JOINTS, 4))
            for j in range(N_JOINTS):
                if j in LEAVES:
                    continue
                if kind == "twist":
                    bone = pos[j] - pos[PARENTS[j]] if PARENTS[j] >= 0 else pos[1] - pos[0]
                    t = 0.3 * np.sin(i / 7 + j)
                    q[j] = rotations.qmul(rotations.shortest_arc(np.array([0.0, 1.0, 0.0]), bone),
                                          [0.0, np.sin(t / 2), 0.0, np.cos(t / 2)])
                else:
                    v = rng.normal(size=4)
                    q[j] = v / np.linalg.norm(v)
            body = {"tracking_id": 72057594037 + len(streams), "body_number": len(streams), "has_orientation": kind != "positions",
                    "position_m": pos.astype(np.float32), "orientation_xyzw": q.astype(np.float32),
                    "tracking_state": np.full(N_JOINTS, 2 if i % 13 else 1, np.uint8)}
            frames.append(enc.encode(body, 1_800_000_000_000_000_000 + i * 33_333_000))
        frames.append(enc.gone(len(streams), 1_800_000_000_000_000_000 + 40 * 33_333_000))
        streams.append(frames)
    return streams


def _body_model(n_rings: int, method: str, seed: int):
    import cv2
    import numpy as np

    from bodycast.model import BodyModel

    rng = np.random.default_rng(seed)
    seg = 12  # a closed cylinder body, rings of 12 vertices
    ang = np.linspace(0, 2 * np.pi, seg, endpoint=False)
    v = np.array([[0.2 * np.cos(a), 1.8 * r / (n_rings - 1), 2.5 + 0.15 * np.sin(a)]
                  for r in range(n_rings) for a in ang], np.float32)
    f = []
    for r in range(n_rings - 1):
        for k in range(seg):
            a, b, c, d = r * seg + k, r * seg + (k + 1) % seg, (r + 1) * seg + k, (r + 1) * seg + (k + 1) % seg
            f += [(a, b, d), (a, d, c)]
    n = len(v)
    img = (rng.random((64, 64, 3)) * 255).astype(np.uint8)
    w = rng.random((n, 4)).astype(np.float32)
    return BodyModel(scan_id=seed, method=method, vertices_m=v, faces=np.array(f, np.int32),
                     uv=rng.random((n, 2)).astype(np.float32), texture_jpeg=cv2.imencode(".jpg", img)[1].tobytes(),
                     joints_m=rng.normal(size=(25, 3)).astype(np.float32),
                     bind_rotation_xyzw=np.tile(np.array([0, 0, 0, 1], np.float32), (25, 1)),
                     skin_joints=rng.integers(0, 25, (n, 4)).astype(np.uint8), skin_weights=w / w.sum(1, keepdims=True),
                     normals=None if method == "cages" else v.copy(),
                     parts=rng.integers(0, 10, n).astype(np.uint8) if method == "cages" else None, build_s=1.5)


def _scan_seeds() -> list[tuple[str, bytes]]:
    from bodycast import scancodec
    return [scancodec.encode(_body_model(6, "skin", 1)),
            scancodec.encode(_body_model(10, "cages", 2), texture_format="webp"),
            scancodec.encode(_body_model(4, "skin", 3), quality=40)]


def _envelope_seeds() -> list[list[bytes]]:
    import numpy as np

    from bodycast import codec
    from bodycast import schema as schemas

    out = []
    rng = np.random.default_rng(3)
    for name, s in sorted(schemas.load_all().items()):
        if s.embedded:
            continue
        fields = _sample(s.name, rng)
        if fields is None:
            continue
        try:
            parts = codec.encode(codec.make_header(s.name, 5, 1_800_000_000_000_000_000, "kinect_camera", pub_mono_ns=1_000_000_000), fields)
        except (ValueError, TypeError):
            continue
        out.append([memoryview(p).cast("B").tobytes() for p in parts])
    return out


def _sample(schema_name: str, rng):
    """Valid fields for a message schema, made from its specification (None if not possible)."""
    import numpy as np

    from bodycast import schema as schemas

    def value(spec, sibling_ints):
        t = spec["type"]
        if t == "int":  # small (image sides are ints: keep the arrays small)
            return int(min(max(spec.get("min", 0), 8), spec.get("max", 8)))
        if t == "float":
            return float(spec.get("min", 0.5)) if "min" in spec else 0.5
        if t == "str":
            return spec["enum"][0] if "enum" in spec else "x"
        if t == "bool":
            return True
        if t == "bytes":
            return rng.bytes(64)
        if t == "list":
            return []
        if t == "map":
            return {}
        if t == "ref":
            return fill(spec["schema"])
        if t == "ndarray":
            shape = [sibling_ints.get(d, 3) if isinstance(d, str) else (40 if d is None else d)
                     for d in spec.get("shape", [None])]
            if any(d is None for d in shape):
                return None
            dt = np.dtype(spec["dtype"][0] if isinstance(spec.get("dtype"), list) else spec.get("dtype", "float32"))
            a = (rng.random(shape) * 0.5).astype(dt) if dt.kind == "f" else np.zeros(shape, dt)
            return a
        return None

    def fill(name):
        s = schemas.get(name)
        out, ints = {}, {}
        skip = {k for group in s.one_of for k in list(group)[1:]}  # one of each group: its first
        first = {list(group)[0] for group in s.one_of}
        for k, spec in s.fields.items():
            if k in skip or (spec.get("optional") and k not in first):
                continue
            v = value(spec, ints)
            if v is None:
                return None
            out[k] = v
            if isinstance(v, int) and not isinstance(v, bool):
                ints[k] = v
        return out

    try:
        f = fill(schema_name)
        if f is not None:
            schemas.validate(schema_name, f)
        return f
    except Exception:
        return None


def _mcap_seeds(tmp: str) -> list[bytes]:
    from bodycast import codec, mcapio

    env = _envelope_seeds()
    topics = _topics_by_schema()
    seeds = []
    for k, (n, chunk) in enumerate(((3, 1 << 20), (24, 2048), (8, 1 << 20))):
        p = os.path.join(tmp, f"seed{k}.mcap")
        with mcapio.Writer(p, chunk_size=chunk, reserve=False) as w:
            for i in range(n):
                parts = env[i % len(env)]
                topic = topics.get(codec.decode(parts).header["schema"])
                if topic:
                    w.write(topic, parts, 1_800_000_000_000_000_000 + i * 10_000_000)
        with open(p, "rb") as f:
            seeds.append(f.read())
    seeds.append(seeds[1][: len(seeds[1]) * 2 // 3])  # a recorder killed mid-file
    return seeds


def _schema_vocabulary() -> bytes:
    """Every schema's text (names, field names, enums) and the header's field names."""
    from bodycast import schema as schemas
    return json.dumps({n: [s.fields, s.one_of] for n, s in schemas.load_all().items()}).encode() + \
        " ".join(schemas.header_fields()).encode()


def _topics_by_schema() -> dict:
    from bodycast import registry
    out = {}
    for name, t in registry.load().topics.items():
        out.setdefault(t.schema, name)
    return out


# ---------------------------------------------------------------- length fields
def _msgpack_lengths(b: bytes, limit: int = 64) -> list[tuple[int, int]]:
    """(offset, width) of the length fields of the msgpack value(s) in ``b`` (as far as it parses)."""
    out, pos, todo = [], 0, 1
    widths = {0xC4: 1, 0xC5: 2, 0xC6: 4, 0xD9: 1, 0xDA: 2, 0xDB: 4, 0xC7: 1, 0xC8: 2, 0xC9: 4}
    fixed = {0xCC: 1, 0xCD: 2, 0xCE: 4, 0xCF: 8, 0xD0: 1, 0xD1: 2, 0xD2: 4, 0xD3: 8, 0xCA: 4, 0xCB: 8,
             0xD4: 2, 0xD5: 3, 0xD6: 5, 0xD7: 9, 0xD8: 17}
    while todo and pos < len(b) and len(out) < limit:
        todo -= 1
        c = b[pos]
        if c <= 0x7F or c >= 0xE0 or c in (0xC0, 0xC2, 0xC3):
            pos += 1
        elif 0x80 <= c <= 0x8F or 0x90 <= c <= 0x9F:
            todo += (c & 0x0F) * (2 if c <= 0x8F else 1)
            pos += 1
        elif 0xA0 <= c <= 0xBF:
            pos += 1 + (c & 0x1F)
        elif c in widths:
            w = widths[c]
            out.append((pos + 1, w))
            n = int.from_bytes(b[pos + 1:pos + 1 + w], "big")
            pos += 1 + w + n + (1 if c in (0xC7, 0xC8, 0xC9) else 0)
        elif c in (0xDC, 0xDD, 0xDE, 0xDF):
            w = 2 if c in (0xDC, 0xDE) else 4
            out.append((pos + 1, w))
            n = int.from_bytes(b[pos + 1:pos + 1 + w], "big")
            todo += n * (2 if c >= 0xDE else 1)
            pos += 1 + w
        elif c in fixed:
            pos += 1 + fixed[c]
        else:
            break
    return out


def _mcap_lengths(b: bytes) -> list[tuple[int, int, str]]:
    """(offset, width, byte order) of MCAP record length fields (and a chunk's sizes)."""
    out, pos = [], 8
    while pos + 9 <= len(b) and len(out) < 200:
        op, n = b[pos], int.from_bytes(b[pos + 1:pos + 9], "little")
        out.append((pos + 1, 8, "little"))
        if op == 0x06 and pos + 9 + 40 <= len(b):  # chunk: start, end, uncompressed size, crc, compression len
            out += [(pos + 9 + 16, 8, "little"), (pos + 9 + 28, 4, "little")]
        pos += 9 + n
    return out


def _uvarint_spans(b: bytes, pos: int = 3, count: int = 5) -> list[tuple[int, int]]:
    out = []
    for _ in range(count):
        start = pos
        while pos < len(b) - 2 and b[pos] & 0x80:
            pos += 1
        pos += 1
        if pos > len(b) - 2:
            break
        out.append((start, pos - start))
    return out


def _uvarint(v: int) -> bytes:
    out = bytearray()
    while True:
        out.append((v & 0x7F) | (0x80 if v > 0x7F else 0))
        v >>= 7
        if not v:
            return bytes(out)


# ---------------------------------------------------------------- mutations
def mutate(b: bytes, r: random.Random, others: list[bytes], lengths) -> bytes:
    """One to three stacked mutations of ``b`` (see the module docstring)."""
    b = bytearray(b)
    for _ in range(r.choice((1, 1, 1, 2, 3))):
        k = r.randrange(7)
        if k == 0 and b:  # bit flips
            for _ in range(r.randint(1, 8)):
                i = r.randrange(len(b))
                b[i] ^= 1 << r.randrange(8)
        elif k == 1 and b:  # byte sets
            for _ in range(r.randint(1, 4)):
                b[r.randrange(len(b))] = r.choice((0, 0xFF, 0x7F, 0x80, r.randrange(256)))
        elif k == 2:  # truncation
            b = b[:r.randrange(len(b) + 1)] if r.random() < 0.7 else b[r.randrange(len(b) + 1):]
        elif k == 3:  # insertion / deletion
            i = r.randrange(len(b) + 1)
            if r.random() < 0.5:
                b[i:i] = r.randbytes(r.randint(1, 32)) if r.random() < 0.5 else bytes([r.choice((0, 0xFF))]) * r.randint(1, 64)
            else:
                del b[i:i + r.randint(1, 32)]
        elif k == 4 and others:  # splice two seeds
            o = r.choice(others)
            b = b[:r.randrange(len(b) + 1)] + o[r.randrange(len(o) + 1):]
        else:  # length-field edits
            fields = lengths(bytes(b))
            if not fields:
                continue
            f = r.choice(fields)
            off, w = f[0], f[1]
            order = f[2] if len(f) > 2 else "big"
            old = int.from_bytes(b[off:off + w], order)
            v = r.choice((0, old + 1, max(0, old - 1), old * 2, *INTERESTING)) & ((1 << (8 * w)) - 1)
            b[off:off + w] = v.to_bytes(w, order)
    return bytes(b)


def _skeleton_lengths(b: bytes):
    return [(o, w) for o, w in _uvarint_spans(b)]


def _fix_crc(b: bytes) -> bytes:
    if len(b) < 3:
        return b
    c = zlib.crc32(b[:-2]) & 0xFFFF
    return b[:-2] + bytes((c & 0xFF, c >> 8))


# ---------------------------------------------------------------- targets
class Target:
    """Inputs ``make(i)`` (deterministic in the index) and ``run(input)`` (the decoder)."""

    def __init__(self, name: str, seed: int, tmp: str):
        self.name, self.seed, self.tmp = name, seed, tmp
        self.vocabulary = b""  # the format's own names (see message_problem)
        getattr(self, f"_setup_{name}")()

    def rng(self, i: int) -> random.Random:
        return random.Random(f"{self.seed}:{self.name}:{i}")

    # skeleton
    def _setup_skeleton(self):
        from bodycast import skelcodec
        self.skelcodec = skelcodec
        self.streams = _skeleton_streams()
        self.flat = [f for s in self.streams for f in s]
        self.primed = {}

    def _make_skeleton(self, r):
        s = r.randrange(len(self.streams))
        frames = self.streams[s]
        i = r.randrange(len(frames))
        prime = frames[(i // 8) * 8:i]  # from its keyframe to the frame before it
        if r.random() < 1 / 16:
            b = bytes([0xC0 | r.randrange(16)]) + r.randbytes(r.randint(2, 120))
        else:
            b = frames[i]
            if r.random() < 0.3:  # a varint of the header replaced by a long one
                spans = _uvarint_spans(b)
                if spans:
                    o, w = r.choice(spans)
                    b = b[:o] + _uvarint(r.choice((0, 2**32 - 1, 2**64 + 5, 10**30))) + b[o + w:]
            b = mutate(b, r, self.flat, _skeleton_lengths)
        if r.random() < 0.5:
            b = _fix_crc(b)
        return prime, b

    def _run_skeleton(self, inp):
        prime, b = inp
        key = tuple(prime)
        d = self.primed.get(key)
        if d is None:  # a decoder that has decoded the frames before: copied, not decoded again
            d = self.skelcodec.Decoder()
            for p in prime:
                d.decode(p)
            self.primed[key] = d
        d = copy.deepcopy(d)
        t = time.perf_counter()
        try:
            d.decode(b)
        finally:
            self.elapsed = time.perf_counter() - t

    # scan
    def _setup_scan(self):
        import msgpack

        from bodycast import scancodec
        self.msgpack, self.scancodec = msgpack, scancodec
        self.seeds = _scan_seeds()
        self.payloads = [p for _, p in self.seeds]
        keys = {k for _, p in self.seeds for k in msgpack.unpackb(p, raw=False)}
        self.vocabulary = " ".join([*scancodec.CODECS, *sorted(keys), "jpeg webp skin cages"]).encode()

    def _make_scan(self, r):
        name, payload = r.choice(self.seeds)
        if r.random() < 0.05:
            name = r.choice(("", "draco-jpeg/2", "x" * r.randint(1, 300), "draco-webp/1", "draco-jpeg/1"))
        if r.random() < 1 / 16:
            return name, r.randbytes(r.randint(0, 4000))
        if r.random() < 0.5:  # one field of the map mutated, packed again
            d = self.msgpack.unpackb(payload, raw=False)
            key = r.choice(sorted(d))
            v = d[key]
            c = r.randrange(4)
            if c == 0:
                del d[key]
            elif isinstance(v, bytes) and c < 3:
                d[key] = mutate(v, r, [x for x in (d.get("draco"), d.get("tex")) if x], lambda _: [])
            elif c == 3:
                d[key] = r.choice((None, -1, 2**64 - 1, 1.5, "x", b"", [], {}, [1, 2], {"a": 1}, 10**20 // 7))
            else:
                d[key] = r.choice((0, 2, -5, 2**40, "skin", b"\x00" * 8))
            return name, self.msgpack.packb(d, use_bin_type=True)
        return name, mutate(payload, r, self.payloads, _msgpack_lengths)

    def _run_scan(self, inp):
        t = time.perf_counter()
        try:
            self.scancodec.decode(*inp)
        finally:
            self.elapsed = time.perf_counter() - t

    # envelope
    def _setup_envelope(self):
        from bodycast import codec
        self.codec = codec
        self.seeds = _envelope_seeds()
        self.bodies = [s[0] for s in self.seeds]
        self.vocabulary = _schema_vocabulary()

    def _make_envelope(self, r):
        parts = list(r.choice(self.seeds))
        if r.random() < 1 / 16:
            return [r.randbytes(r.randint(0, 300)) for _ in range(r.randint(0, 3))]
        c = r.random()
        if c < 0.6 or len(parts) == 1:
            parts[0] = mutate(parts[0], r, self.bodies, _msgpack_lengths)
        elif c < 0.8:
            i = r.randrange(1, len(parts))
            parts[i] = mutate(parts[i], r, [], lambda _: [])
        if r.random() < 0.15:  # frames dropped, added, swapped
            k = r.randrange(3)
            if k == 0 and len(parts) > 1:
                del parts[r.randrange(1, len(parts))]
            elif k == 1:
                parts.append(r.randbytes(r.randint(0, 64)))
            elif len(parts) > 2:
                i, j = r.sample(range(1, len(parts)), 2)
                parts[i], parts[j] = parts[j], parts[i]
        return parts

    def _run_envelope(self, parts):
        t = time.perf_counter()
        try:
            self.codec.decode(parts)
        finally:
            self.elapsed = time.perf_counter() - t

    # mcap
    def _setup_mcap(self):
        from bodycast import mcapio
        self.mcapio = mcapio
        self.seeds = _mcap_seeds(self.tmp)
        self.path = os.path.join(self.tmp, "input.mcap")
        from bodycast import registry
        self.vocabulary = " ".join([self.path, "bodycast", *registry.load().topics]).encode() + _schema_vocabulary()

    def _make_mcap(self, r):
        if r.random() < 1 / 16:
            return self.mcapio.MAGIC + r.randbytes(r.randint(0, 2000)) if r.random() < 0.7 else r.randbytes(r.randint(0, 64))
        return mutate(r.choice(self.seeds), r, self.seeds, _mcap_lengths)

    def _run_mcap(self, b):
        with open(self.path, "wb") as f:
            f.write(b)
        t = time.perf_counter()
        try:
            res = self.mcapio.ReadResult()
            for _ in self.mcapio.read(self.path, result=res):
                pass
            self.mcapio.channels(self.path)
        finally:
            self.elapsed = time.perf_counter() - t
        if res.truncated:  # read up to its last complete record: its reason counted as a rejection
            raise _Truncated(res.reason, res.error)

    def make(self, i: int):
        return getattr(self, f"_make_{self.name}")(self.rng(i))

    def run(self, inp) -> None:
        getattr(self, f"_run_{self.name}")(inp)


class _Hang(BaseException):  # not an Exception: the decoders' broad handlers must not swallow it
    pass


class _Truncated(ReasonError):
    """A recording read up to its last complete record (mcapio says so in its ReadResult, not by
    raising): counted by its reason like a rejection, its message checked the same way."""


def _input_bytes(inp) -> list[bytes]:
    if isinstance(inp, bytes):
        return [inp]
    if isinstance(inp, tuple):  # (prime frames, frame) or (codec name, payload)
        return [x.encode() if isinstance(x, str) else x for x in inp if isinstance(x, (bytes, str))]
    return [bytes(p) for p in inp]


def message_problem(msg: str, data: list[bytes], vocabulary: bytes = b"") -> str:
    """'' if ``msg`` is one line of at most MAX_MESSAGE characters holding no ECHO_RUN-byte run
    of the input, else what is wrong. A run that is also in ``vocabulary`` (the format's own
    names: schema and field names, codec names, the file's path) is the decoder naming a thing,
    not an echo."""
    if "\n" in msg or "\r" in msg:
        return "several lines"
    if len(msg) > MAX_MESSAGE:
        return f"{len(msg)} characters"
    m = msg.encode("utf-8", "surrogateescape")
    for i in range(len(m) - ECHO_RUN + 1):
        run = m[i:i + ECHO_RUN]
        if any(run in d for d in data) and run not in vocabulary:
            return "echoes the input"
    return ""


def _new_figures() -> dict:
    return {"inputs": 0, "accepted": 0, "rejected": Counter(), "crashes": [], "hangs": [], "bad_messages": [],
            "worst_ms": 0.0, "worst_index": None}


def _merge(total: dict, part: dict) -> None:
    for k in ("inputs", "accepted"):
        total[k] += part[k]
    total["rejected"].update(part["rejected"])
    for k in ("crashes", "hangs", "bad_messages"):
        total[k] += part[k]
    if part["worst_ms"] > total["worst_ms"]:
        total["worst_ms"], total["worst_index"] = part["worst_ms"], part["worst_index"]


BATCH = 250  # a worker reports every BATCH inputs: a restarted one repeats at most these


def _worker(name: str, seed: int, start: int, stop: int, skip: set, limit_s: float, tmp: str, conn, current) -> None:
    """Fuzz inputs start..stop-1 of one target (not those in ``skip``: the parent has counted
    them); sends its figures every BATCH inputs, then None."""
    target = Target(name, seed, tmp)
    current.value = start  # set-up done

    def alarm(*_):
        raise _Hang()

    signal.signal(signal.SIGALRM, alarm)
    out = _new_figures()
    for i in range(start, stop):
        if i in skip:
            continue
        current.value = i
        inp = target.make(i)
        target.elapsed = 0.0
        try:  # the alarm may also fire while a refusal is being looked at: it is this input's hang
            signal.setitimer(signal.ITIMER_REAL, limit_s)
            try:
                target.run(inp)
                signal.setitimer(signal.ITIMER_REAL, 0)
                out["accepted"] += 1
            except ReasonError as e:
                signal.setitimer(signal.ITIMER_REAL, 0)
                out["rejected"][e.reason] += 1
                problem = message_problem(str(e), _input_bytes(inp), target.vocabulary)
                if problem:
                    out["bad_messages"].append((i, problem, str(e)[:160]))
            except _Hang:
                raise
            except BaseException as e:  # noqa: BLE001 - anything but a ReasonError is a crash
                signal.setitimer(signal.ITIMER_REAL, 0)
                out["crashes"].append((i, f"{type(e).__name__}: {str(e)[:120]}",
                                       traceback.format_exc(limit=-3).strip().splitlines()[-3:]))
            ms = target.elapsed * 1e3
            if ms > out["worst_ms"]:
                out["worst_ms"], out["worst_index"] = ms, i
        except _Hang:
            out["hangs"].append(i)
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
        out["inputs"] += 1
        if out["inputs"] >= BATCH:
            conn.send((i + 1, out))
            out = _new_figures()
    conn.send((stop, out))
    conn.send(None)


def fuzz(name: str, count: int, seed: int = 1, start: int = 0, limit_ms: float | None = None) -> dict:
    """Fuzz ``count`` inputs of target ``name`` in worker processes (restarted after a crash in
    C code or a hang the alarm could not stop, from its last report, the failed input skipped).
    ``limit_ms``: per input (default LIMITS_MS[name]). Returns its figures (module docstring)."""
    limit_ms = LIMITS_MS[name] if limit_ms is None else limit_ms
    ctx = mp.get_context("spawn")
    total = _new_figures()
    skip: set = set()  # inputs that killed or stalled a worker: counted here, not tried again
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="bodycast-fuzz-", dir="/dev/shm" if os.path.isdir("/dev/shm") else None) as tmp:
        done, stop = start, start + count  # inputs below ``done`` are counted
        while done < stop:
            here, there = ctx.Pipe(duplex=False)
            current = ctx.Value("q", -1)  # -1 until the worker has made its seeds
            w = ctx.Process(target=_worker, args=(name, seed, done, stop, skip, limit_ms / 1e3, tmp, there, current),
                            daemon=True)
            w.start()
            there.close()
            last, seen, finished = -1, time.monotonic(), False
            while not finished:
                if here.poll(0.2):
                    try:
                        msg = here.recv()
                    except EOFError:
                        break
                    if msg is None:
                        finished = True
                    else:
                        done, part = msg
                        _merge(total, part)
                    continue
                if not w.is_alive():
                    break
                if current.value != last:
                    last, seen = current.value, time.monotonic()
                elif current.value < 0 and time.monotonic() - seen > 300:
                    w.kill()
                    raise RuntimeError(f"fuzz {name}: the worker made no seeds in 300 s")
                elif current.value >= 0 and time.monotonic() - seen > 30 + 5 * limit_ms / 1e3:
                    w.kill()  # stuck in C code past the alarm: a hang
                    w.join()
                    total["hangs"].append(current.value)
                    break
            w.join(timeout=10)
            if finished:
                break
            bad = current.value
            if bad < 0:
                raise RuntimeError(f"fuzz {name}: the worker died making its seeds (exit {w.exitcode})")
            if not total["hangs"] or total["hangs"][-1] != bad:
                total["crashes"].append((bad, f"worker died (exit {w.exitcode})", []))
            total["inputs"] += 1
            skip.add(bad)
    total["rejected"] = dict(sorted(total["rejected"].items()))
    total["seconds"] = round(time.monotonic() - t0, 1)
    total["worst_ms"] = round(total["worst_ms"], 3)
    total["limit_ms"] = limit_ms
    return total


def summary(name: str, r: dict) -> dict:
    """The figures printed for one target (failures: their first 5, with input index)."""
    return {"inputs": r["inputs"], "accepted": r["accepted"], "rejected": sum(r["rejected"].values()),
            "rejected_by_reason": r["rejected"], "crashes": len(r["crashes"]), "hangs": len(r["hangs"]),
            "bad_messages": len(r["bad_messages"]), "worst_ms": r["worst_ms"], "worst_index": r["worst_index"],
            "limit_ms": r["limit_ms"],
            "seconds": r["seconds"], "first_failures": [list(x) for x in (r["crashes"] + r["bad_messages"])[:5]]
            + [["hang", i] for i in r["hangs"][:5]]}


def run(args) -> int:
    if args.count < 1 or (args.limit_ms is not None and args.limit_ms <= 0) or args.start < 0:
        raise ValueError("--count must be >= 1, --limit-ms > 0, --start >= 0")
    result = {"count": args.count, "seed": args.seed, "max_message_chars": MAX_MESSAGE,
              "echo_run_bytes": ECHO_RUN, "targets": {}}
    for name in args.only or TARGETS:
        r = summary(name, fuzz(name, args.count, args.seed, args.start, args.limit_ms))
        result["targets"][name] = r
        if not args.json:
            print(f"{name}: {r['inputs']} inputs, {r['accepted']} accepted, {r['rejected']} rejected "
                  f"{r['rejected_by_reason']}, {r['crashes']} crashes, {r['hangs']} hangs, {r['bad_messages']} bad "
                  f"messages, worst {r['worst_ms']} ms (input {r['worst_index']}), {r['seconds']} s", flush=True)
            for f in r["first_failures"]:
                print(f"  {f}", flush=True)
    ok = all(t["crashes"] == t["hangs"] == t["bad_messages"] == 0 for t in result["targets"].values())
    result["ok"] = ok
    if args.json:
        print(json.dumps(result))
    return 0 if ok else 1
