"""MCAP files of bodycast messages: zstd chunks, JSON Schema text, message encoding ``msgpack``.

One MCAP message = ``msgpack.packb([body, *buffers])``: the exact frames of one bus message
(:mod:`bodycast.codec`) after the topic and transport frames, so record -> replay -> record keeps
payloads byte-identical. Channel metadata: ``latched`` ("true"/"false") and ``schema_version``.
``log_time`` = receive wall clock (ns); ``publish_time`` = the header's ``stamp_ns``.

The writer flushes a chunk at least every ``flush_interval_s`` so a process killed mid-recording
(SIGKILL, power loss) loses at most that much; :func:`read` stops cleanly at the last complete
record of a truncated file and reports it through :class:`ReadResult`.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Iterator

import msgpack
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import Channel
from mcap.writer import CompressionType, Writer as _McapWriter

from . import registry
from . import schema as schemas

PROFILE = "bodycast"
MAGIC = b"\x89MCAP0\r\n"


def pack_parts(parts) -> bytes:
    return msgpack.packb([bytes(memoryview(p).cast("B")) if not isinstance(p, bytes) else p for p in parts])


def unpack_parts(data: bytes) -> list[bytes]:
    parts = msgpack.unpackb(data, raw=False)
    if not isinstance(parts, list) or not all(isinstance(p, bytes) for p in parts):
        raise ValueError("MCAP message is not a msgpack list of frames")
    return parts


class Writer:
    """Append bodycast messages to an MCAP file. Topics must be in the registry."""

    def __init__(self, path: str, flush_interval_s: float = 1.0, chunk_size: int = 4 * 1024 * 1024):
        self._f = open(path, "wb")
        self._w = _McapWriter(self._f, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._w.start(profile=PROFILE, library="bodycast")
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self.flush_interval_s = flush_interval_s
        self._last_flush = time.monotonic()
        self.messages = 0
        self.bytes = 0
        self._flushed = 0

    def _channel(self, topic: str) -> int:
        if topic not in self._channels:
            t = registry.load().topic(topic)
            if t.schema not in self._schemas:
                s = schemas.get(t.schema)
                self._schemas[t.schema] = self._w.register_schema(
                    name=f"bodycast.{s.name}", encoding="jsonschema", data=schemas.to_json_schema(s.name).encode())
            self._channels[topic] = self._w.register_channel(
                topic=topic, message_encoding="msgpack", schema_id=self._schemas[t.schema],
                metadata={"latched": "true" if t.latched else "false",
                          "schema_version": str(schemas.get(t.schema).version)})
        return self._channels[topic]

    def write(self, topic: str, parts, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        data = pack_parts(parts)
        ch = self._channel(topic)
        seq = self._seq.get(topic, 0)
        self._seq[topic] = seq + 1
        self._w.add_message(channel_id=ch, log_time=int(log_time_ns), data=data,
                            publish_time=int(log_time_ns if publish_time_ns is None else publish_time_ns), sequence=seq)
        self.messages += 1
        self.bytes += len(data)
        if time.monotonic() - self._last_flush >= self.flush_interval_s:
            self.flush()

    def tick(self) -> None:
        """Flush if ``flush_interval_s`` has passed; call it while idle so a quiet topic's
        last messages reach the disk too."""
        if self.messages != self._flushed and time.monotonic() - self._last_flush >= self.flush_interval_s:
            self.flush()

    def flush(self) -> None:
        """Finish the chunk in progress and write it out (to the OS; no fsync)."""
        self._w.flush()
        self._last_flush = time.monotonic()
        self._flushed = self.messages

    def close(self) -> None:
        if self._f.closed:
            return
        self._w.finish()
        self._f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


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
    channels: dict = field(default_factory=dict)  # topic -> {"latched": bool, "schema": name}


def check_magic(path: str) -> None:
    """Raise ValueError unless ``path`` starts with the MCAP magic (OSError if unreadable)."""
    with open(path, "rb") as f:
        head = f.read(len(MAGIC))
    if head != MAGIC:
        raise ValueError(f"{path}: not an MCAP file (starts with {head[:8]!r})")


def read(path: str, topics: list[str] | None = None, result: ReadResult | None = None) -> Iterator[Record]:
    """Messages in file order. A file cut off mid-write ends the iteration at its last complete
    record and sets ``result.truncated`` instead of raising. A file that is not MCAP, or whose
    messages are not bodycast frame lists, raises ValueError; a missing file raises OSError."""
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
                result.error = f"{type(e).__name__}: {e}" if str(e) else \
                    f"{type(e).__name__}: the file ends inside a record (writer killed before its footer)"
                break
            if ch.id not in chans:
                chans[ch.id] = ch
                result.channels[ch.topic] = {"latched": ch.metadata.get("latched") == "true",
                                             "schema": sch.name if sch else ""}
            if want is not None and ch.topic not in want:
                continue
            try:
                parts = unpack_parts(msg.data)
            except Exception as e:
                raise ValueError(f"{path}: not a bodycast recording ({ch.topic}: {e})") from None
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
