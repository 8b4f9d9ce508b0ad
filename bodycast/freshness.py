"""The one rule for repeated, late and restarted messages, written once for every layer that
drops them.

A stream's messages carry a sequence number (``seq``: counts up by one per message, possibly
wrapping at ``modulus``) and a stamp (``stamp_ns``: the sender's clock, never moving back while
the sender runs). Against the newest message seen so far, a message is

* ``NEW``     when its seq is ahead of the newest (``gap`` = messages skipped in between, 0 when
  it follows directly);
* ``REPEAT``  when its seq is the newest's or behind it and it is stamped no later: a latched
  re-send, the late copy of a message that also came over a faster path, or an old message
  overtaken by newer ones. It is skipped and counted as a duplicate, never as a loss;
* ``RESTART`` when its seq is the newest's or behind it but it is stamped later: the sender
  started again and counts from the beginning. State kept about the old stream is dropped and
  the message is taken as the first of a new one.

With a ``modulus`` (a wire counter of a few bits), "ahead" means ahead by less than half of it,
and ``window`` bounds how far behind a message may be and still be judged by the rule at all:
further back, a wrapped counter cannot tell old from new, and the message is ``NEW``.

Who applies it (each keeps its own counters, none its own rule):

* :mod:`bodycast.bus` on every subscription: seq = the transport ``tseq``, stamp = the
  publisher's wall clock (:func:`bodycast.latch.is_repeat`);
* :class:`bodycast.skelcodec.Decoder` per body: seq = the 13-bit wire count, stamp = the frame's
  sensor stamp;
* the viewer's intake per body: seq = the decoded 16-bit frame count, for lost-frame counting
  (a ``REPEAT`` was counted lost in an earlier gap already, so it is never counted twice);
* the viewer's jitter buffer orders by stamp alone (a frame stamped no later than the one shown
  is ``REPEAT``: late).
"""
from __future__ import annotations

from typing import NamedTuple

NEW = "new"
REPEAT = "repeat"
RESTART = "restart"


class Verdict(NamedTuple):
    kind: str  # NEW, REPEAT or RESTART
    gap: int = 0  # NEW: messages skipped between the newest seen and this one


def judge(seq: int, stamp_ns: int, last_seq: int | None, last_stamp_ns: int | None,
          modulus: int | None = None, window: int | None = None) -> Verdict:
    """The verdict on (seq, stamp_ns) given the newest (last_seq, last_stamp_ns) seen (None: the
    first message, always ``NEW``). ``modulus``: seq wraps there (None: plain integers);
    ``window``: at most this far behind is judged a repeat or a restart (None: half the modulus,
    or any distance without one)."""
    if last_seq is None:
        return Verdict(NEW)
    if modulus is None:
        ahead = seq - last_seq
        behind = last_seq - seq
    else:
        ahead = (seq - last_seq) % modulus
        behind = (last_seq - seq) % modulus
        if ahead != 0 and ahead < modulus // 2:
            return Verdict(NEW, ahead - 1)
        if window is None:
            window = modulus // 2
    if ahead > 0 and modulus is None:
        return Verdict(NEW, ahead - 1)
    if window is not None and behind > window:
        return Verdict(NEW)
    if last_stamp_ns is not None and stamp_ns > last_stamp_ns:
        return Verdict(RESTART)
    return Verdict(REPEAT)
