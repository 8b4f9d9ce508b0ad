"""One page's connection as state (services/viewer/web/connection.py): the pose slot (latest wins),
the flow-control window and its timeout, pings and the clock offset. Times are given, not slept."""
import struct

from services.viewer.web import link_messages
from services.viewer.web.connection import ACK_TIMEOUT_S, PINGS_KEPT, POSES_KEPT, WINDOW, Connection

MS = 1_000_000  # ns
T = int(ACK_TIMEOUT_S * 1e9)


def _pose(n: int) -> bytes:
    return struct.pack("<BxxxI", 1, n)


def test_the_newest_pose_waits_in_one_slot_and_replaces_an_unsent_one():
    c = Connection(None, 1)
    assert c.take_pose(0) is None and not c.wake.is_set()
    assert c.offer(_pose(1), 1) is False and c.wake.is_set()
    assert c.offer(_pose(2), 2) is True  # superseded: 1 never goes out
    assert c.take_pose(0) == (_pose(2), 2)
    assert c.take_pose(0) is None and c.superseded == 1


def test_the_window_holds_the_slot_until_an_acknowledgement():
    c = Connection(None, 1)
    for n in range(1, WINDOW + 1):
        c.offer(_pose(n), n)
        assert c.take_pose(n * MS) == (_pose(n), n)
    c.offer(_pose(9), 9)
    assert c.take_pose(10 * MS) is None  # WINDOW in flight: it waits
    assert c.window_opens_in_s(10 * MS) == (MS + T - 10 * MS) / 1e9  # when pose 1 times out
    c.wake.clear()
    assert c.acknowledge(1) and c.applied == 1 and c.wake.is_set()  # room again: the writer is woken
    assert c.window_opens_in_s(11 * MS) is None
    assert c.take_pose(11 * MS) == (_pose(9), 9)
    assert not c.acknowledge(1) and not c.acknowledge(77)  # twice, or never sent


def test_a_page_that_answers_nothing_gets_a_window_of_poses_a_timeout_the_newest_each_time():
    """Poses offered every ms for 5 timeouts to a page that acknowledges none: at most WINDOW per
    timeout go out (never every pose, never a backlog), and the last one offered is among them."""
    c = Connection(None, 1)
    sent = []
    last = 5 * T // MS
    for n in range(1, last + 1):
        c.offer(_pose(n), n)
        got = c.take_pose(n * MS)
        if got is not None:
            sent.append(got[1])
    wait = c.window_opens_in_s(last * MS)
    got = c.take_pose(last * MS + int(wait * 1e9))
    sent.append(got[1])
    assert sent == sorted(sent) and sent[-1] == last
    assert len(sent) <= WINDOW * 6, sent
    # acknowledged late (after its timeout), a pose still counts as applied
    assert c.acknowledge(sent[-2]) and c.applied == 1


def test_poses_in_flight_are_kept_to_a_bound():
    c = Connection(None, 1)
    for n in range(POSES_KEPT + 10):
        c.offer(_pose(n), n)
        c.take_pose(n * T)  # each one after the last timed out
    assert len(c.inflight) == POSES_KEPT and 0 not in c.inflight and POSES_KEPT + 9 in c.inflight


def test_pings_are_stamped_as_they_leave_and_the_least_delay_round_trip_sets_the_offset():
    c = Connection(None, 1)
    c.queue_ping(100 * MS)
    c.queue_ping(100 * MS)
    assert c.offset_ms is None
    a = link_messages.PING_MSG.unpack(c.next_ping(105 * MS))
    b = link_messages.PING_MSG.unpack(c.next_ping(106 * MS))
    assert c.next_ping(107 * MS) is None
    assert a == (link_messages.PING, 1, 105 * MS) and b[1:] == (2, 106 * MS)
    # the page's clock is 5000 ms ahead; ping 1 came back after 10 ms, ping 2 after 2 ms
    assert c.pong(1, 5000.0 + 110.0, 115 * MS)
    assert c.pong(2, 5000.0 + 107.0, 108 * MS)
    assert c.offset_ms == 5000.0  # ping 2's: (page ms - the middle of its round trip)
    assert c.summary()["clock_rtt_ms"] == 2.0
    assert not c.pong(2, 1.0, 120 * MS) and not c.pong(99, 1.0, 120 * MS)  # answered already, never sent


def test_a_ping_forgotten_before_it_left_is_not_sent():
    c = Connection(None, 1)
    for _ in range(PINGS_KEPT + 3):
        c.queue_ping(0)
    ids = []
    while (m := c.next_ping(MS)) is not None:
        ids.append(link_messages.PING_MSG.unpack(m)[1])
    assert ids == list(range(4, PINGS_KEPT + 4))  # the oldest 3 were forgotten: their PONG would be unknown
