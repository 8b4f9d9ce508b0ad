"""Readers of recorded Kinect v2 skeleton files: what the sensor's ``skeleton-file`` source
replays into ``sensor.bodies`` (``services/sensor/skeleton_source.py``) and what the benchmarks and
tests load (:func:`load_recording`).

Formats (detected by extension, else by content: :func:`guess_format`; all strict: any malformed
value raises :class:`~bodycast.errors.SourceError` naming file, line and field):

``kinectron-json`` (``.json``, the kinectron project's recorder)
    A JSON list of body records ``{bodyIndex, tracked, trackingId, joints: [25 x {cameraX, cameraY,
    cameraZ (metres), orientationX/Y/Z/W, depthX/Y, colorX/Y}], record_timestamp (ms), ...}``, one
    record per tracked body per capture. Consecutive records with the same ``record_timestamp``
    form one frame (distinct ``bodyIndex`` required). Records with ``tracked: false`` are left
    out of their frame. Kinectron stores no per-joint tracking state: every joint is marked 2
    (tracked). ``trackingId`` is the SDK's uint64 as a decimal string -> int. Leaf joints carry
    zero quaternions as the SDK gives them. The JSON line number of a record is reported on
    errors (the files are usually one line long, so the field path names the record too).
``labanotation-csv`` (``.csv``, Microsoft LabanotationSuite)
    One line per frame with a trailing comma: timestamp in 100 ns ticks, then 25 x (X, Y, Z
    metres, trackingState 0/1/2). Positions only: ``has_orientation`` False and zero quaternions.
    One body, tracking id 1, body number 0.
``ntu-skeleton`` (``.skeleton``, NTU RGB+D / NTU RGB+D 120)
    Whitespace-separated text: frame count; per frame a body count (0-6), per body one line of
    10 values (bodyID, clipedEdges, handLeftConfidence, handLeftState, handRightConfidence,
    handRightState, isRestricted, leanX, leanY, trackingState), a joint count (25) and 25 lines of
    12 values (x y z depthX depthY colorX colorY orientationW orientationX orientationY
    orientationZ trackingState). Quaternions are W-first in the file and come out (x, y, z, w).
    No timestamps: frames are spaced at 30 fps from 0. Body numbers (0-5) are assigned per
    tracking id on first appearance and kept while that id stays in view.

Every body is a ``body.json`` field map: ``tracking_id`` int (uint64 range), ``body_number`` int 0-5,
``position_m`` (25, 3) float32 metres in Kinect camera space (+X sensor's left, +Y up, +Z forward),
``orientation_xyzw`` (25, 4) float32, ``tracking_state`` (25,) uint8, ``has_orientation`` bool;
joints in :data:`bodycast.skeleton.JOINTS` order (all three formats store that order natively).

Calibration: these files carry no camera model, but their coordinates are Kinect v2 camera space
(the sensor's source publishes the nominal Kinect v2 calibration for them).
"""
from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
import numpy as np

from .errors import SourceError
from .skeleton import JOINTS, MAX_BODIES, N_JOINTS, TRACKED

_F32_MAX = float(np.finfo(np.float32).max)
UINT64_MAX = 2**64 - 1
NTU_FPS = 30.0
FORMATS = ("kinectron-json", "labanotation-csv", "ntu-skeleton")
_EXT = {".json": "kinectron-json", ".csv": "labanotation-csv", ".skeleton": "ntu-skeleton"}
_INT_RE = re.compile(r"[+-]?\d+\Z")


@dataclass
class RecordedFrame:
    """One frame of a skeleton file: its stamp (ns) and bodies (read-only body.json field maps)."""
    stamp_ns: int
    bodies: list[dict]
    numbers: set = field(default_factory=set)  # body numbers seen (kinectron grouping check)


def _joint(j: int) -> str:
    return f"joint {j} ({JOINTS[j]})"


def _body(tracking_id: int, body_number: int, pos, quat, state, has_orientation: bool) -> dict:
    """Assemble a read-only body.json field map (arrays float32/uint8, shapes (25,3)/(25,4)/(25,))."""
    p = np.asarray(pos, np.float32).reshape(N_JOINTS, 3)
    q = np.asarray(quat, np.float32).reshape(N_JOINTS, 4)
    s = np.asarray(state, np.uint8).reshape(N_JOINTS)
    for a in (p, q, s):
        a.setflags(write=False)
    return {"tracking_id": int(tracking_id), "body_number": int(body_number), "position_m": p,
            "orientation_xyzw": q, "tracking_state": s, "has_orientation": bool(has_orientation)}


