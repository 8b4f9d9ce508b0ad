"""The two errors of refused input: one for messages, one for files.

* Every layer that refuses a message (schema validation, the wire codecs, the segmenter, the
  rigger, the viewer) raises a subclass of :class:`ReasonError`; the caller counts ``e.reason``
  (a short key such as ``bad_crc`` or ``mask_empty``) and logs ``str(e)``.
* Every reader of an input file (the skeleton files of :mod:`bodycast.skeleton_file`, the
  sensor's recorded and live sources) raises :class:`SourceError`, which names file, line and
  field, so a command prints it and exits 2 without a traceback.
"""
from __future__ import annotations

import os


class ReasonError(ValueError):
    """A refusal with a counter key. ``reason``: short drop-counter key; ``detail``: free text.

    ``str(e)`` is ``"reason: detail"``, or just ``"reason"`` when there is no detail.
    """

    def __init__(self, reason: str, detail: str = ""):
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason
        self.detail = detail


class SourceError(ValueError):
    """Malformed or unreadable sensor input (a ValueError: the CLI answers it with one line, exit 2).

    file: path of the input (str); line: 1-based line number or None; field: the offending field
    name (e.g. ``"cameraX"``, ``"joint 3 (Head) y"``) or None; message: what is wrong.
    """

    def __init__(self, file: str | os.PathLike, message: str, line: int | None = None, field: str | None = None):
        self.file = str(file)
        self.line = line
        self.field = field
        self.message = message
        super().__init__(str(self))

    def __str__(self) -> str:
        where = self.file if self.line is None else f"{self.file}:{self.line}"
        what = f"field {self.field}: " if self.field else ""
        return f"{where}: {what}{self.message}"

    def __reduce__(self):  # picklable (multiprocessing, pytest-xdist)
        return (SourceError, (self.file, self.message, self.line, self.field))
