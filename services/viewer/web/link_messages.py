"""The WebSocket's messages other than the pose (:mod:`.pose_message`): the page's side of them is
``static/link.js``. Binary messages are little-endian with the kind in their first byte; text
messages are JSON, server -> page only.

* server -> page, binary: PING ``<BxxxIq`` (kind 5; ping id; the server's ``time.monotonic_ns``
  as it leaves);
* server -> page, text: ``{"type": "scan", ...}`` (:func:`scan_text`: load this model; sent on
  connect and on every new scan, so a reconnecting page gets the model again and a new scan swaps
  in without a reload) and ``{"type": "status", ...}`` (:func:`status_text`: state, banner, HUD
  lines, twice a second);
* page -> server (:data:`UP`): APPLIED ``<BxxxIdd`` (kind 2; pose number; page ms when it was
  received and when it was applied), SHOWN ``<BxxxId`` (kind 3; pose number; page ms of the first
  frame rendered with it), STATS ``<BBxxIff`` (kind 4; XR presenting 0 / 1; frames rendered; fps;
  spare), PONG ``<BxxxId`` (kind 6; ping id; page ms as it answered).

Page ms: ``performance.timeOrigin + performance.now()``, float64 milliseconds on the page's own
clock (:class:`.connection.Connection` puts them on the server's with the PING / PONG offset).
"""
from __future__ import annotations

import json
import math
import struct

from bodycast.errors import ReasonError

APPLIED, SHOWN, STATS, PING, PONG = 2, 3, 4, 5, 6
#: what a page may send: kind -> its layout (exact size)
UP = {APPLIED: struct.Struct("<BxxxIdd"), SHOWN: struct.Struct("<BxxxId"), STATS: struct.Struct("<BBxxIff"),
      PONG: struct.Struct("<BxxxId")}
PING_MSG = struct.Struct("<BxxxIq")
MAX_IN = 64  # bytes: the largest message a page sends is 24
#: the text messages, in the order a connection sends what waits of them
TEXT_KINDS = ("scan", "status")


def ping(ping_id: int, sent_ns: int) -> bytes:
    """A PING: ``ping_id`` (u32), ``sent_ns`` (i64, the server's time.monotonic_ns)."""
    return PING_MSG.pack(PING, ping_id & 0xFFFFFFFF, sent_ns)


def parse(msg) -> tuple:
    """What a page sent (bytes, or str for a text frame) -> its fields, the kind first (the
    :data:`UP` layout of that kind). Raises ReasonError (``text``, ``empty``, ``unknown_kind``,
    ``bad_length``, ``not_finite``): the caller counts it by that reason and drops it."""
    if isinstance(msg, str):
        raise ReasonError("text")
    if not msg:
        raise ReasonError("empty")
    layout = UP.get(msg[0])
    if layout is None:
        raise ReasonError("unknown_kind", f"kind {msg[0]}")
    if len(msg) != layout.size:
        raise ReasonError("bad_length", f"{len(msg)} bytes, kind {msg[0]} has {layout.size}")
    fields = layout.unpack(msg)
    if not all(math.isfinite(x) for x in fields[1:] if isinstance(x, float)):
        raise ReasonError("not_finite")
    return fields


def scan_text(model, session: str, start: dict) -> str:
    """The scan message of a body model (``scan_id``, ``vertices_m``, ``faces``): where its glTF and
    room are (URLs keyed by ``session``, this server's run, and the scan id, so a page refetches
    after a viewer restart), the ``start`` view (:func:`.page.start_view`), its size."""
    key = f"{session}-{int(model.scan_id)}"
    return json.dumps({"type": "scan", "scan_id": int(model.scan_id), "key": key, "session": session,
                       "url": f"model.glb?key={key}", "room_url": f"room.json?key={key}", "start": start,
                       "vertices": int(len(model.vertices_m)), "triangles": int(len(model.faces))})


def status_text(status: dict) -> str:
    """The status message: ``status`` is {state, message, hud (lines)}, what the desktop viewer's
    banner and HUD say."""
    return json.dumps({"type": "status", **status})
