"""Bad input over a real ZeroMQ socket: the receiver never raises and nothing vanishes.

Hypothesis generates >= 10,000 messages (random bytes, truncated and bit-flipped valid messages,
wrong frame counts, valid msgpack of the wrong structure, NaN arrays, oversized messages, bad or
repeated transport frames) and sends them from a raw XPUB socket into a Bus subscription. After
every batch: delivered + duplicates + counted drops == sent, every known-valid message arrived,
and every delivered message is valid.
"""
from __future__ import annotations

import random
import time

import msgpack
import numpy as np
import pytest
import zmq
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import helpers_bus as h
from bodycast import codec, registry
from bodycast.bus import Bus

TOPICS = ["sensor.bodies", "net.skeleton"]
BATCH = 50
EXAMPLES = 210  # x BATCH = 10,500 messages
BASE = 20000 + h.port_offset() % 12000  # raw sockets' ports: below the ephemeral range (32768+)
RNG = np.random.default_rng(7)
VALID = {t: [h.encoded(t, seq=i, rng=RNG) for i in range(16)] for t in TOPICS}
VALID = {t: [[memoryview(p).tobytes() for p in parts] for parts in v] for t, v in VALID.items()}


class Link:
    """A raw XPUB per topic (SNDHWM unlimited) feeding one Bus with a subscription per topic."""

    def __init__(self):
        self.ctx = zmq.Context.instance()
        self.bus = Bus("victim")
        self.pubs = {}
        self.tseq = {t: 0 for t in TOPICS}
        self.stamps: dict = {}  # topic -> (mono ns, wall ns) of its newest transport frame
        self.sent = 0
        self.delivered = 0
        self.valid_sent = 0
        for k, t in enumerate(TOPICS):
            s = self.ctx.socket(zmq.XPUB)
            s.setsockopt(zmq.SNDHWM, 0)
            s.setsockopt(zmq.LINGER, 0)
            s.bind(f"tcp://127.0.0.1:{BASE + k}")
            self.pubs[t] = s
            self.bus.subscribe(t, endpoint=f"tcp://127.0.0.1:{BASE + k}", hwm=1_000_000)
        for t, s in self.pubs.items():  # wait for each subscription to arrive
            assert s.poll(5000), f"no subscriber on {t}"
            assert s.recv() == b"\x01" + t.encode()

    def accounted(self) -> int:
        dups = sum(s.duplicates for s in self.bus.stats.values())
        return self.delivered + dups + self.bus.drops.total()

    def close(self):
        self.bus.close()
        for s in self.pubs.values():
            s.close()


@pytest.fixture(scope="module")
def link():
    lk = Link()
    yield lk
    lk.close()
    assert lk.sent >= 10_000


def transport(r: random.Random, link, topic) -> bytes:
    kind = r.choice(["fresh"] * 8 + ["repeat", "jump", "garbage", "short"])
    if kind == "garbage":
        return r.randbytes(r.randrange(13))
    if kind == "short":
        return msgpack.packb([link.tseq[topic]])
    if kind == "repeat" and topic in link.stamps:  # a re-send: the same tseq and stamps (bodycast.freshness)
        return msgpack.packb([link.tseq[topic], *link.stamps[topic]])
    if kind == "jump":
        link.tseq[topic] += r.randrange(2, 1000)
    elif kind == "fresh":
        link.tseq[topic] += 1
    link.stamps[topic] = (time.monotonic_ns(), time.time_ns())
    return msgpack.packb([link.tseq[topic], *link.stamps[topic]])


msgpack_values = st.recursive(
    st.none() | st.booleans() | st.integers(-2**63, 2**64 - 1) | st.floats() | st.text(max_size=8) | st.binary(max_size=16),
    lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=6), c, max_size=4), max_leaves=12)
KINDS = ["valid", "random", "truncate", "bitflip", "frames", "structure", "nan", "oversize", "wrong_topic", "schema_swap"]


def _nan(valid: list, r: random.Random) -> list:
    m = codec.decode(valid)
    f = {"bodies": [dict(b) for b in m.fields["bodies"]]}
    pos = f["bodies"][0]["position_m"].copy()
    pos[r.randrange(25), r.randrange(3)] = r.choice([np.nan, np.inf, -np.inf])
    f["bodies"][0]["position_m"] = pos
    return [memoryview(p).tobytes() for p in codec.encode(m.header, f, validate=False)]


