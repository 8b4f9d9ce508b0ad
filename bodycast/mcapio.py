"""MCAP files of bodycast messages: zstd chunks, JSON Schema text, message encoding ``msgpack``.

One MCAP message = ``msgpack.packb([body, *buffers])``: the exact frames of one bus message
(:mod:`bodycast.codec`) after the topic and transport frames, so record -> replay -> record keeps
payloads byte-identical. Channel metadata: ``latched`` ("true"/"false") and ``schema_version``.
``log_time`` = receive wall clock (ns); ``publish_time`` = the header's ``stamp_ns``.

The writer flushes a chunk at least every ``flush_interval_s`` so a process killed mid-recording
(SIGKILL, power loss) loses at most that much; :func:`read` stops cleanly at the last complete
record of a truncated file and reports it through :class:`ReadResult`.

A full disk (or any refused write) never leaves a half-written file: the MCAP library writes
into memory, :class:`Writer` alone writes the disk, one whole chunk (with its message indexes)
at a time. When a write fails, the file is cut back to the end of the last whole chunk, the
writer's indexes are rolled back to it, and the summary and footer are written into the room
of a reserve file kept beside it (``.NAME.reserve``, sized for the summary, removed when the
file is closed); then :class:`WriteStopped` says how many messages the file holds.

A series (``bodycast record --split-size/--split-duration``) is ``STEM_0000.mcap``,
``STEM_0001.mcap``, ... (:func:`part_path`), each a finished MCAP with its own summary;
:func:`series` finds one from a folder, several files or its first file, :func:`read_series`
reads it in order.
"""
from __future__ import annotations

import copy
import errno
import os
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import msgpack
from mcap.data_stream import RecordBuilder
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import Channel, DataEnd, Footer
from mcap.writer import CompressionType, Writer as _McapWriter

from . import registry
from . import schema as schemas
from .errors import ReasonError

PROFILE = "bodycast"
MAGIC = b"\x89MCAP0\r\n"


def pack_parts(parts) -> bytes:
    return msgpack.packb([bytes(memoryview(p).cast("B")) if not isinstance(p, bytes) else p for p in parts])


class RecordingError(ReasonError):
    """A file that is not a bodycast recording. ``reason``: ``not_mcap`` (no MCAP magic) or
    ``not_bodycast`` (a message that is not a msgpack list of frames). The message never quotes
    the file's bytes."""


def unpack_parts(data: bytes) -> list[bytes]:
    try:
        parts = msgpack.unpackb(data, raw=False)
    except Exception:
        parts = None
    if not isinstance(parts, list) or not all(isinstance(p, bytes) for p in parts):
        raise RecordingError("not_bodycast", "an MCAP message is not a msgpack list of frames")
    return parts


def _why(e: Exception) -> tuple[str, str]:
    """(reason, one fixed line) for what stopped a read; never the library's text, which can
    quote the file's bytes (a record's fields)."""
    name = type(e).__name__
    if name in ("EndOfFile", "EOFError", "error"):  # struct.error: a record cut short
        return "truncated", f"{name}: the file ends inside a record (writer killed before its footer)"
    if name == "CRCValidationError":
        return "bad_crc", f"{name}: a chunk's CRC does not match its data"
    if name == "RecordLengthLimitExceeded":
        return "bad_record", f"{name}: a record longer than 4 GiB"
    if name == "UnsupportedCompressionError":
        return "bad_record", f"{name}: a chunk in an unknown compression"
    return "bad_record", f"{name}: a record that does not parse"