def _float32_finite(path, value: float, line, field) -> float:
    if not math.isfinite(value) or abs(value) > _F32_MAX:
        raise SourceError(path, f"not a finite float32 number: {value!r}", line, field)
    return value


def detect_format(path: str | os.PathLike) -> str:
    """Format name of a skeleton file (one of :data:`FORMATS`): by extension, else by content."""
    p = Path(path)
    return guess_format(p, "" if p.suffix.lower() in _EXT else _read_text(p))


def guess_format(path: str | os.PathLike, text: str) -> str:
    """The one place a skeleton file's format is guessed (no I/O): by the extension of ``path``
    (:data:`_EXT`), else by the head of its ``text``: ``[`` kinectron JSON, a first line of 100+
    commas LabanotationSuite CSV, a lone integer (the frame count) NTU. Raises SourceError."""
    p = Path(path)
    fmt = _EXT.get(p.suffix.lower())
    if fmt:
        return fmt
    head = text[:4096].lstrip()
    if head.startswith("["):
        return "kinectron-json"
    first = head.split("\n", 1)[0].strip()
    if first.count(",") >= 100:
        return "labanotation-csv"
    if _INT_RE.match(first):
        return "ntu-skeleton"
    raise SourceError(p, "unknown skeleton file format (expected a kinectron .json, a LabanotationSuite .csv "
                         "or an NTU RGB+D .skeleton file)")


def _read_text(path: Path) -> str:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise SourceError(path, "no such file") from None
    except IsADirectoryError:
        raise SourceError(path, "is a directory, not a skeleton file") from None
    except OSError as e:
        raise SourceError(path, f"cannot read: {e.strerror or e}") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = data[:e.start].count(b"\n") + 1
        raise SourceError(path, "not a text file (invalid UTF-8)", line) from None


# --------------------------------------------------------------------------------------------
# kinectron JSON
# --------------------------------------------------------------------------------------------

