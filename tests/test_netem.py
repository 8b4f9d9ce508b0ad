"""Two hosts: sender and receiver in separate network namespaces joined by a shaped link
(:mod:`benchmarks.lib.netem`: tc netem on a veth pair, or the user-space TUN emulator on kernels
without sch_netem), the whole stream over it (:mod:`benchmarks.link`, which ``bodycast bench link``
runs too).

Sender namespace: sensor (skeleton file at 30 Hz), rigger (MakeHuman body model), streamer with
CURVE keys. Receiver namespace: a receiver decoding net.scan and net.skeleton. Checks what
arrives, not how fast: the scan crosses the shaped link (no faster than its rate allows), the
receiver animates a pose, skeleton frames keep coming while the scan is in flight, at 10 % loss
the stream keeps animating, after a 5 s cut it animates again and the scan does not come again,
and on a link slower than the stream no backlog grows. The timings are printed as one JSON line
per test, not bounded: a shared machine's scheduling would make such bounds flaky.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from helpers_data import KINECTRON, needs_data
from helpers_netem import run_link, skip_without_namespaces, summarise

pytestmark = [pytest.mark.slow, pytest.mark.netns, needs_data(KINECTRON)]


def _in_flight(rep: dict) -> dict:
    """Frames decoded while the scan was in flight, and their p99."""
    t0 = rep["rigger"]["published_wall_ns"]
    lat = np.array(rep["latency_ms"])
    stamps = np.array(rep.get("stamp_ns", []), np.int64)
    flight = (stamps >= t0) & (stamps <= rep["scan_decoded_wall_ns"])
    return {"frames_in_flight": int(flight.sum()),
            "p99_in_flight_ms": float(np.percentile(lat[flight], 99)) if flight.any() else None}


def test_scan_and_skeleton_over_a_shaped_link(tmp_path):
    skip_without_namespaces()
    rep = run_link(tmp_path)  # 6.38 Mbit/s, 20 ms, 1 % loss each way
    assert rep["rigger"] is not None, "rigger never published"
    assert rep["scan_decoded_wall_ns"] is not None, f"scan never arrived\n{rep['streamer_log']}"
    assert rep["first_pose_wall_ns"] is not None
    s = summarise(rep) | _in_flight(rep)
    print(json.dumps(s))
    assert s["scan_s"] >= s["scan_bytes"] * 8 / 6.38e6, s  # the link really is shaped
    assert s["first_pose_s"] > 0, s  # the pose animates the scan published in this run
    assert s["frames_in_flight"] >= 3, s  # the scan in flight does not block the skeleton stream
    assert rep["decoded"] > 200, s
    assert s["scan_messages"] == 1, s


def test_stream_keeps_animating_at_10_percent_loss(tmp_path):
    skip_without_namespaces()
    rep = run_link(tmp_path, loss=0.10, duration_s=12.0)
    s = summarise(rep)
    print(json.dumps(s))
    assert rep["decoded"] >= 0.5 * s["frames_sent"] > 100, s  # most frames shown
    assert s["longest_freeze_s"] < 5.0, s  # never stuck: every keyframe interval brings poses back
    assert rep["first_pose_wall_ns"] is not None, s


def test_after_a_cut_it_animates_again_without_the_scan_coming_again(tmp_path):
    skip_without_namespaces()
    rep = run_link(tmp_path, loss=0.0, cut_s=5.0, cut_at_s=3.0)
    s = summarise(rep)
    print(json.dumps(s))
    assert rep["first_pose_wall_ns"] is not None, s
    assert s["resync_s"] is not None, s  # poses again after the link came back
    assert s["frames_shown_during_cut"] <= 3, s  # (what was already on the wire)
    assert s["scan_messages"] == 1, s  # the receiver had it: not sent again


def test_a_link_slower_than_the_stream_grows_no_backlog(tmp_path):
    """32 kbit/s: less than the skeleton stream needs on two paths. The streamer's short queue and
    send buffer per receiver drop frames at the sender, and a connection that falls a heartbeat
    behind starts afresh (with a keyframe), so what arrives stays recent to the end of the run
    (measured: 0.1-2.9 s, a sawtooth; with the former 90-message queue and the OS's send buffer it
    grew steadily to 10.8 s in 20 s)."""
    skip_without_namespaces()
    rep = run_link(tmp_path, rate_mbit=0.032, delay_ms=20.0, loss=0.0, duration_s=20.0, scan=False)
    s = summarise(rep)
    print(json.dumps(s))
    lat = np.array(rep["latency_ms"])
    last = lat[-max(1, len(lat) // 3):]
    assert rep["decoded"] > 20, s  # poses keep coming
    assert np.median(last) < 4000, s  # no backlog growing with the run's length

