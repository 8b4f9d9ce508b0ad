"""Automatic scan-frame selection on synthetic sessions (imperfections on): the chosen frames lie in
the known front and back windows, facing is right, also when the person shows the back first."""
import functools

import numpy as np
import pytest

from bodycast.skeleton import INDEX
from services.segmenter.mirror import labels_facing
from services.segmenter.pipeline import Params, Segmenter
from services.segmenter.selector import Candidate, Selector, check_scanning_pose
from segmenter_data import frameset, session_frames, source
from segmenter_scenes import kinect_style_back, tpose_body


def _phase_at(phases, t):
    for name, t0, t1, facing in phases:
        if t0 <= t <= t1:
            return name, t0, t1, facing
    return None


@functools.cache
def _run(session, kinect_back=False):
    """Run the segmenter over a whole session; ``kinect_back``: report back-facing skeletons the
    way a Kinect does (labels swapped, feet forward)."""
    src = source(session, True, False)
    seg = Segmenter(Params(), src.calibration)
    views, caps, stances = [], [], []
    for f in session_frames(session, True):
        fs = frameset(f)
        name, _, _, facing = _phase_at(src.phases, f.stamp_ns / 1e9)
        if kinect_back and facing == "away":
            fs.bodies = [kinect_style_back(fs.bodies[0])]
        o = seg.process(fs)
        assert o.reject is None, o.reject
        views.append((f.stamp_ns / 1e9, facing, name, o.scan_view["view"]["facing"], o.scan_view["scan_pose"]))
        if o.stance:
            stances.append(o.stance)
        if o.capture:
            caps.append(o.capture)
    o = seg.finish()
    if o.capture:
        caps.append(o.capture)
    return src, seg, views, caps, stances


@pytest.mark.parametrize("session,kinect_back", [("quick", False), ("back_first", False), ("back_first", True)])
def test_one_capture_with_frames_inside_the_windows(session, kinect_back):
    src, seg, views, caps, stances = _run(session, kinect_back)
    assert len(caps) == 1, f"{len(caps)} captures; stances {[(s.facing, s.t0_s) for s in stances]}"
    cap = caps[0]
    assert cap["mode"] == "auto" and cap["capture_id"] == 1
    for key, want in (("front", "front"), ("back", "back")):
        v = cap[key]
        t = v["stamp_ns"] / 1e9
        ph = _phase_at(src.phases, t)
        assert ph is not None and ph[0] == want, f"{key} view at {t:.2f} s is in {ph}"
        assert v["facing"] == ("towards" if key == "front" else "away")
    # the back view's skeleton describes the person facing away (mirrored where it came Kinect-style)
    assert labels_facing(cap["back"]["body"]) == "away"
    assert labels_facing(cap["front"]["body"]) == "towards"
    b = cap["back"]["body"]["position_m"]
    for a, f in (("AnkleLeft", "FootLeft"), ("AnkleRight", "FootRight")):
        assert b[INDEX[f], 2] > b[INDEX[a], 2], "back view's toes must point away from the camera"
    # both stances found and classified
    assert sorted(s.facing for s in stances) == ["away", "towards"]


@pytest.mark.parametrize("session", ["quick", "back_first"])
def test_per_frame_facing_in_the_still_phases(session):
    src, seg, views, caps, stances = _run(session)
    for want in ("towards", "away"):
        got = [v[3] for v in views if v[1] == want and v[2] in ("front", "back")]
        right = sum(g == want for g in got)
        assert right >= 0.9 * len(got), f"{want}: {right}/{len(got)} frames right ({got})"
        assert all(g in (want, "unknown") for g in got)


def test_check_scanning_pose_rejects_arms_down_out_of_view_and_occluded():
    b = tpose_body(z=2.2)
    cal = source("quick", True, False).calibration
    j = b["position_m"].astype(np.float64)
    st = b["tracking_state"]
    assert check_scanning_pose(j, st, intr=cal.depth).ok
    down = j.copy()
    for s in ("Left", "Right"):
        sh = down[INDEX[f"Shoulder{s}"]]
        for k, name in enumerate((f"Elbow{s}", f"Wrist{s}", f"Hand{s}", f"HandTip{s}", f"Thumb{s}")):
            down[INDEX[name]] = sh + [0, -0.28 * (k + 1) if k < 2 else -0.6, 0]
    assert not check_scanning_pose(down, st, intr=cal.depth).arms
    far_left = j + [1.6, 0, 0]  # partly out of the image
    assert not check_scanning_pose(far_left, st, intr=cal.depth).in_view
    depth = np.full((424, 512), 3000, np.uint16)
    mask = np.zeros((424, 512), bool)
    uv = cal.depth.project(j)
    for u, v in uv:
        mask[int(v) - 2:int(v) + 3, int(u) - 2:int(u) + 3] = True
    depth[mask] = 2200
    assert check_scanning_pose(j, st, intr=cal.depth, depth_mm=depth, mask=mask).ok
    hu, hv = np.round(uv[INDEX["WristLeft"]]).astype(int)
    depth[hv - 3:hv + 4, hu - 3:hu + 4] = 1500  # something in front of the wrist, not the body
    mask[hv - 3:hv + 4, hu - 3:hu + 4] = False
    assert not check_scanning_pose(j, st, intr=cal.depth, depth_mm=depth, mask=mask).unoccluded


def test_selector_needs_half_a_second_of_stillness_and_picks_the_best_frame():
    sel = Selector()
    b = tpose_body()
    j = b["position_m"].astype(np.float64)
    rng = np.random.default_rng(0)
    out = []
    # 0.4 s still, then a jump (not still long enough), then 1.3 s still: one stance, decided 1 s
    # after it started
    for k in range(52):
        t = k / 30
        jj = j + (0.1 if k >= 12 else 0) + rng.normal(scale=0.002, size=j.shape)
        c = Candidate(t, k, 1000 + (50 if k == 30 else 0), 10.0, 0, 0.0, {"seq": k})
        st = sel.update(t, jj, True, 1.0, c)
        if st:
            out.append(st)
    assert len(out) == 1
    st = out[0]
    assert st.facing == "towards" and abs(st.t0_s - 12 / 30) < 1e-9
    assert st.best.seq == 30  # the most complete frame among the candidates (after 0.5 s still)
    assert st.candidates <= sel.p.keep and st.frames == 32  # frames 12..43: decided at t0 + 1 s


def test_a_stance_ended_by_a_bad_frame_still_completes_the_capture():
    src = source("quick", True, False)
    seg = Segmenter(Params(), src.calibration)
    caps = []
    for f in session_frames("quick", True):
        if f.stamp_ns / 1e9 > 3.1:  # the back stance is open (it would be decided at ~3.47 s)
            break
        o = seg.process(frameset(f))
        assert o.capture is None
    assert seg.selector.open is not None and seg.front is not None
    fs = frameset(f)
    fs.bodies = []  # the person is lost
    o = seg.process(fs)
    assert o.reject == "no_body" and o.scan_view is None
    assert o.stance is not None and o.stance.facing == "away"
    assert o.capture is not None and o.capture["back"]["stamp_ns"] / 1e9 >= src.phases[2][1]