class WriteStopped(OSError):
    """The disk refused a write (full, quota, I/O error); the writer has already closed the file.

    ``messages`` / ``file_bytes``: what the file holds (every message of every whole chunk written
    before the failure); ``finished``: True when its summary and footer were written too (else it
    ends at its last whole chunk and reads as truncated)."""

    def __init__(self, path: str, cause: OSError, messages: int, file_bytes: int, finished: bool):
        self.path, self.cause, self.messages, self.file_bytes, self.finished = path, cause, messages, file_bytes, finished
        full = cause.errno in (errno.ENOSPC, errno.EDQUOT)
        what = "disk full" if full else f"write failed ({os.strerror(cause.errno) if cause.errno else cause})"
        tail = ("the file is finished and readable" if finished else
                "nothing could be written: no file was left" if not file_bytes else
                "no room left for its summary: the file ends at its last whole chunk (read as truncated)")
        super().__init__(cause.errno, f"{what} after {messages} messages ({file_bytes / 1e6:.1f} MB) in {path}; {tail}")

    def __str__(self) -> str:
        return self.args[1]


class _Memory:
    """The stream the MCAP library writes into: bytes held until :meth:`Writer._commit` writes
    them; ``tell()`` is the offset they will have in the file."""

    def __init__(self, offset: int = 0):
        self.buf = bytearray()
        self.base = offset

    def write(self, b) -> int:
        self.buf += b
        return len(b)

    def tell(self) -> int:
        return self.base + len(self.buf)

    def flush(self) -> None:
        pass


def _write_all(fd: int, data) -> None:
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


