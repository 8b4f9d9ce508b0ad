"""The web page's latency figures (services/viewer/web/latency.py): per pose, from its frame at the
viewer to each step, on the server's monotonic clock."""
from services.viewer.web.latency import KINDS, POSES_KEPT, Latency

S = 1_000_000_000  # ns


def test_a_step_is_timed_from_the_poses_frame_at_the_viewer():
    lat = Latency()
    lat.published(1, 10 * S)
    lat.published(2, 11 * S)
    lat.add("send", 1, 10_000.0 + 1.5)  # ms
    lat.add("applied", 1, 10_000.0 + 4.0)
    lat.add("applied", 2, 11_000.0 + 6.0)
    lat.add("applied", 3, 12_000.0)  # never published: left out
    assert lat.samples(0) == {"send": [1.5], "applied": [4.0, 6.0], "shown": []}
    assert lat.samples(10.5) == {"send": [], "applied": [6.0], "shown": []}  # frames after 10.5 s only
    s = lat.summary(0)
    assert set(s) == set(KINDS) and s["applied"]["n"] == 2 and s["applied"]["p50"] == 5.0
    assert s["shown"] == {"p50": None, "p99": None, "n": 0}


def test_an_implausible_figure_is_a_clock_estimate_gone_wrong_and_left_out():
    lat = Latency()
    lat.published(1, 10 * S)
    lat.add("shown", 1, 10_000.0 - 100.0)  # 100 ms before the frame came
    lat.add("shown", 1, 10_000.0 + 120_000.0)  # two minutes after
    assert lat.samples(0)["shown"] == []


def test_only_the_latest_poses_are_known():
    lat = Latency()
    for n in range(POSES_KEPT + 5):
        lat.published(n, n * S)
    assert not lat.knows(4) and lat.knows(5) and lat.knows(POSES_KEPT + 4)
