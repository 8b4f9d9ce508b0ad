"""The viewer's intake (services/viewer/intake.py): frames lost by the rule of bodycast.freshness,
fed real sensor.bodies messages as the bus hands them over (the bus itself: test_viewer_app.py)."""
from types import SimpleNamespace

import numpy as np

from services.viewer.hud import HudStats
from services.viewer.intake import Intake
from services.viewer.jitter import JitterBuffer
from services.viewer.states import ViewerState

P = np.random.default_rng(3).uniform(-0.5, 0.5, (25, 3)).astype(np.float32) + np.float32([0, 0, 2])


def _intake():
    models = []
    state, hud = ViewerState(), HudStats()
    return Intake(state, hud, JitterBuffer(0.0), lambda m, now, n: models.append(m)), hud


def _bodies(seq, stamp_ns):
    body = {"body_number": 0, "tracking_id": 1, "position_m": P, "orientation_xyzw": np.zeros((25, 4), np.float32),
            "has_orientation": False, "tracking_state": np.full(25, 2, np.uint8)}
    return SimpleNamespace(topic="sensor.bodies", fields={"bodies": [body]},
                           header={"stamp_ns": stamp_ns, "seq": seq}, nbytes=100, recv_wall_ns=stamp_ns)


def _feed(intake, seqs, t0_ns=10**18, dt_ns=33_000_000, start_s=1.0):
    for k, (seq, tick) in enumerate(seqs):
        intake.handle(_bodies(seq, t0_ns + tick * dt_ns), start_s + k * 0.033)
        intake.jitter.pop(int((start_s + k * 0.033) * 1e9))  # the step shows it


def test_gaps_count_once_and_a_repeat_never():
    intake, hud = _intake()
    _feed(intake, [(10, 0), (11, 1), (14, 4), (14, 4), (13, 3), (15, 5)])  # 12, 13 missing; 14 twice; 13 late
    # 12 and 13 lost in the gap; the second 14 and the late 13 are repeats (13 was counted in the gap
    # already, and comes too late to be shown: the jitter buffer drops it, never counted twice)
    assert hud.lost == 2
    assert intake.jitter.dropped["late"] == 2


def test_a_restarted_sender_starts_a_new_count():
    """The sender starts again from seq 0, stamping later. Before the one rule the viewer took
    every frame of the new stream as a late copy already counted lost and took one off the count
    for each that was shown: frames lost went negative and kept falling."""
    intake, hud = _intake()
    _feed(intake, [(500, 0), (501, 1), (502, 2)])
    _feed(intake, [(0, 10), (1, 11), (2, 12), (4, 14)], start_s=2.0)  # restarted; 3 lost on the way
    assert hud.lost == 1
