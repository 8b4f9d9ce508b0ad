"""A .NET-BinaryFormatter-like writer: the framing the thesis's C# classes had on its TCP stream.

The thesis (chapter 7) sent C# objects through .NET binary serialization (MS-NRBF). This writes
an object graph with the same record layouts, so a baseline's framed size can be set beside the
thesis's measured one (the 1,400 B of skeleton numbers became 3,558 B on its wire):

* ``SerializationHeaderRecord`` (record type 0: root id, header id -1, version 1.0; 17 B), one
  ``BinaryLibrary`` (12: id, the assembly name ``Assembly-CSharp, ...``) and ``MessageEnd`` (11).
* A class instance (:class:`Obj`): ``ClassWithMembersAndTypes`` (5: object id, class name, member
  count, member names, one BinaryTypeEnum byte per member and its additional type info, library id)
  the first time its class appears, ``ClassWithId`` (1: object id, metadata id) after; then its
  members' values: ``float`` as Single (4 B), ``int`` as Int32 (4 B), everything else as a
  ``MemberReference`` (9: id) whose record follows after the object (breadth first, as .NET does).
* ``int32`` arrays and ``bytes``: ``ArraySinglePrimitive`` (15: id, length, PrimitiveTypeEnum,
  raw little-endian values).
* An array of vectors (:class:`Structs`: Unity's Vector3/Quaternion are not serializable, so the
  C# side needs ``[Serializable]`` structs of floats — ``SerializableVector3`` with x, y, z): a
  ``BinaryArray`` (7: id, single, rank 1, length, BinaryTypeEnum Class + ClassTypeInfo) followed by
  one struct record per element (the class record once, then 9 B ``ClassWithId`` + the floats).
* A list of :class:`Obj`: a ``BinaryArray`` of class type with each element's records inline.

Strings are ``LengthPrefixedString`` (7-bit varint length + UTF-8). Every object, array and
struct element gets an int32 id from one counter (1 = the root). What the thesis's classes were
called is not known; the names here are what such a C# program would plausibly use, and they
count toward the size as names do in .NET's format.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field

import numpy as np

LIBRARY = "Assembly-CSharp, Version=0.0.0.0, Culture=neutral, PublicKeyToken=null"
# RecordTypeEnum
HEADER, CLASS_WITH_ID, CLASS_WITH_MEMBERS_AND_TYPES, BINARY_ARRAY = 0, 1, 5, 7
MEMBER_REFERENCE, MESSAGE_END, BINARY_LIBRARY, ARRAY_SINGLE_PRIMITIVE = 9, 11, 12, 15
# BinaryTypeEnum
BT_PRIMITIVE, BT_CLASS, BT_PRIMITIVE_ARRAY = 0, 4, 7
# PrimitiveTypeEnum
PT_BYTE, PT_INT32, PT_SINGLE = 2, 8, 11


@dataclass
class Structs:
    """An array of a serializable struct of floats: ``type_name`` (e.g. ``SerializableVector3``),
    ``members`` (e.g. ``("x", "y", "z")``), ``values`` (N, len(members)) float32."""
    type_name: str
    members: tuple[str, ...]
    values: np.ndarray


@dataclass
class Obj:
    """A class instance: ``members`` [(name, value)] with float, int, (N,) int32 ndarray, bytes,
    :class:`Structs` or list of :class:`Obj` values."""
    type_name: str
    members: list = field(default_factory=list)


def lps(s: str) -> bytes:
    """LengthPrefixedString: 7-bit varint byte length, then UTF-8."""
    b = s.encode()
    n, out = len(b), bytearray()
    while True:
        out.append((n & 0x7F) | (0x80 if n > 0x7F else 0))
        n >>= 7
        if not n:
            return bytes(out) + b


def _i32(*v: int) -> bytes:
    return struct.pack(f"<{len(v)}i", *v)


def _member_type(v) -> tuple[int, bytes]:
    """(BinaryTypeEnum, additional type info) of one member value."""
    if isinstance(v, float):
        return BT_PRIMITIVE, bytes([PT_SINGLE])
    if isinstance(v, int):
        return BT_PRIMITIVE, bytes([PT_INT32])
    if isinstance(v, (bytes, bytearray)):
        return BT_PRIMITIVE_ARRAY, bytes([PT_BYTE])
    if isinstance(v, np.ndarray):
        return BT_PRIMITIVE_ARRAY, bytes([PT_INT32])
    if isinstance(v, Structs):
        return BT_CLASS, lps(v.type_name + "[]") + _i32(_LIB_ID)
    if isinstance(v, list):
        return BT_CLASS, lps((v[0].type_name if v else "Object") + "[]") + _i32(_LIB_ID)
    raise TypeError(f"no NRBF member type for {type(v).__name__}")


_LIB_ID = 2  # the one library's id (the root object is 1)


class Writer:
    """One document: :meth:`document` returns its bytes."""

    def __init__(self):
        self._next = _LIB_ID + 1
        self._meta: dict[str, int] = {}  # class name -> object id of the record that declared it
        self._pending: list = []
        self.out = bytearray()

    def _id(self) -> int:
        self._next += 1
        return self._next - 1

    def document(self, root: Obj) -> bytes:
        self.out += bytes([HEADER]) + _i32(1, -1, 1, 0)
        self.out += bytes([BINARY_LIBRARY]) + _i32(_LIB_ID) + lps(LIBRARY)
        self._object(root, 1)
        while self._pending:
            oid, v = self._pending.pop(0)
            self._array(oid, v)
        self.out.append(MESSAGE_END)
        return bytes(self.out)

    def _class_record(self, oid: int, name: str, members: list[tuple[str, bytes, int]]) -> None:
        """ClassWithMembersAndTypes (first time) or ClassWithId for class ``name``; ``members`` are
        (name, additional info, BinaryTypeEnum)."""
        if name in self._meta:
            self.out += bytes([CLASS_WITH_ID]) + _i32(oid, self._meta[name])
            return
        self._meta[name] = oid
        self.out += bytes([CLASS_WITH_MEMBERS_AND_TYPES]) + _i32(oid) + lps(name) + _i32(len(members))
        for m, _, _ in members:
            self.out += lps(m)
        self.out += bytes(bt for _, _, bt in members)
        for _, info, _ in members:
            self.out += info
        self.out += _i32(_LIB_ID)

    def _object(self, o: Obj, oid: int) -> None:
        types = [(name, *_member_type(v)[::-1]) for name, v in o.members]
        self._class_record(oid, o.type_name, types)
        for _, v in o.members:
            if isinstance(v, float):
                self.out += struct.pack("<f", v)
            elif isinstance(v, int):
                self.out += _i32(v)
            else:
                ref = self._id()
                self.out += bytes([MEMBER_REFERENCE]) + _i32(ref)
                self._pending.append((ref, v))

    def _array(self, oid: int, v) -> None:
        if isinstance(v, (bytes, bytearray)):
            self.out += bytes([ARRAY_SINGLE_PRIMITIVE]) + _i32(oid, len(v)) + bytes([PT_BYTE]) + bytes(v)
        elif isinstance(v, np.ndarray):
            a = np.ascontiguousarray(v, "<i4").reshape(-1)
            self.out += bytes([ARRAY_SINGLE_PRIMITIVE]) + _i32(oid, len(a)) + bytes([PT_INT32]) + a.tobytes()
        elif isinstance(v, Structs):
            vals = np.ascontiguousarray(v.values, "<f4").reshape(len(v.values), len(v.members))
            self.out += (bytes([BINARY_ARRAY]) + _i32(oid) + bytes([0]) + _i32(1, len(vals)) + bytes([BT_CLASS])
                         + lps(v.type_name) + _i32(_LIB_ID))
            start = 0
            if len(vals) and v.type_name not in self._meta:  # the first element declares the struct
                self._class_record(self._id(), v.type_name,
                                   [(m, bytes([PT_SINGLE]), BT_PRIMITIVE) for m in v.members])
                self.out += vals[0].tobytes()
                start = 1
            rest = vals[start:]
            if len(rest):
                rec = np.zeros(len(rest), [("t", "u1"), ("id", "<i4"), ("meta", "<i4"), ("v", "<f4", (len(v.members),))])
                rec["t"] = CLASS_WITH_ID
                rec["id"] = np.arange(self._next, self._next + len(rest))
                self._next += len(rest)
                rec["meta"] = self._meta[v.type_name]
                rec["v"] = rest
                self.out += rec.tobytes()
        elif isinstance(v, list):
            name = v[0].type_name if v else "Object"
            self.out += (bytes([BINARY_ARRAY]) + _i32(oid) + bytes([0]) + _i32(1, len(v)) + bytes([BT_CLASS])
                         + lps(name) + _i32(_LIB_ID))
            for o in v:
                self._object(o, self._id())
        else:
            raise TypeError(f"no NRBF array for {type(v).__name__}")


def serialize(root: Obj) -> bytes:
    """The NRBF document of ``root`` (see the module docstring)."""
    return Writer().document(root)
