"""The viewer's adaptive jitter buffer (services/viewer/jitter.py), on made-up arrival times: the
playout delay follows the arrival jitter's percentile plus the margin within [floor, ceiling],
grows at once and shrinks slowly, and frames come out in order at the sensor's timing."""
import numpy as np
import pytest

from services.viewer.jitter import JitterBuffer

MS = 1_000_000
PERIOD = 33 * MS


def feed(jb, jitter_ms, t0=1_000 * MS, clock_offset=5_000 * MS, tick=MS, waited_ns=0):
    """Frames every 33 ms arriving ``jitter_ms[k]`` late; pops every ``tick`` ns. Returns
    [(frame index, pop time)], and the delay after each push (ms)."""
    stamps = [t0 + k * PERIOD for k in range(len(jitter_ms))]
    arrivals = [s + clock_offset + int(j * MS) for s, j in zip(stamps, jitter_ms)]
    events = sorted([(a, 0, k) for k, a in enumerate(arrivals)])
    played, delays = [], []
    t, i = arrivals[0], 0
    end = max(arrivals) + 300 * MS
    while t < end:
        while i < len(events) and events[i][0] <= t:
            k = events[i][2]
            jb.push(stamps[k], k, events[i][0], waited_ns)
            delays.append(jb.delay_ms)
            i += 1
        f = jb.pop(t)
        if f is not None:
            played.append((f, t))
        t += tick
    return played, delays, stamps


def test_steady_arrivals_keep_the_delay_at_the_floor():
    jb = JitterBuffer(ceiling_ms=100, floor_ms=5, margin_ms=2)
    played, delays, _ = feed(jb, [0.2] * 120)
    assert jb.jitter_ns <= 0.3 * MS
    assert delays[-1] == pytest.approx(5.0)  # jitter + margin (2.2 ms) is below the floor
    jb0 = JitterBuffer(ceiling_ms=100, floor_ms=0, margin_ms=2)
    feed(jb0, [0.2] * 120)
    assert jb0.delay_ms == pytest.approx(2.0, abs=0.3)  # no floor: the margin over a near-zero jitter


def test_jittery_arrivals_make_the_delay_follow_the_percentile():
    rng = np.random.default_rng(1)
    jit = rng.uniform(0, 20, 300)
    jb = JitterBuffer(ceiling_ms=100, floor_ms=0, percentile=95, margin_ms=3)
    feed(jb, jit)
    window = jit[-61:]  # the last 2 s of arrivals
    rel = window - window.min()
    assert jb.jitter_ns / MS == pytest.approx(np.percentile(rel, 95), abs=1.0)
    assert jb.target_ns == jb.jitter_ns + 3 * MS
    assert jb.delay_ms == pytest.approx(jb.target_ns / MS, abs=2.0)  # shrinking towards it, never below
    assert jb.delay_ms >= jb.target_ns / MS - 1e-6
    jb50 = JitterBuffer(ceiling_ms=100, percentile=50, margin_ms=3)
    feed(jb50, jit)
    assert jb50.jitter_ns < jb.jitter_ns  # a lower percentile, a shorter delay


def test_the_delay_is_clamped_to_the_ceiling():
    rng = np.random.default_rng(2)
    jb = JitterBuffer(ceiling_ms=30, floor_ms=0, margin_ms=2)
    _, delays, _ = feed(jb, rng.uniform(0, 100, 200))
    assert jb.jitter_ns > 50 * MS and max(delays) <= 30.0 + 1e-9 and delays[-1] == pytest.approx(30.0)


def test_frames_come_out_in_order_and_none_is_lost():
    rng = np.random.default_rng(3)
    jb = JitterBuffer(ceiling_ms=60, margin_ms=2)
    jit = rng.uniform(0, 25, 200)
    jit[50:53] = [40, 10, 5]  # frame 50 overtaken by 51 and 52 on the way (within the ceiling)
    played, _, stamps = feed(jb, [0] * 60 + list(jit))
    assert [f for f, _ in played] == list(range(260))
    assert sum(jb.dropped.values()) == 0
    # each frame at its stamp + the playout in use (to the 1 ms tick), or on arrival when later
    gaps = np.diff([t for _, t in played])
    assert gaps.min() > 0


def test_grows_at_once_and_shrinks_slowly():
    calm, burst = [0.0] * 90, [0.0, 30.0] * 30
    jb = JitterBuffer(ceiling_ms=100, margin_ms=2, shrink=0.05)
    played, delays, stamps = feed(jb, calm + burst + calm * 3)
    k_burst = delays.index(max(delays))
    # up as soon as more than 5 % of the window came late (the 4th late frame of 61), at once
    assert max(delays) >= 30.0 and k_burst <= 90 + 7 and delays[k_burst - 1] < 10
    after = np.array(delays[150:])
    assert np.all(np.diff(after) <= 1e-9)  # coming down, never up
    assert np.all(np.diff(after) >= -0.05 * 33 - 1e-6)  # by at most 5 % of the 33 ms between frames
    assert after[-1] == pytest.approx(2.0, abs=0.5)  # back to the margin once the window forgot the burst
    # playout never jumps ahead: shown frames keep at least 95 % of the sensor's spacing
    t = {f: tt for f, tt in played}
    spacing = [t[k + 1] - t[k] for k in range(150, 330) if k in t and k + 1 in t]
    assert min(spacing) >= 0.95 * PERIOD - MS


