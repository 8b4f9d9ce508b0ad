"""Topics of one capture instant, paired by header ``seq``: the one pairer every service that
needs several topics of the same instant uses (the segmenter's four sensor topics, the pose
service's colour and depth).

A producer publishes the topics of one instant with the same header ``seq`` and ``stamp_ns``, each
on its own socket: each topic keeps its order, the topics do not keep each other's. So an instant
is complete when every topic has delivered its ``seq``, and one still missing a topic can never
complete once that topic has delivered a later ``seq``. Every message is either part of a
completed instant or counted in ``drops`` by reason (and passed to ``on_drop(reason, detail)``):

* ``incomplete``: an instant dropped while still missing a topic, because every topic it misses
  has delivered a later ``seq`` (it can never come), or because more than ``max_pending``
  instants wait (oldest first);
* ``duplicate``: a topic delivering the ``seq`` it delivered last;
* ``restart``: a topic delivering a ``seq`` below its last one: the source restarted (or a replay
  looped). Every waiting instant is dropped and the message starts the new stream.

What is kept of each message (a field map, an array, a header) is up to the caller: ``part``.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Callable


@dataclass
class Instant:
    """One completed capture instant: ``seq``, ``stamp_ns`` (of its first message) and ``parts``,
    {topic: the part given with that topic's message}."""
    seq: int
    stamp_ns: int
    parts: dict[str, Any] = field(default_factory=dict)


class SeqPairer:
    """Pairs ``topics`` by header seq (module docstring). ``max_pending``: instants that may wait
    for their missing topics at once."""

    def __init__(self, topics: tuple[str, ...], max_pending: int = 6,
                 on_drop: Callable[[str, str], None] | None = None):
        if not topics:
            raise ValueError("no topics to pair")
        if max_pending < 1:
            raise ValueError("max_pending must be >= 1")
        self.topics = tuple(topics)
        self.max_pending = int(max_pending)
        self.on_drop = on_drop
        self.pending: dict[int, Instant] = {}
        self.last_seq: dict[str, int] = {}
        self.completed = 0
        self.drops: Counter = Counter()

    @property
    def dropped(self) -> int:
        """Instants and messages dropped, all reasons."""
        return sum(self.drops.values())

    def add(self, topic: str, seq: int, stamp_ns: int, part: Any) -> list[Instant]:
        """One message of ``topic``; returns the instants it completed (at most one), in seq order.
        A topic not paired here is ignored."""
        if topic not in self.topics:
            return []
        seq = int(seq)
        last = self.last_seq.get(topic)
        if last is not None and seq <= last:
            if seq == last:
                self._drop("duplicate", f"{topic} seq {seq} twice")
                return []
            self._restart(f"{topic} seq {seq} after {last}")
        self.last_seq[topic] = seq
        inst = self.pending.get(seq)
        if inst is None:
            inst = self.pending[seq] = Instant(seq, int(stamp_ns))
        inst.parts[topic] = part
        out = []
        if len(inst.parts) == len(self.topics):
            del self.pending[seq]
            self.completed += 1
            out.append(inst)
        self._expire()
        return out

    def _drop(self, reason: str, detail: str) -> None:
        self.drops[reason] += 1
        if self.on_drop is not None:
            self.on_drop(reason, detail)

    def _restart(self, detail: str) -> None:
        for _ in sorted(self.pending):
            self._drop("restart", detail)
        self.pending.clear()
        self.last_seq.clear()

    def _expire(self) -> None:
        for s in sorted(self.pending):
            inst = self.pending[s]
            missing = [t for t in self.topics if t not in inst.parts]
            hopeless = all(self.last_seq.get(t, -1) > s for t in missing)
            if hopeless or len(self.pending) > self.max_pending:
                del self.pending[s]
                self._drop("incomplete", f"seq {s} missing {','.join(missing)}")
