"""bodycast.pairing: topics of one instant paired by seq; every message completes an instant or is
a counted drop. Then the two thin adapters: the segmenter's FrameSet, the pose service's pair."""
import numpy as np
import pytest

from bodycast.pairing import SeqPairer
from services.pose.pairing import ColorDepth
from services.segmenter.pairing import TOPICS, Pairer

ABC = ("a", "b", "c")


def test_complete_instants_in_any_arrival_order():
    drops = []
    p = SeqPairer(ABC, on_drop=lambda r, d: drops.append(r))
    out = []
    # each topic keeps its own order, the topics interleave freely
    for t, s in [("c", 0), ("a", 0), ("a", 1), ("b", 0), ("c", 1), ("b", 1)]:
        out += p.add(t, s, 1000 + s, f"{t}{s}")
    assert [i.seq for i in out] == [0, 1] and drops == [] and p.completed == 2
    assert out[0].stamp_ns == 1000 and out[0].parts == {"a": "a0", "b": "b0", "c": "c0"}
    assert p.add("z", 9, 0, None) == [] and not p.pending  # not a paired topic: ignored


def test_a_missing_topic_drops_that_instant_once_it_can_never_come():
    drops = []
    p = SeqPairer(ABC, on_drop=lambda r, d: drops.append((r, d)))
    p.add("a", 5, 0, 1)
    p.add("b", 5, 0, 1)
    p.add("c", 6, 0, 1)  # c delivered 6: its 5 can never come
    assert len(drops) == 1 and drops[0][0] == "incomplete" and "missing c" in drops[0][1]
    p.add("a", 6, 0, 1)
    assert p.add("b", 6, 0, 1)[0].seq == 6
    assert not p.pending and p.drops == {"incomplete": 1}


def test_buffer_is_bounded_a_restart_clears_it_and_a_repeat_is_counted():
    drops = []
    p = SeqPairer(ABC, max_pending=3, on_drop=lambda r, d: drops.append(r))
    for s in range(10):
        p.add("a", s, 0, None)
    assert len(p.pending) <= 3 and drops.count("incomplete") == 7
    p.add("a", 2, 0, None)  # the source restarted
    assert drops.count("restart") == 3 and list(p.pending) == [2]
    p.add("a", 2, 0, None)
    assert drops[-1] == "duplicate" and p.dropped == len(drops) == 11


def test_every_message_is_paired_or_counted():
    """Random loss and interleaving (each topic in order): messages in completed instants plus
    the messages of dropped instants and dropped messages add up to all that was sent."""
    rng = np.random.default_rng(7)
    p = SeqPairer(ABC, max_pending=4)
    lost, sent, held = 0, 0, []
    for s in range(300):
        for t in ABC:
            if rng.random() < 0.1:
                lost += 1
                continue
            held.append((t, s))
    # interleave the topics, each in its order, none more than 2 instants ahead of another
    queues = {t: [m for m in held if m[0] == t] for t in ABC}
    out = []
    while any(queues.values()):
        low = min(q[0][1] for q in queues.values() if q)
        ready = [t for t in ABC if queues[t] and queues[t][0][1] <= low + 2]
        tt, s = queues[ready[int(rng.integers(0, len(ready)))]].pop(0)
        out += p.add(tt, s, s, None)
        sent += 1
    complete = {s for s in range(300) if all((t, s) in set(held) for t in ABC)}
    assert {i.seq for i in out} <= complete and len(out) == len(complete)
    assert sent == len(held) and lost > 0
    # each instant delivered at all was completed, dropped as incomplete, or still waits
    assert p.drops["incomplete"] + len(p.pending) + len(out) == len({s for _, s in held})
    assert set(p.drops) <= {"incomplete"}


def test_bad_arguments():
    with pytest.raises(ValueError):
        SeqPairer(())
    with pytest.raises(ValueError):
        SeqPairer(ABC, max_pending=0)


# ---------------------------------------------------------------- the services' adapters
def _fields(topic):
    return {"sensor.depth": {"depth_mm": np.zeros((4, 4), np.uint16)},
            "sensor.body_index": {"body_index": np.zeros((4, 4), np.uint8)},
            "sensor.color": {"encoding": "bgr8", "bgr8": np.zeros((2, 2, 3), np.uint8)},
            "sensor.bodies": {"bodies": []}}[topic]


def test_segmenter_frame_sets():
    drops = []
    p = Pairer(on_drop=lambda r, d: drops.append(r))
    out = []
    for t in reversed(TOPICS):
        out += p.add(t, 3, 1003, _fields(t), "depth_frame" if t == "sensor.depth" else "other")
    assert len(out) == 1 and drops == []
    fs = out[0]
    assert (fs.seq, fs.stamp_ns, fs.frame_id, fs.bodies) == (3, 1003, "depth_frame", [])
    assert fs.depth_mm.shape == (4, 4) and fs.body_index.shape == (4, 4) and fs.color().shape == (2, 2, 3)
    for t in TOPICS[:3]:
        p.add(t, 4, 0, _fields(t))
    for t in TOPICS:
        p.add(t, 5, 0, _fields(t))
    assert drops == ["incomplete"] and p.by_seq.completed == 2


def test_pose_pairs_the_newest_colour_and_depth():
    cd = ColorDepth()
    assert cd.put("sensor.color", {"seq": 1, "stamp_ns": 10}, {"c": 1}) is None
    assert cd.put("sensor.color", {"seq": 2, "stamp_ns": 20}, {"c": 2}) is None
    pair = cd.put("sensor.depth", {"seq": 2, "stamp_ns": 20, "frame_id": "k"}, {"d": 2})
    assert (pair.seq, pair.stamp_ns, pair.color, pair.depth, pair.frame_id) == (2, 20, {"c": 2}, {"d": 2}, "k")
    assert cd.dropped == 1  # seq 1 never gets its depth: depth passed it
    # a restarted sensor counts from 0 again: the buffer starts over, the new pair completes
    assert cd.put("sensor.color", {"seq": 0, "stamp_ns": 30}, {"c": 0}) is None
    assert cd.put("sensor.depth", {"seq": 0, "stamp_ns": 30}, {"d": 0}).frame_id == ""