def test_arrivals_read_after_a_render_do_not_raise_the_delay():
    jb = JitterBuffer(ceiling_ms=100, margin_ms=2)
    feed(jb, [0.0] * 60)
    before = jb.delay_ms
    # these were waiting 25 ms for the loop (a render): late, but the renderer's doing, not the network's
    _, delays, _ = feed(jb, [20.0, 25.0] * 30, t0=3_000 * MS, waited_ns=25 * MS)
    assert max(delays) == pytest.approx(before) and jb.unsure == 60


def test_a_delay_with_no_timed_arrivals_comes_down_to_the_floor():
    rng = np.random.default_rng(5)
    jb = JitterBuffer(ceiling_ms=100, floor_ms=1, margin_ms=2)
    feed(jb, rng.uniform(0, 30, 120))
    high = jb.delay_ms
    assert high > 20
    # from now on every frame waits for a busy renderer: the window forgets, the delay decays
    playout = []
    for k, j in enumerate(rng.uniform(0, 30, 150)):
        stamp = 5_000 * MS + k * PERIOD
        jb.push(stamp, k, stamp + 5_000 * MS + int(j * MS), waited_ns=25 * MS)
        jb.pop(stamp + 5_000 * MS + int(j * MS))
        playout.append(jb.play_time(0))  # stamp -> play time offset now (ns)
    assert jb.delay_ms == pytest.approx(2.0) and jb.unsure == 150  # the margin over no jitter
    assert playout[-1] < playout[0] - 5 * MS  # it came down (the window's fastest trip also moved) ...
    assert np.diff(playout).min() >= -0.05 * (PERIOD + 30 * MS)  # ... by <= 5 % of the time between arrivals


def test_zero_ceiling_plays_on_arrival_and_floor_equal_ceiling_is_a_fixed_delay():
    jb = JitterBuffer(ceiling_ms=0)
    assert jb.push(5 * MS, 1, 105 * MS)
    assert jb.pop(105 * MS) == 1
    fixed = JitterBuffer(ceiling_ms=40, floor_ms=40)
    played, delays, stamps = feed(fixed, np.random.default_rng(4).uniform(0, 10, 100))
    assert set(np.round(delays, 6)) == {40.0}


@pytest.mark.parametrize("kw", [dict(floor_ms=60, ceiling_ms=50), dict(floor_ms=-1), dict(percentile=0),
                                dict(percentile=101), dict(margin_ms=-1), dict(shrink=2)])
def test_bad_parameters_are_refused(kw):
    with pytest.raises(ValueError):
        JitterBuffer(**kw)


def test_plays_at_sensor_timing_with_a_fixed_delay():
    jb = JitterBuffer(ceiling_ms=50, floor_ms=50)
    # frames every 33 ms, arriving with 0..20 ms network jitter, out of order once
    stamps = [1_000 * MS + k * 33 * MS for k in range(10)]
    arrivals = [s + 5_000 * MS + d * MS for s, d in zip(stamps, [0, 20, 3, 15, 0, 8, 19, 2, 0, 11])]
    for i in [0, 1, 2, 4, 3, 5, 6, 7, 8, 9]:
        assert jb.push(stamps[i], i, arrivals[i])
    off = min(a - s for a, s in zip(arrivals, stamps))
    played = []
    t = arrivals[0]
    while t < arrivals[-1] + 200 * MS:
        f = jb.pop(t)
        if f is not None:
            played.append((f, t))
        t += MS  # a fast renderer (1 ms ticks)
    assert [f for f, _ in played] == list(range(10))  # in order, none lost
    for f, t in played:  # each at its sensor time + offset + 50 ms (to the tick)
        assert abs(t - (stamps[f] + off + 50 * MS)) <= MS
    assert sum(jb.dropped.values()) == 0


def test_drops_late_frames_and_skips_what_a_slow_renderer_missed():
    jb = JitterBuffer(ceiling_ms=30, floor_ms=30)
    base = 10_000 * MS
    for k in range(5):
        jb.push(base + k * 33 * MS, k, base + k * 33 * MS + 2 * MS)
    # the renderer wakes up late: the newest due frame is shown, the older due ones skipped
    f = jb.pop(base + 4 * 33 * MS + 40 * MS)
    assert f == 4 and jb.dropped["skipped"] == 4
    # a frame older than the one shown arrives now: dropped, not queued
    assert not jb.push(base + 3 * 33 * MS + MS, "late", base + 200 * MS)
    assert jb.dropped["late"] == 1 and len(jb) == 0
    assert not jb.push(base + 4 * 33 * MS, "dup", base + 201 * MS)  # the same stamp again
    assert jb.dropped["late"] == 2


def test_survives_a_source_restart():
    jb = JitterBuffer(ceiling_ms=0)
    jb.push(50_000 * MS, "a", 1_000 * MS)
    assert jb.pop(1_000 * MS) == "a"
    assert jb.push(100 * MS, "b", 1_100 * MS)  # stamps went back 50 s: a new session
    assert jb.dropped["restart"] == 0 and jb.pop(1_100 * MS) == "b"
    # a restart also restarts the estimate: a frame read late is not left without a play time
    assert jb.push(2_000 * MS, "c", 1_200 * MS) and jb.pop(1_200 * MS) == "c"
    assert jb.push(10 * MS, "d", 1_300 * MS, waited_ns=30 * MS) and jb.next_due_ns() is not None


def test_status_reports_the_delay_and_its_parts():
    jb = JitterBuffer(ceiling_ms=50, floor_ms=1, margin_ms=2)
    feed(jb, [0.0, 4.0] * 40)
    st = jb.status()
    assert st["delay_ms"] == pytest.approx(6.0, abs=0.5) and st["jitter_ms"] == pytest.approx(4.0)
    assert st["target_ms"] == pytest.approx(6.0) and (st["floor_ms"], st["ceiling_ms"]) == (1.0, 50.0)