@st.composite
def message(draw, link):
    """(topic, frames, known_valid) — known_valid only for untouched valid messages with a fresh tseq.
    Hypothesis picks the kind, a seed for the byte-level details, and the wrong structures."""
    kind = draw(st.sampled_from(KINDS))
    r = random.Random(draw(st.integers(0, 2**32)))
    topic = r.choice(TOPICS)
    t = registry.load().topic(topic)
    valid = r.choice(VALID[topic])
    before = link.tseq[topic]
    tr = transport(r, link, topic)
    body = list(valid)
    if kind == "random":
        body = [r.randbytes(r.randrange(300)) for _ in range(r.randrange(5))]
    elif kind == "truncate":
        i = r.randrange(len(body))
        body[i] = body[i][: r.randrange(max(1, len(body[i])))]
    elif kind == "bitflip":
        i = r.randrange(len(body))
        b = bytearray(body[i])
        for _ in range(r.randint(1, 8)):
            if b:
                b[r.randrange(len(b))] ^= 1 << r.randrange(8)
        body[i] = bytes(b)
    elif kind == "frames":
        body = body + [r.randbytes(r.randrange(64))] if r.random() < 0.5 else body[:-1]
    elif kind == "structure":
        hdr = draw(st.lists(msgpack_values, max_size=7) | st.just(["bodies", 1, 0, 0, 0, ""]) | msgpack_values)
        fields = draw(st.dictionaries(st.text(max_size=10), msgpack_values, max_size=4))
        body = [msgpack.packb({"header": hdr, **fields}, use_bin_type=True)]
    elif kind == "nan" and topic == "sensor.bodies":
        body = _nan(valid, r)
    elif kind == "oversize":  # every frame under ZMQ_MAXMSGSIZE, the whole message over max_bytes
        body = body + [b"\0" * (t.max_bytes // 2)] * 3
    elif kind == "schema_swap":  # a valid message of another topic's schema
        body = list(r.choice(VALID[[x for x in TOPICS if x != topic][0]]))
    topic_frame = topic.encode() + (b"x" if kind == "wrong_topic" else b"")
    untouched = kind == "valid" or (kind == "nan" and topic != "sensor.bodies")
    known_valid = untouched and _fresh(tr, before + 1)
    return topic, [topic_frame, tr, *body], known_valid


def _fresh(tr: bytes, tseq: int) -> bool:
    try:
        return msgpack.unpackb(tr)[0] == tseq
    except Exception:
        return False


def drain(link, until, timeout_s=10.0):
    end = time.monotonic() + timeout_s
    while not until() and time.monotonic() < end:
        for m in link.bus.poll(20):  # never raises: any exception fails the test
            assert m.topic in TOPICS and m.header["schema"] == registry.load().topic(m.topic).schema
            link.delivered += 1


@settings(max_examples=EXAMPLES, deadline=None, database=None, derandomize=True,
          suppress_health_check=list(HealthCheck))
@given(data=st.data())
def test_bad_input_never_crashes_and_every_message_is_accounted_for(link, data):
    batch = [data.draw(message(link)) for _ in range(BATCH)]
    valid_before = link.delivered
    for topic, frames, _ in batch:
        link.pubs[topic].send_multipart(frames)
    link.sent += len(batch)
    drain(link, lambda: link.accounted() >= link.sent)
    assert link.accounted() == link.sent, (link.accounted(), link.sent, dict(link.bus.drops.counts))
    assert link.delivered - valid_before >= sum(v for _, _, v in batch)


def test_drop_reasons_cover_the_kinds_of_bad_input(link):
    """The reasons the module's link has counted are the expected ones. After the property test
    the link has seen its 10,500 messages; run on its own (a node id, ``-k``), this test feeds
    the link through the property test first instead of finding it empty."""
    if link.sent == 0:
        test_bad_input_never_crashes_and_every_message_is_accounted_for(link)
    reasons = {r for (_, r) in link.bus.drops.counts}
    assert {"not_msgpack", "bad_frames", "bad_transport", "too_large", "non_finite", "wrong_schema"} <= reasons
    assert sum(s.gaps for s in link.bus.stats.values()) > 0
    assert sum(s.duplicates for s in link.bus.stats.values()) > 0
