"""Pairing the four sensor topics of one instant by seq; incomplete instants are counted drops."""
import numpy as np

from services.segmenter.pairing import TOPICS, Pairer


def _fields(topic):
    return {"sensor.depth": {"depth_mm": np.zeros((4, 4), np.uint16)},
            "sensor.body_index": {"body_index": np.zeros((4, 4), np.uint8)},
            "sensor.color": {"encoding": "bgr8", "bgr8": np.zeros((2, 2, 3), np.uint8)},
            "sensor.bodies": {"bodies": []}}[topic]


def test_complete_sets_in_any_arrival_order():
    drops = []
    p = Pairer(on_drop=lambda r, d: drops.append(r))
    out = []
    # each topic keeps its own order, the topics interleave freely
    order = [("sensor.color", 0), ("sensor.depth", 0), ("sensor.depth", 1), ("sensor.body_index", 0),
             ("sensor.color", 1), ("sensor.bodies", 0), ("sensor.bodies", 1), ("sensor.body_index", 1)]
    for t, s in order:
        out += p.add(t, s, 1000 + s, _fields(t))
    assert [f.seq for f in out] == [0, 1] and drops == []
    assert out[0].stamp_ns == 1000 and out[0].depth_mm is not None and out[0].bodies == []


def test_a_missing_topic_drops_that_instant_once_a_later_one_arrives():
    drops = []
    p = Pairer(on_drop=lambda r, d: drops.append((r, d)))
    for t in TOPICS:
        if t != "sensor.color":
            p.add(t, 5, 0, _fields(t))
    assert drops == []
    done = []
    for t in TOPICS:
        done += p.add(t, 6, 0, _fields(t))
    assert [f.seq for f in done] == [6]
    assert len(drops) == 1 and drops[0][0] == "incomplete" and "sensor.color" in drops[0][1]
    assert not p.pending


def test_buffer_is_bounded_and_a_restart_clears_it():
    drops = []
    p = Pairer(max_pending=3, on_drop=lambda r, d: drops.append(r))
    for s in range(10):
        p.add("sensor.depth", s, 0, _fields("sensor.depth"))
    assert len(p.pending) <= 3 and drops.count("incomplete") == 7
    p.add("sensor.depth", 2, 0, _fields("sensor.depth"))  # the source restarted
    assert drops.count("restart") == 3 and len(p.pending) == 1
    p.add("sensor.depth", 2, 0, _fields("sensor.depth"))
    assert drops[-1] == "duplicate"
