"""Message codec: a field map + header <-> msgpack frames, numpy arrays without extra copies.

Wire layout of one message (the ZeroMQ frames after the topic and transport frames):

    parts[0]   msgpack map {"header": [schema, version, seq, stamp_ns, pub_mono_ns, frame_id], field: value, ...}
    parts[1:]  raw buffers of the large numpy arrays, in order of first appearance

An ndarray is an ext value: code 1 = ``[dtype, shape, buffer index]`` pointing at a later part
(sent zero-copy by pyzmq), code 2 = ``[dtype, shape, bytes]`` inline (arrays under 4 KiB, where
one more frame costs more than the copy). dtype is a numpy dtype string, little-endian. Decoded
arrays are read-only views of the received frames: copy before writing into them.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import msgpack
import numpy as np

from . import schema as schemas
from .schema import Invalid

INLINE_MAX = 4096
EXT_OOB, EXT_INLINE = 1, 2
_DTYPES = {np.dtype(n).str: np.dtype(n) for n in
           ("bool", "uint8", "int8", "uint16", "int16", "uint32", "int32", "uint64", "int64", "float32", "float64")}


@dataclass
class Message:
    """A decoded, validated message. ``fields`` excludes the header."""
    topic: str
    header: dict
    fields: dict
    parts: list = field(default_factory=list, repr=False)  # the raw frames (for recording)
    nbytes: int = 0  # serialized size: every frame that crossed the socket, topic frame included
    recv_wall_ns: int = 0
    transport: dict = field(default_factory=dict)  # {seq, mono_ns, wall_ns} of the last hop

    @property
    def schema(self) -> str:
        return self.header["schema"]

    def __getitem__(self, k):
        return self.fields[k]


def make_header(schema_name: str, seq: int, stamp_ns: int, frame_id: str = "", pub_mono_ns: int | None = None) -> dict:
    s = schemas.get(schema_name)
    return {"schema": s.name, "version": s.version, "seq": int(seq), "stamp_ns": int(stamp_ns),
            "pub_mono_ns": int(time.monotonic_ns() if pub_mono_ns is None else pub_mono_ns), "frame_id": frame_id}


def encode(header: dict, fields: dict, validate: bool = True) -> list:
    """Header dict + field map -> frames ``[body, *buffers]`` (bytes / contiguous ndarrays)."""
    if validate:
        schemas.validate("header", header)
        schemas.validate(header["schema"], fields)
    buffers: list = []

    def default(obj):
        if isinstance(obj, np.ndarray):
            a = obj if obj.flags.c_contiguous else np.ascontiguousarray(obj)
            if a.dtype.byteorder == ">":
                a = a.astype(a.dtype.newbyteorder("<"))
            meta = [a.dtype.str, list(a.shape)]
            if a.nbytes <= INLINE_MAX:
                return msgpack.ExtType(EXT_INLINE, msgpack.packb(meta + [a.tobytes()]))
            buffers.append(a)
            return msgpack.ExtType(EXT_OOB, msgpack.packb(meta + [len(buffers) - 1]))
        if isinstance(obj, np.generic):
            return obj.item()
        if isinstance(obj, memoryview):
            return obj.tobytes()
        raise TypeError(f"cannot encode {type(obj).__name__}")

    hdr = [header[k] for k in schemas.header_fields()]
    body = msgpack.packb({"header": hdr, **fields}, default=default, use_bin_type=True)
    return [body, *buffers]


def decode(parts: list, topic: str = "", validate: bool = True) -> Message:
    """Frames ``[body, *buffers]`` -> validated Message; raises Invalid with a drop reason."""
    if not parts:
        raise Invalid("bad_frames", "no body frame")
    bufs = [memoryview(p) for p in parts[1:]]
    used: set[int] = set()

    def ext_hook(code, data):
        try:
            dt, shape, ref = msgpack.unpackb(data, raw=False)
            dtype = _DTYPES.get(dt) if isinstance(dt, str) else None
            if dtype is None:  # the dtype string is outside input: not quoted
                raise ValueError("not a dtype this codec sends")
            shape = tuple(int(s) for s in shape)
            if any(s < 0 for s in shape):
                raise ValueError("negative dimension")
            if code == EXT_INLINE:
                buf = ref
            elif code == EXT_OOB:
                buf = bufs[ref]
                used.add(ref)
            else:
                raise ValueError(f"ext code {code}")
            n = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
            if memoryview(buf).nbytes != n:
                raise ValueError(f"{memoryview(buf).nbytes} bytes for shape {shape} {dtype}")
            return np.frombuffer(buf, dtype=dtype).reshape(shape)
        except Invalid:
            raise
        except Exception as e:  # any malformed array metadata is bad input
            raise Invalid("bad_array", f"array ext: {e}") from None

    try:
        raw = msgpack.unpackb(parts[0], raw=False, ext_hook=ext_hook, strict_map_key=True)
    except Invalid:
        raise
    except Exception as e:
        raise Invalid("not_msgpack", f"{type(e).__name__}: {e}") from None
    if len(used) != len(bufs):
        raise Invalid("bad_frames", f"{len(bufs)} buffer frames, {len(used)} referenced")
    if not isinstance(raw, dict) or "header" not in raw:
        raise Invalid("bad_header", "body is not a map with a header")
    names = schemas.header_fields()
    h = raw.pop("header")
    if not isinstance(h, (list, tuple)) or len(h) < len(names):
        raise Invalid("bad_header", f"header must be a list of {len(names)} items")
    header = dict(zip(names, h))
    if not isinstance(header["schema"], str):
        raise Invalid("bad_header", "schema name is not a string")
    if header["schema"] not in schemas.load_all():  # the name is outside input: not quoted
        raise Invalid("unknown_schema", f"a schema name of {len(header['schema'])} characters that this build does not know")
    s = schemas.get(header["schema"])
    if s.embedded:
        raise Invalid("unknown_schema", f"{s.name} is not a message schema")
    if header["version"] != s.version:
        raise Invalid("bad_version", f"{s.name} v{header['version']}, this build reads v{s.version}")
    if validate:
        schemas.validate("header", header)
        schemas.validate(s.name, raw)
    return Message(topic=topic, header=header, fields=raw, parts=list(parts),
                   nbytes=sum(b.nbytes for b in bufs) + memoryview(parts[0]).nbytes)


def restamp(body, shift_ns: int, pub_mono_ns: int | None = None) -> bytes:
    """The body frame with ``stamp_ns`` moved by ``shift_ns`` and ``pub_mono_ns`` replaced; every
    other byte of meaning kept (arrays stay ext values, buffers are untouched). Used by replay
    ``--restamp`` so a replayed recording looks live to latency and liveness figures."""
    keep = msgpack.unpackb(body, raw=False, ext_hook=msgpack.ExtType, strict_map_key=True)
    names = schemas.header_fields()
    h = list(keep["header"])
    h[names.index("stamp_ns")] = int(h[names.index("stamp_ns")]) + int(shift_ns)
    h[names.index("pub_mono_ns")] = int(time.monotonic_ns() if pub_mono_ns is None else pub_mono_ns)
    keep["header"] = h
    return msgpack.packb(keep, use_bin_type=True)
