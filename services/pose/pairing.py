"""Colour and depth of one capture instant, paired by header ``seq``
(:class:`bodycast.pairing.SeqPairer`: its docstring gives the rule and the drop reasons).

The sensor publishes both with the same ``seq`` and ``stamp_ns`` on two sockets; each keeps its
order. :meth:`ColorDepth.put` returns the newest pair it completed once both halves are in; an
older instant still waiting for its other half is dropped (``incomplete``) as soon as a newer one
completes or more than ``max_pending`` wait, and a seq going back (the sensor restarted, a replay
looped) clears the buffer (``restart``).
"""
from __future__ import annotations

from dataclasses import dataclass

from bodycast.pairing import SeqPairer

TOPICS = ("sensor.color", "sensor.depth")


@dataclass
class Pair:
    seq: int
    stamp_ns: int
    color: dict  # sensor.color fields
    depth: dict  # sensor.depth fields
    frame_id: str  # the depth message's frame_id


class ColorDepth:
    def __init__(self, max_pending: int = 4):
        self.by_seq = SeqPairer(TOPICS, max_pending)

    @property
    def dropped(self) -> int:
        """Messages and instants dropped (all reasons: ``by_seq.drops``)."""
        return self.by_seq.dropped

    def put(self, topic: str, header: dict, fields: dict) -> Pair | None:
        """One sensor.color or sensor.depth message (header and fields); the pair it completed, or None."""
        done = self.by_seq.add(topic, int(header["seq"]), int(header["stamp_ns"]), (fields, header.get("frame_id", "")))
        if not done:
            return None
        inst = done[-1]
        (color, _), (depth, frame_id) = inst.parts["sensor.color"], inst.parts["sensor.depth"]
        return Pair(inst.seq, inst.stamp_ns, color, depth, frame_id or "")