def _json_number(path, rec: dict, key: str, line: int, where: str) -> float:
    if key not in rec:
        raise SourceError(path, "missing", line, f"{where}.{key}")
    v = rec[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise SourceError(path, f"expected a number, got {type(v).__name__} {v!r}"[:120], line, f"{where}.{key}")
    return _float32_finite(path, float(v), line, f"{where}.{key}")


def _parse_kinectron(path: Path, text: str) -> list[RecordedFrame]:
    dec = json.JSONDecoder()
    n = len(text)

    def skip_ws(i):
        while i < n and text[i] in " \t\r\n":
            i += 1
        return i

    seen = [0, 1]  # (offset, line) of the last lookup: records come in order, count incrementally

    def lineno(i):
        if i < seen[0]:
            seen[:] = [0, 1]
        seen[1] += text.count("\n", seen[0], i)
        seen[0] = i
        return seen[1]

    def bad_json(e: json.JSONDecodeError):
        return SourceError(path, f"invalid JSON: {e.msg} (column {e.colno})", e.lineno)

    i = skip_ws(0)
    if i >= n or text[i] != "[":
        raise SourceError(path, "expected a JSON list of kinectron body records", lineno(i))
    i = skip_ws(i + 1)
    records: list[tuple[int, object]] = []
    if i < n and text[i] == "]":
        i += 1
    else:
        while True:
            try:
                obj, j = dec.raw_decode(text, i)
            except json.JSONDecodeError as e:
                raise bad_json(e) from None
            records.append((lineno(i), obj))
            i = skip_ws(j)
            if i < n and text[i] == ",":
                i = skip_ws(i + 1)
                continue
            if i < n and text[i] == "]":
                i += 1
                break
            raise SourceError(path, "invalid JSON: expected ',' or ']' after a record"
                              if i < n else "unexpected end of file (truncated JSON list)", lineno(i))
    if skip_ws(i) != n:
        raise SourceError(path, "extra data after the JSON list", lineno(skip_ws(i)))
    if not records:
        raise SourceError(path, "no body records")

    frames: list[RecordedFrame] = []
    last_ms = None
    for r, (line, rec) in enumerate(records):
        where = f"[{r}]"
        if not isinstance(rec, dict):
            raise SourceError(path, f"expected a body record (JSON object), got {type(rec).__name__}", line, where)
        ms = _json_number(path, rec, "record_timestamp", line, where)
        if last_ms is not None and ms < last_ms:
            raise SourceError(path, f"timestamp goes backwards ({ms:g} ms after {last_ms:g} ms)", line,
                              f"{where}.record_timestamp")
        bi = rec.get("bodyIndex")
        if isinstance(bi, bool) or not isinstance(bi, int) or not 0 <= bi < MAX_BODIES:
            raise SourceError(path, f"expected an integer 0-5, got {bi!r}"[:120], line, f"{where}.bodyIndex")
        tid = rec.get("trackingId")
        if isinstance(tid, str) and _INT_RE.match(tid.strip()):
            tid = int(tid.strip())
        if isinstance(tid, bool) or not isinstance(tid, int) or not 0 <= tid <= UINT64_MAX:
            raise SourceError(path, f"expected an unsigned 64-bit integer (or its decimal string), got {tid!r}"[:120],
                              line, f"{where}.trackingId")
        tracked = rec.get("tracked", True)
        if not isinstance(tracked, bool):
            raise SourceError(path, f"expected true/false, got {tracked!r}"[:120], line, f"{where}.tracked")
        joints = rec.get("joints")
        if not isinstance(joints, list):
            raise SourceError(path, "missing or not a list", line, f"{where}.joints")
        if len(joints) != N_JOINTS:
            raise SourceError(path, f"expected {N_JOINTS} joints, got {len(joints)}", line, f"{where}.joints")
        pos = np.empty((N_JOINTS, 3))
        quat = np.empty((N_JOINTS, 4))
        for j, jd in enumerate(joints):
            jw = f"{where}.joints[{j}]"
            if not isinstance(jd, dict):
                raise SourceError(path, f"expected a joint object, got {type(jd).__name__}", line, jw)
            pos[j] = [_json_number(path, jd, k, line, jw) for k in ("cameraX", "cameraY", "cameraZ")]
            quat[j] = [_json_number(path, jd, k, line, jw)
                       for k in ("orientationX", "orientationY", "orientationZ", "orientationW")]
        if frames and last_ms == ms:
            frame = frames[-1]
        else:
            frame = RecordedFrame(int(round(ms * 1_000_000)), [])
            frames.append(frame)
        if bi in frame.numbers:
            raise SourceError(path, f"body {bi} appears twice at {ms:g} ms", line, f"{where}.bodyIndex")
        frame.numbers.add(bi)
        last_ms = ms
        if tracked:
            frame.bodies.append(_body(tid, bi, pos, quat, np.full(N_JOINTS, TRACKED), True))
    return frames


# --------------------------------------------------------------------------------------------
# LabanotationSuite CSV
# --------------------------------------------------------------------------------------------

_FLOAT_RE = re.compile(r"\s*[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?\s*\Z")


def _csv_float(path, s: str, line: int, field: str) -> float:
    """A decimal number (no NaN/inf, no hex, no underscores) that fits float32."""
    if not _FLOAT_RE.match(s):
        try:
            v = float(s)
        except ValueError:
            raise SourceError(path, f"not a number: {s!r}"[:120], line, field) from None
        if math.isfinite(v):  # e.g. '1_0'
            raise SourceError(path, f"not a plain decimal number: {s!r}"[:120], line, field)
    return _float32_finite(path, float(s), line, field)


def _csv_field_name(k: int) -> str:
    """Name of value k of a LabanotationSuite CSV line (0 = timestamp)."""
    if k == 0:
        return "timestamp"
    if k > 4 * N_JOINTS:
        return f"after {_joint(N_JOINTS - 1)} trackingState"
    j, a = divmod(k - 1, 4)
    return f"{_joint(j)} {('X', 'Y', 'Z', 'trackingState')[a]}"


def _state(path, s: str, line: int, field: str) -> int:
    s = s.strip()
    if not _INT_RE.match(s) or int(s) not in (0, 1, 2):
        raise SourceError(path, f"expected a tracking state 0, 1 or 2, got {s!r}"[:120], line, field)
    return int(s)


def _parse_csv(path: Path, text: str) -> list[RecordedFrame]:
    lines = text.split("\n")
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise SourceError(path, "empty file")
    n_vals = 1 + 4 * N_JOINTS
    frames: list[RecordedFrame] = []
    last = None
    for ln, raw in enumerate(lines, 1):
        row = raw.rstrip("\r").split(",")
        if row and not row[-1].strip():  # the trailing comma
            row.pop()
        if len(row) != n_vals or not raw.strip():
            got = 0 if not raw.strip() else len(row)
            raise SourceError(path, f"expected {n_vals} values (timestamp + 25 x X,Y,Z,trackingState), got {got}"
                              + (" (empty line)" if not got else " (truncated line?)" if got < n_vals else ""), ln,
                              _csv_field_name(min(got, n_vals)))
        ts = row[0].strip()
        if not _INT_RE.match(ts) or int(ts) < 0:
            raise SourceError(path, f"expected a non-negative integer count of 100 ns ticks, got {ts!r}"[:120], ln,
                              "timestamp")
        ticks = int(ts)
        if last is not None and ticks <= last:
            raise SourceError(path, f"timestamp not increasing ({ticks} after {last})", ln, "timestamp")
        last = ticks
        pos = np.empty((N_JOINTS, 3))
        state = np.empty(N_JOINTS, np.uint8)
        for j in range(N_JOINTS):
            c = 1 + 4 * j
            for a in range(3):
                pos[j, a] = _csv_float(path, row[c + a], ln, _csv_field_name(c + a))
            state[j] = _state(path, row[c + 3], ln, _csv_field_name(c + 3))
        frames.append(RecordedFrame(ticks * 100, [_body(1, 0, pos, np.zeros((N_JOINTS, 4)), state, False)]))
    return frames


# --------------------------------------------------------------------------------------------
# NTU RGB+D .skeleton
# --------------------------------------------------------------------------------------------

_NTU_BODY = ("bodyID", "clipedEdges", "handLeftConfidence", "handLeftState", "handRightConfidence",
             "handRightState", "isRestricted", "leanX", "leanY", "trackingState")
_NTU_BODY_INT = (True, True, True, True, True, True, True, False, False, True)
_NTU_JOINT = ("x", "y", "z", "depthX", "depthY", "colorX", "colorY", "orientationW", "orientationX",
              "orientationY", "orientationZ", "trackingState")


class _Lines:
    """Non-blank-line reader with 1-based line numbers, for the NTU parser."""

    def __init__(self, path: Path, text: str):
        self.path = path
        self.lines = text.split("\n")
        self.i = 0

    def next(self, what: str) -> tuple[int, list[str]]:
        while self.i < len(self.lines):
            self.i += 1
            toks = self.lines[self.i - 1].split()
            if toks:
                return self.i, toks
        raise SourceError(self.path, f"unexpected end of file: expected {what} (file truncated?)",
                          len(self.lines), what.split(" (")[0])

    def rest(self) -> int | None:
        while self.i < len(self.lines):
            self.i += 1
            if self.lines[self.i - 1].strip():
                return self.i
        return None


def _ntu_int(path, s: str, line, field, lo=None, hi=None) -> int:
    if not _INT_RE.match(s):
        raise SourceError(path, f"expected an integer, got {s!r}"[:120], line, field)
    v = int(s)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise SourceError(path, f"{v} out of range {lo}..{hi}", line, field)
    return v


def _ntu_count(rd: _Lines, what: str, lo: int, hi: int | None) -> int:
    line, toks = rd.next(what)
    if len(toks) != 1:
        raise SourceError(rd.path, f"expected a single integer ({what}), got {len(toks)} values", line, what)
    return _ntu_int(rd.path, toks[0], line, what, lo, hi)


def _parse_ntu(path: Path, text: str) -> list[RecordedFrame]:
    rd = _Lines(path, text)
    n_frames = _ntu_count(rd, "frame count", 0, None)
    frames: list[RecordedFrame] = []
    slots: dict[int, int] = {}  # tracking id -> body number
    for f in range(n_frames):
        line, toks = rd.next(f"body count (frame {f})")
        if len(toks) != 1:
            raise SourceError(path, f"expected a single integer (body count of frame {f}), got {len(toks)} values",
                              line, "body count")
        n_bodies = _ntu_int(path, toks[0], line, "body count", 0, None)
        if n_bodies > MAX_BODIES:
            raise SourceError(path, f"frame {f} has {n_bodies} bodies, at most {MAX_BODIES} allowed", line, "body count")
        bodies = []
        ids_here = []
        for b in range(n_bodies):
            line, toks = rd.next(f"body info (frame {f} body {b})")
            if len(toks) != len(_NTU_BODY):
                raise SourceError(path, f"expected {len(_NTU_BODY)} body values ({' '.join(_NTU_BODY)}), got {len(toks)}",
                                  line, _NTU_BODY[min(len(toks), len(_NTU_BODY) - 1)])
            vals = []
            for k, (name, is_int) in enumerate(zip(_NTU_BODY, _NTU_BODY_INT)):
                if is_int:
                    vals.append(_ntu_int(path, toks[k], line, name))
                else:
                    vals.append(_csv_float(path, toks[k], line, name))
            tid = vals[0]
            if not 0 <= tid <= UINT64_MAX:
                raise SourceError(path, f"{tid} is not an unsigned 64-bit tracking id", line, "bodyID")
            if tid in ids_here:
                raise SourceError(path, f"body {tid} appears twice in frame {f}", line, "bodyID")
            ids_here.append(tid)
            nj = _ntu_count(rd, f"joint count (frame {f} body {b})", 0, None)
            if nj != N_JOINTS:
                raise SourceError(path, f"expected {N_JOINTS} joints, got {nj}", rd.i, "joint count")
            pos = np.empty((N_JOINTS, 3))
            quat = np.empty((N_JOINTS, 4))
            state = np.empty(N_JOINTS, np.uint8)
            for j in range(N_JOINTS):
                line, toks = rd.next(f"joint line ({_joint(j)} of frame {f} body {b})")
                if len(toks) != len(_NTU_JOINT):
                    raise SourceError(path, f"expected {len(_NTU_JOINT)} joint values ({' '.join(_NTU_JOINT)}), got "
                                      f"{len(toks)}", line, f"{_joint(j)} {_NTU_JOINT[min(len(toks), 11)]}")
                v = [_csv_float(path, toks[k], line, f"{_joint(j)} {_NTU_JOINT[k]}") for k in range(11)]
                pos[j] = v[0:3]
                quat[j] = (v[8], v[9], v[10], v[7])  # file W, X, Y, Z -> x, y, z, w
                state[j] = _state(path, toks[11], line, f"{_joint(j)} trackingState")
            bodies.append((tid, pos, quat, state))
        # body numbers: keep each id's slot while it stays; new ids take the lowest free slot
        slots = {t: s for t, s in slots.items() if t in ids_here}
        used = set(slots.values())
        out = []
        for tid, pos, quat, state in bodies:
            if tid not in slots:
                slots[tid] = min(set(range(MAX_BODIES)) - used)
                used.add(slots[tid])
            out.append(_body(tid, slots[tid], pos, quat, state, True))
        frames.append(RecordedFrame(int(round(f * 1e9 / NTU_FPS)), out))
    extra = rd.rest()
    if extra is not None:
        raise SourceError(path, f"extra data after the {n_frames} frames the header announces", extra, "frame count")
    return frames


_PARSERS = {"kinectron-json": _parse_kinectron, "labanotation-csv": _parse_csv, "ntu-skeleton": _parse_ntu}


def read_skeleton_file(path: str | os.PathLike, fmt: str | None = None) -> tuple[str, list[RecordedFrame]]:
    """Parse a skeleton file -> (format name, frames with ``stamp_ns`` and body field maps)."""
    p = Path(path)
    if fmt is not None and fmt not in _PARSERS:
        raise SourceError(p, f"unknown skeleton format {fmt!r} (one of {', '.join(FORMATS)})")
    text = _read_text(p)
    fmt = fmt or guess_format(p, text)
    frames = _PARSERS[fmt](p, text)
    if not frames:
        raise SourceError(p, "no frames")
    return fmt, frames


def load_recording(path: str | os.PathLike) -> list[tuple[int, list[dict]]]:
    """[(stamp_ns, bodies)] of a skeleton file in file order: every frame's recorded stamp (ns) and
    its body field maps (see module docstring; each a fresh dict of read-only arrays). Raises
    :class:`SourceError` on a bad file."""
    return [(int(f.stamp_ns), [dict(b) for b in f.bodies]) for f in read_skeleton_file(path)[1]]