class Writer:
    """Append bodycast messages to an MCAP file. Topics must be in the registry.

    ``reserve=True`` keeps the summary's room reserved on the same disk (see the module
    docstring), so a full disk still ends in a finished file. :meth:`write`, :meth:`tick`,
    :meth:`flush` and :meth:`close` raise :class:`WriteStopped` when the disk refuses a write:
    the file is closed by then, and the writer takes no more messages."""

    RESERVE_STEP = 16 * 1024

    def __init__(self, path: str, flush_interval_s: float = 1.0, chunk_size: int = 4 * 1024 * 1024,
                 reserve: bool = True):
        self.path = str(path)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._closed = False
        self._mem = _Memory()
        self._w = _McapWriter(self._mem, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._w.start(profile=PROFILE, library="bodycast")
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self.flush_interval_s = flush_interval_s
        self._last_flush = time.monotonic()
        self.messages = 0  # accepted
        self.bytes = 0  # accepted message data
        self._flushed = 0
        self.file_bytes = 0  # on disk: whole chunks only
        self._pending = 0  # message bytes accepted since the last whole chunk reached the disk
        self._committed = (copy.deepcopy(self._stats), 0, 0)  # (statistics, chunk indexes, messages) on disk
        self._meta_bytes = 0  # schema and channel records: the summary repeats them
        self._reserve_path = str(Path(self.path).with_name(f".{Path(self.path).name}.reserve")) if reserve else ""
        self._reserve_fd = -1
        self._reserved = 0
        try:
            if reserve:
                self._reserve_fd = os.open(self._reserve_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            self._commit()
        except OSError:
            self._release_reserve()
            if not self._closed:
                os.close(self._fd)
            raise

    # the MCAP writer's own indexes, rolled back to the last whole chunk when a write fails
    @property
    def _stats(self):
        return self._w._Writer__statistics

    @property
    def _chunk_indexes(self) -> list:
        return self._w._Writer__chunk_indices

    @property
    def size(self) -> int:
        """Bytes on disk plus the message bytes not yet written (an upper bound on the file's
        size if it were flushed now, before compression)."""
        return self.file_bytes + self._pending + len(self._mem.buf)

    def _channel(self, topic: str) -> int:
        if topic not in self._channels:
            t = registry.load().topic(topic)
            if t.schema not in self._schemas:
                s = schemas.get(t.schema)
                text = schemas.to_json_schema(s.name).encode()
                self._meta_bytes += len(text) + len(s.name) + 64
                self._schemas[t.schema] = self._w.register_schema(
                    name=f"bodycast.{s.name}", encoding="jsonschema", data=text)
            self._meta_bytes += len(topic) + 128
            self._channels[topic] = self._w.register_channel(
                topic=topic, message_encoding="msgpack", schema_id=self._schemas[t.schema],
                metadata={"latched": "true" if t.latched else "false",
                          "schema_version": str(schemas.get(t.schema).version)})
        return self._channels[topic]

    def write(self, topic: str, parts, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        if self._closed:
            raise ValueError(f"{self.path} is closed")
        data = pack_parts(parts)
        ch = self._channel(topic)
        seq = self._seq.get(topic, 0)
        self._seq[topic] = seq + 1
        self._w.add_message(channel_id=ch, log_time=int(log_time_ns), data=data,
                            publish_time=int(log_time_ns if publish_time_ns is None else publish_time_ns), sequence=seq)
        self.messages += 1
        self.bytes += len(data)
        self._pending += len(data)
        if self._mem.buf:  # the library closed a full chunk: it goes to the disk whole
            self._commit()
        if time.monotonic() - self._last_flush >= self.flush_interval_s:
            self.flush()

    def tick(self) -> None:
        """Flush if ``flush_interval_s`` has passed; call it while idle so a quiet topic's
        last messages reach the disk too."""
        if not self._closed and self.messages != self._flushed and \
                time.monotonic() - self._last_flush >= self.flush_interval_s:
            self.flush()

    def flush(self) -> None:
        """Finish the chunk in progress and write it out (to the OS; no fsync)."""
        self._w.flush()
        self._commit()
        self._last_flush = time.monotonic()
        self._flushed = self.messages

    def _commit(self) -> None:
        """Write what the library produced (whole records) to the disk, then remember the
        library's indexes as they are now: the point a failed write rolls back to."""
        if self._mem.buf:
            try:
                _write_all(self._fd, self._mem.buf)
            except OSError as e:
                self._stop(e)
            self.file_bytes = self._mem.tell()
            self._mem.base, self._mem.buf = self.file_bytes, bytearray()
        self._pending = 0
        self._committed = (copy.deepcopy(self._stats), len(self._chunk_indexes), self._stats.message_count)
        if self._reserve_fd >= 0:
            need = self._summary_bound()
            if need > self._reserved:
                size = (need // self.RESERVE_STEP + 2) * self.RESERVE_STEP
                try:
                    _allocate(self._reserve_fd, size)
                except OSError as e:
                    self._stop(e)
                self._reserved = size

    def _summary_bound(self) -> int:
        """Bytes the summary section, data end and footer can take (over-estimated)."""
        nch = max(1, len(self._channels))
        return 2048 + self._meta_bytes + (len(self._chunk_indexes) + 2) * (128 + 12 * nch) + 32 * nch

    def _stop(self, cause: OSError) -> None:
        """A write failed: cut the file back to its last whole chunk, roll the indexes back, free
        the reserve and finish the file in its room. Raises WriteStopped."""
        stats, n_chunks, n_msgs = self._committed
        self._closed = True
        finished = False
        if self.file_bytes == 0:  # not even the magic and header made it: no file rather than a broken one
            os.close(self._fd)
            self._release_reserve()
            try:
                os.unlink(self.path)
            except OSError:
                pass
            raise WriteStopped(self.path, cause, 0, 0, False) from None
        try:
            os.ftruncate(self._fd, self.file_bytes)
            os.lseek(self._fd, self.file_bytes, os.SEEK_SET)
            self._release_reserve()
            self._w._Writer__statistics = stats
            del self._chunk_indexes[n_chunks:]
            self._w._Writer__chunk_builder.reset()
            self._mem.base, self._mem.buf = self.file_bytes, bytearray()
            self._w._Writer__summary_offsets.clear()  # a finish that failed half-way starts again
            try:
                self._w.finish()
                _write_all(self._fd, self._mem.buf)
                finished = True
            except OSError:  # no room for the summary: a data end and a footer without one
                os.ftruncate(self._fd, self.file_bytes)
                os.lseek(self._fd, self.file_bytes, os.SEEK_SET)
                rb = RecordBuilder()
                DataEnd(0).write(rb)
                Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(rb)
                try:
                    _write_all(self._fd, rb.end() + MAGIC)
                    finished = True
                except OSError:
                    os.ftruncate(self._fd, self.file_bytes)
            self.file_bytes = os.lseek(self._fd, 0, os.SEEK_END)
        finally:
            os.close(self._fd)
        raise WriteStopped(self.path, cause, n_msgs, self.file_bytes, finished) from None

    def _release_reserve(self) -> None:
        if self._reserve_fd >= 0:
            os.close(self._reserve_fd)
            self._reserve_fd = -1
            try:
                os.unlink(self._reserve_path)
            except OSError:
                pass

    def close(self) -> None:
        """Write the last chunk, then the summary and footer into the reserve's room."""
        if self._closed:
            return
        self.flush()
        self._release_reserve()  # its room is what the summary needs
        try:
            self._w.finish()
            _write_all(self._fd, self._mem.buf)
        except OSError as e:
            self._stop(e)
        self._closed = True
        os.close(self._fd)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _allocate(fd: int, size: int) -> None:
    """Make ``fd``'s file hold ``size`` bytes of real disk space (not a sparse hole)."""
    try:
        os.posix_fallocate(fd, 0, size)
    except OSError as e:
        if e.errno in (errno.ENOSPC, errno.EDQUOT):
            raise
        os.lseek(fd, 0, os.SEEK_SET)  # a file system without fallocate: write the bytes
        _write_all(fd, bytes(size))


@dataclass
class Record:
    topic: str
    parts: list  # [body, *buffers], bytes
    log_time_ns: int
    publish_time_ns: int
    latched: bool


@dataclass
class ReadResult:
    """Filled in while :func:`read` iterates; final once the iterator is exhausted."""
    truncated: bool = False
    error: str = ""
    reason: str = ""  # truncated | bad_crc | bad_record, when truncated
    channels: dict = field(default_factory=dict)  # topic -> {"latched": bool, "schema": name}


def check_magic(path: str) -> None:
    """Raise RecordingError unless ``path`` starts with the MCAP magic (OSError if unreadable)."""
    with open(path, "rb") as f:
        head = f.read(len(MAGIC))
    if head != MAGIC:
        raise RecordingError("not_mcap", f"{path}: not an MCAP file ({'empty' if not head else 'no MCAP magic'})")


def read(path: str, topics: list[str] | None = None, result: ReadResult | None = None) -> Iterator[Record]:
    """Messages in file order. A file cut off mid-write ends the iteration at its last complete
    record and sets ``result.truncated`` (and ``reason``, ``error``) instead of raising. A file
    that is not MCAP, or whose messages are not bodycast frame lists, raises RecordingError (a
    ValueError); a missing file raises OSError."""
    result = result if result is not None else ReadResult()
    want = set(topics) if topics else None
    chans: dict[int, Channel] = {}
    check_magic(path)
    with open(path, "rb") as f:
        it = NonSeekingReader(f, validate_crcs=True).iter_messages(log_time_order=False)
        while True:
            try:
                sch, ch, msg = next(it)
            except StopIteration:
                break
            except Exception as e:  # EOF inside a record, bad CRC, missing footer
                result.truncated = True
                result.reason, result.error = _why(e)
                break
            if ch.id not in chans:
                chans[ch.id] = ch
                result.channels[ch.topic] = {"latched": ch.metadata.get("latched") == "true",
                                             "schema": sch.name if sch else ""}
            if want is not None and ch.topic not in want:
                continue
            try:
                parts = unpack_parts(msg.data)
            except RecordingError as e:
                raise RecordingError(e.reason, f"{path}: not a bodycast recording (channel {ch.id}: {e.detail})") from None
            yield Record(ch.topic, parts, msg.log_time, msg.publish_time, ch.metadata.get("latched") == "true")


def channels(path: str) -> dict:
    """topic -> {"latched": bool, "schema": name} of every channel in the file: from the summary
    section when the file was finished, else by reading it through (a truncated file)."""
    check_magic(path)
    try:
        with open(path, "rb") as f:
            summ = SeekingReader(f, validate_crcs=True).get_summary()
        if summ is not None and summ.channels:
            return {c.topic: {"latched": c.metadata.get("latched") == "true",
                              "schema": summ.schemas[c.schema_id].name if c.schema_id in summ.schemas else ""}
                    for c in summ.channels.values()}
    except Exception:  # no footer / summary: fall back to a scan
        pass
    res = ReadResult()
    for _ in read(path, result=res):
        pass
    return dict(res.channels)


# ---------------------------------------------------------------- series of split files
PART_RE = re.compile(r"^(?P<stem>.*)_(?P<index>\d{4,})\.mcap$")


def part_path(path: str, index: int) -> str:
    """Part ``index`` of the series written for ``path``: ``rec.mcap`` -> ``rec_0000.mcap``,
    ``rec_0001.mcap``, ... (four digits, more past 9999; a name without ``.mcap`` gets it)."""
    p = Path(path)
    stem = p.name[:-5] if p.name.endswith(".mcap") else p.name
    return str(p.with_name(f"{stem}_{index:04d}.mcap"))


def series(paths: list[str]) -> list[str]:
    """The files to read, in order: a folder -> its ``*.mcap`` files by name (the part names sort
    in order); several files -> those, as given; one file named ``STEM_0000.mcap`` -> it and the
    parts after it that exist (``STEM_0001.mcap``, ... up to the first missing one); any other
    file -> itself. Raises OSError for a missing path or a folder without MCAP files."""
    paths = [str(p) for p in paths]
    if len(paths) == 1:
        p = Path(paths[0])
        if p.is_dir():
            files = sorted(str(f) for f in p.iterdir() if f.name.endswith(".mcap") and not f.name.startswith(".")
                           and f.is_file())
            if not files:
                raise FileNotFoundError(f"{p}: no .mcap files in this folder")
            return files
        m = PART_RE.match(p.name)
        if m and int(m["index"]) == 0 and p.exists():
            out, i = [], 0
            while Path(q := str(p.with_name(f"{m['stem']}_{i:0{len(m['index'])}d}.mcap"))).exists():
                out.append(q)
                i += 1
            return out
    for p in paths:
        if Path(p).is_dir():
            raise IsADirectoryError(f"{p}: a folder among several paths (give the folder alone)")
        if not Path(p).exists():
            raise FileNotFoundError(f"{p}: no such file")
    return paths


@dataclass
class SeriesResult(ReadResult):
    """:class:`ReadResult` of a series: ``files`` [{file, messages, truncated, error}] in order;
    ``truncated``/``error`` name the first truncated file."""
    files: list = field(default_factory=list)


def read_series(paths: list[str], topics: list[str] | None = None,
                result: SeriesResult | None = None) -> Iterator[Record]:
    """Messages of every file of :func:`series` (``paths``), file after file. A truncated file
    (the open part of a crashed recording) is read up to its last complete record and the next
    file follows; raises like :func:`read`."""
    result = result if result is not None else SeriesResult()
    files = series(paths)
    for path in files:
        res = ReadResult()
        entry = {"file": path, "messages": 0, "truncated": False, "error": ""}
        result.files.append(entry)
        for rec in read(path, topics, res):
            entry["messages"] += 1
            yield rec
        entry["truncated"], entry["error"] = res.truncated, res.error
        for t, c in res.channels.items():
            result.channels.setdefault(t, c)
        if res.truncated and not result.truncated:
            result.truncated = True
            result.error = f"{path}: {res.error}" if len(files) > 1 else res.error


def series_channels(paths: list[str]) -> dict:
    """:func:`channels` of every file of the series, the first file's entry for a topic kept."""
    out: dict = {}
    for p in series(paths):
        for t, c in channels(p).items():
            out.setdefault(t, c)
    return out
