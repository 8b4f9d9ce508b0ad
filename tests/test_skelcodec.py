"""bodycast.skelcodec: size, error bounds, what the orientations keep, loss, corruption, the frame
format, and its exact bytes.

Most tests run on a synthetic recording (tests/recordings/synthetic-skeleton.npz, made by
scripts/make-skeleton-fixture.py: the synthetic sensor's moving body with Kinect-style
orientations and jitter), so they need nothing outside the repository; the sizes and the twist
convention are also checked on the real Kinect v2 recordings of ``../shared`` when present.
"""
from __future__ import annotations

import hashlib
import zlib
from pathlib import Path

import numpy as np
import pytest

from bodycast import rotations, skelcodec
from bodycast.skeleton import LEAVES, PARENTS
from bodycast.skeleton_file import load_recording
from bodycast.skelmetrics import errors, max_errors

from helpers_data import shared_data

SYNTHETIC = Path(__file__).parent / "recordings" / "synthetic-skeleton.npz"

FILES = ["recorded_skeleton.json", "Ges01_wavehand.csv", "Ges02_balancinghands.csv", "Ges03_drawlines.csv",
         "Ges04_comehere.csv"]
POS_BOUND_MM = 2.0
ROT_BOUND_DEG = 1.0
MEAN_BYTES_ORIENTED = 50  # kinectron, with orientations (issue 15)
MEAN_BYTES_POSITIONS = 40  # LabanotationSuite, positions only
LIVE = [j for j in range(25) if j not in LEAVES]


@pytest.fixture(scope="module")
def recordings():
    paths = shared_data(*(f"kinect2-skeleton/{f}" for f in FILES))
    return {f: load_recording(p) for f, p in zip(FILES, paths)}


@pytest.fixture(scope="module")
def kinectron(recordings):
    return recordings["recorded_skeleton.json"]


def synthetic_recording(has_orientation: bool = True) -> list[tuple[int, list[dict]]]:
    """[(stamp_ns, [body])] of the synthetic recording, as load_recording gives a file's."""
    z = np.load(SYNTHETIC)
    out = []
    for s, p, q, t in zip(z["stamp_ns"], z["position_m"], z["orientation_xyzw"], z["tracking_state"]):
        if not has_orientation:
            q = np.zeros_like(q)
        out.append((int(s), [{"tracking_id": 7, "body_number": 0, "position_m": p, "orientation_xyzw": q,
                              "tracking_state": t, "has_orientation": has_orientation}]))
    return out


@pytest.fixture(scope="module")
def synthetic():
    return synthetic_recording()


@pytest.fixture(params=["synthetic", "kinectron"])
def oriented(request):
    """A recording with Kinect orientations: the synthetic one, and the real one when present."""
    return request.getfixturevalue(request.param)


# payloads of the synthetic recording (sha256 of each payload's 2-byte length and bytes, in order),
# recorded before the codec's helpers and metrics moved out (issue 25): a refactor must not move a bit
DIGESTS = {"default": "2e7ba864f2e50638502c070cffe6362793e6b2089eea8ca2274a8fcf84554985",
           "whole": "a407d06c428afa4781fb6785d39140adfdc4c0e47c53e9126566a22ef78a276d",
           "positions_only": "450a0b630c8f10c059ac1a8222dd0e5369643578221c99dfde9f5543deb34f4d"}


@pytest.mark.parametrize("case", sorted(DIGESTS))
def test_payloads_are_byte_exact(case):
    frames = synthetic_recording(has_orientation=case != "positions_only")
    enc, dec = skelcodec.Encoder(derive_swing=case != "whole"), skelcodec.Decoder()
    h = hashlib.sha256()
    for stamp, bodies in frames:
        p = enc.encode(bodies[0], stamp)
        assert dec.decode(p) is not None
        h.update(len(p).to_bytes(2, "little") + p)
    assert h.hexdigest() == DIGESTS[case]


def _round_trip(frames, keyframe_interval: int = 30, **kw) -> dict:
    """Every body of every frame through one Encoder and Decoder: payload count, mean bytes, and the
    largest joint (mm) and rotation (deg; on what is sent, and whole) errors against the float input."""
    enc, dec = skelcodec.Encoder(keyframe_interval, **kw), skelcodec.Decoder()
    sizes, pe, re, rf = [], 0.0, 0.0, 0.0
    for stamp, bodies in frames:
        for b in bodies:
            p = enc.encode(b, stamp)
            d = dec.decode(p)
            assert d is not None, "decoder lost sync on a lossless stream"
            e = errors(b, d)
            pe, re, rf = max(pe, e["joint_mm"]), max(re, e["rotation_deg"]), max(rf, e["rotation_full_deg"])
            sizes.append(len(p))
    return {"frames": len(sizes), "bytes_per_frame_mean": float(np.mean(sizes)), "max_joint_error_mm": pe,
            "max_rotation_error_deg": re, "max_rotation_full_error_deg": rf}


def test_synthetic_round_trip_within_bounds(synthetic):
    r = _round_trip(synthetic, keyframe_interval=30)
    assert r["frames"] == len(synthetic)
    assert r["max_joint_error_mm"] <= POS_BOUND_MM and 0.5 < r["max_rotation_error_deg"] <= ROT_BOUND_DEG, r
    assert r["bytes_per_frame_mean"] <= 60, r  # the real recording: 45.9 (test below)
    p = _round_trip(synthetic_recording(has_orientation=False), keyframe_interval=30)
    assert p["max_joint_error_mm"] <= POS_BOUND_MM and p["max_rotation_error_deg"] == 0, p
    assert p["bytes_per_frame_mean"] < r["bytes_per_frame_mean"], (p, r)


@pytest.mark.parametrize("name", FILES)
def test_real_recording_round_trip_within_bounds(recordings, name):
    r = _round_trip(recordings[name], keyframe_interval=30)
    assert r["frames"] == sum(len(b) for _, b in recordings[name]) > 100
    assert r["bytes_per_frame_mean"] <= (MEAN_BYTES_ORIENTED if name.endswith(".json") else MEAN_BYTES_POSITIONS), r
    assert r["max_joint_error_mm"] <= POS_BOUND_MM, r
    assert r["max_rotation_error_deg"] <= ROT_BOUND_DEG, r
    if name.endswith(".json"):
        assert r["max_rotation_error_deg"] > 0.5  # orientations really coded, on a 1.74 deg lattice


def test_whole_orientations_when_asked(oriented):
    r = _round_trip(oriented, derive_swing=False)
    assert r["max_rotation_full_error_deg"] <= 0.87 + 1e-3 and r["max_joint_error_mm"] <= POS_BOUND_MM, r
    assert r["bytes_per_frame_mean"] <= 70, r


def test_twist_orientations_keep_kinects_convention(oriented):
    """Kinect's orientation +Y runs along the bone ending at the joint: the decoded +Y is the
    decoded bone, and the twist about it is within the bound, whatever the bone's own error."""
    enc, dec = skelcodec.Encoder(30), skelcodec.Decoder()
    for stamp, bodies in oriented[:60]:
        b = bodies[0]
        d = dec.decode(enc.encode(b, stamp))
        assert d["swing_from_bone"][LIVE].all() and not d["swing_from_bone"][list(LEAVES)].any()
        P = d["position_m"].astype(np.float64)
        for j in LIVE:
            bone = P[1] - P[0] if j == 0 else P[j] - P[PARENTS[j]]
            y = rotations.quat_to_mat(d["orientation_xyzw"][j].astype(np.float64))[:, 1]
            assert np.degrees(np.arccos(min(1.0, y @ bone / np.linalg.norm(bone)))) < 0.05
        assert errors(b, d)["rotation_deg"] <= enc.max_twist_error_deg + 1e-3


def test_a_joint_leaving_its_bone_forces_a_keyframe_and_goes_whole(synthetic):
    enc, dec = skelcodec.Encoder(30), skelcodec.Decoder()
    tilt = rotations.qexp_deg(np.array([25.0, 0, 0]))  # +Y tilted 25 deg off the bone
    for i, (stamp, bodies) in enumerate(synthetic[:12]):
        b = bodies[0]
        if i >= 5:
            q = np.asarray(b["orientation_xyzw"], np.float64).copy()
            q[5] = rotations.qmul(q[5], tilt)
            b = dict(b, orientation_xyzw=q.astype(np.float32))
        d = dec.decode(enc.encode(b, stamp))
        assert d["keyframe"] == (i in (0, 5)), i
        assert bool(d["swing_from_bone"][5]) == (i < 5) and d["swing_from_bone"][4]
        e = errors(b, d)
        assert e["rotation_deg"] <= ROT_BOUND_DEG and e["joint_mm"] <= POS_BOUND_MM
        if i >= 5:
            err5 = rotations.rotation_error_deg(np.asarray(b["orientation_xyzw"][5], np.float64),
                                                d["orientation_xyzw"][5].astype(np.float64))
            assert err5 <= 0.87 + 1e-3  # that joint's whole rotation


def test_decoded_fields_match_input(synthetic):
    enc, dec = skelcodec.Encoder(10), skelcodec.Decoder()
    for i, (stamp, bodies) in enumerate(synthetic[:40]):
        b = bodies[0]
        d = dec.decode(enc.encode(b, stamp))
        assert d["body_id"] == d["body_number"] == b["body_number"]
        assert d["tracking_id"] == b["tracking_id"]
        assert d["stamp_ns"] == stamp // 1000 * 1000
        assert d["seq"] == i and d["keyframe"] == (i % 10 == 0)
        assert d["has_orientation"] and not d["gone"]
        assert d["position_m"].dtype == np.float32 and d["position_m"].shape == (25, 3)
        assert d["orientation_xyzw"].dtype == np.float32 and d["orientation_xyzw"].shape == (25, 4)
        assert d["swing_from_bone"].dtype == bool and d["swing_from_bone"].shape == (25,)
        np.testing.assert_array_equal(d["tracking_state"], b["tracking_state"])
        # leaf joints keep their zero quaternions
        assert not d["orientation_xyzw"][list(LEAVES)].any()
        assert np.allclose(np.linalg.norm(d["orientation_xyzw"][LIVE], axis=1), 1, atol=1e-5)


def test_stamps_at_any_resolution(synthetic):
    """Millisecond stamps travel in millisecond units; a stamp off that grid forces a keyframe and
    comes through exactly; so do microsecond stamps, a pause of 100 s, and a jump of two days (past
    what a delta frame's time step can say: a keyframe)."""
    enc, dec = skelcodec.Encoder(100), skelcodec.Decoder()
    base = 1_700_000_000_000_000_000
    t1 = base + 200_066_789_000
    stamps = [base + i * 33_000_000 for i in range(6)] + [base + 200_000_123_000, base + 200_033_456_000, t1,
                                                          t1 + 100 * 10 ** 9, t1 + 86_400 * 10 ** 9 * 2]
    keys = []
    for i, s in enumerate(stamps):
        d = dec.decode(enc.encode(synthetic[i][1][0], s))
        assert d["stamp_ns"] == s
        keys.append(d["keyframe"])
    assert keys == [True] + [False] * 5 + [True, False, False, False, True]
    with pytest.raises(ValueError):
        enc.encode(synthetic[0][1][0], -5)


def test_tracking_state_changes_are_sent():
    frames = synthetic_recording(has_orientation=False)
    states = {tuple(b[0]["tracking_state"]) for _, b in frames}
    enc, dec = skelcodec.Encoder(1000), skelcodec.Decoder()
    for stamp, bodies in frames:
        np.testing.assert_array_equal(dec.decode(enc.encode(bodies[0], stamp))["tracking_state"], bodies[0]["tracking_state"])
    assert len(states) == 2  # some joints inferred for a while
    b = dict(frames[0][1][0])
    for i in range(3):
        st = np.full(25, 2, np.uint8)
        st[[3, 7, 11][i]] = i % 3
        d = dec.decode(enc.encode(dict(b, tracking_state=st), frames[-1][0] + (i + 1) * 33_000_000))
        np.testing.assert_array_equal(d["tracking_state"], st)


def test_q_and_minus_q_give_the_same_frame(oriented):
    stamp, bodies = oriented[5]
    b = dict(bodies[0])
    neg = dict(b, orientation_xyzw=-b["orientation_xyzw"])
    assert skelcodec.Encoder().encode(b, stamp) == skelcodec.Encoder().encode(neg, stamp)
    for whole in (False, True):
        e1, e2 = skelcodec.Encoder(derive_swing=not whole), skelcodec.Encoder(derive_swing=not whole)
        for s, bs in oriented[:8]:
            assert e1.encode(bs[0], s) == e2.encode(dict(bs[0], orientation_xyzw=-bs[0]["orientation_xyzw"]), s)


def test_rotation_bound_holds_for_random_and_flipping_rotations():
    """Worst cases (whole orientations: these do not follow the bones): uniform random rotations,
    angles near 180 deg, and 176-deg Kinect-like flips."""
    rng = np.random.default_rng(3)
    enc, dec = skelcodec.Encoder(7), skelcodec.Decoder()
    base = {"body_number": 2, "tracking_id": 9, "tracking_state": np.full(25, 2, np.uint8), "has_orientation": True}
    worst = 0.0
    q = rng.normal(size=(25, 4))
    for t in range(200):
        if t % 3 == 0:
            q = rng.normal(size=(25, 4))  # anything
        elif t % 3 == 1:  # near 180 deg about a random axis
            ax = rng.normal(size=(25, 3))
            ax /= np.linalg.norm(ax, axis=1, keepdims=True)
            ang = np.radians(rng.uniform(178, 180, (25, 1)))
            q = np.concatenate([ax * np.sin(ang / 2), np.cos(ang / 2)], 1)
        else:  # flip of 176 deg from the last frame
            ax = rng.normal(size=(25, 3))
            ax /= np.linalg.norm(ax, axis=1, keepdims=True)
            r = np.concatenate([ax * np.sin(np.radians(88)), np.full((25, 1), np.cos(np.radians(88)))], 1)
            q = rotations.qmul(q / np.linalg.norm(q, axis=1, keepdims=True), r)
        q = q / np.linalg.norm(q, axis=1, keepdims=True)
        qs = q.copy()
        qs[list(LEAVES)] = 0
        body = dict(base, position_m=rng.normal(scale=0.5, size=(25, 3)).astype(np.float32) + [0, 0, 2.5],
                    orientation_xyzw=qs.astype(np.float32))
        d = dec.decode(enc.encode(body, 1_000_000_000 + t * 33_333_333))
        assert not d["swing_from_bone"].any()
        pe, re = max_errors(body, d)
        assert pe <= POS_BOUND_MM
        worst = max(worst, re)
    assert worst <= ROT_BOUND_DEG
    assert worst > 0.3  # the lattice really is ~1 deg


def test_twist_bound_holds_for_flipping_twists(synthetic):
    """Kinect's twist flips (up to 176 deg between frames) about bones that keep their direction."""
    rng = np.random.default_rng(4)
    enc, dec = skelcodec.Encoder(15), skelcodec.Decoder()
    worst = 0.0
    for stamp, bodies in synthetic[:90]:
        b = bodies[0]
        q = np.asarray(b["orientation_xyzw"], np.float64).copy()
        ang = rng.choice([0.0, 176.0, -176.0, 90.0], size=len(LIVE)) + rng.normal(0, 20, len(LIVE))
        for j, a in zip(LIVE, ang):  # twist about the joint's own +Y: the bone stays where it is
            q[j] = rotations.qmul(q[j], rotations.qexp_deg(np.array([0.0, a, 0.0])))
        b = dict(b, orientation_xyzw=q.astype(np.float32))
        d = dec.decode(enc.encode(b, stamp))
        assert d["swing_from_bone"][LIVE].all()
        worst = max(worst, errors(b, d)["rotation_deg"])
    assert 0.3 < worst <= enc.max_twist_error_deg + 1e-3


def test_positions_only_source():
    stamp, bodies = synthetic_recording(has_orientation=False)[0]
    assert not bodies[0]["has_orientation"]
    d = skelcodec.Decoder().decode(skelcodec.Encoder().encode(bodies[0], stamp))
    assert not d["has_orientation"] and not d["orientation_xyzw"].any()


def _stream(frames, interval, bodies_key=0):
    enc = skelcodec.Encoder(interval)
    return [enc.encode(b[bodies_key], s) for s, b in frames]


def test_resync_after_loss_within_one_keyframe_interval(synthetic):
    n = 10
    payloads = _stream(synthetic[:80], n)
    dec = skelcodec.Decoder()
    out = []
    for i, p in enumerate(payloads):
        if i in (13, 14, 47):  # injected loss
            continue
        out.append((i, dec.decode(p)))
    got = {i for i, d in out if d is not None}
    # frames 15..19 cannot be decoded (no reference), 20 is a keyframe and resyncs
    assert got >= set(range(0, 13)) | set(range(20, 47)) | set(range(50, 80))
    assert not got & (set(range(15, 20)) | {48, 49})
    assert dec.waiting["gap"] == 2
    for i, d in out:
        if d is not None:
            assert d["seq"] == i
            pe, re = max_errors(synthetic[i][1][0], d)
            assert pe <= POS_BOUND_MM and re <= ROT_BOUND_DEG


def test_late_joiner_waits_for_a_keyframe(synthetic):
    payloads = _stream(synthetic[:40], 15)
    dec = skelcodec.Decoder()
    res = [dec.decode(p) for p in payloads[4:]]
    first = next(i for i, d in enumerate(res) if d is not None) + 4
    assert first == 15 and res[first - 4]["keyframe"]
    assert dec.waiting["no_keyframe"] == 11
    assert all(d is not None for d in res[first - 4:])


def test_duplicates_and_reordered_frames_do_not_break_the_stream(synthetic):
    payloads = _stream(synthetic[:12], 30)
    dec = skelcodec.Decoder()
    assert dec.decode(payloads[0]) is not None
    assert dec.decode(payloads[1]) is not None
    assert dec.decode(payloads[1]) is None and dec.waiting["duplicate"] == 1
    assert dec.decode(payloads[2]) is not None


def test_several_bodies_and_gone_frames(synthetic):
    enc, dec = skelcodec.Encoder(5), skelcodec.Decoder()
    a = synthetic[0][1][0]
    seen = {}
    for t, (stamp, bodies) in enumerate(synthetic[:30]):
        b0 = dict(bodies[0], body_number=0)
        b5 = dict(bodies[0], body_number=5, tracking_id=77,
                  position_m=(bodies[0]["position_m"] + np.float32([0.8, 0, 0.3])).astype(np.float32))
        present = [b0, b5] if t < 20 else [b0]
        for p in enc.encode_all(present, stamp):
            d = dec.decode(p)
            seen.setdefault(d["body_id"], []).append(d)
    assert len(seen[0]) == 30 and len(seen[5]) == 21
    assert seen[5][-1]["gone"] and not any(d["gone"] for d in seen[5][:-1])
    assert seen[5][0]["tracking_id"] == 77
    np.testing.assert_allclose(seen[5][3]["position_m"], synthetic[3][1][0]["position_m"] + np.float32([0.8, 0, 0.3]), atol=0.002)
    assert a is not None
    with pytest.raises(ValueError):
        enc.encode(dict(a, body_number=6), 0)


def test_corrupt_and_truncated_payloads_raise_counted_reasons(synthetic):
    payloads = _stream(synthetic[:60], 10)
    rng = np.random.default_rng(1)
    reasons = {}
    for i in range(600):
        p = bytearray(payloads[i % len(payloads)])
        kind = i % 4
        if kind == 0:
            p = p[: rng.integers(0, len(p))]
        elif kind == 1:
            p[rng.integers(0, len(p))] ^= 1 << int(rng.integers(0, 8))
        elif kind == 2:  # valid CRC over garbage: exercises the parser itself
            body = bytearray(p[:-2])
            for _ in range(3):
                body[rng.integers(1, len(body))] = rng.integers(0, 256)
            crc = zlib.crc32(body) & 0xFFFF
            p = body + bytes([crc & 0xFF, crc >> 8])
        else:  # truncated with a recomputed CRC
            body = bytearray(p[: max(4, len(p) - 2 - int(rng.integers(1, 10)))])
            crc = zlib.crc32(body) & 0xFFFF
            p = body + bytes([crc & 0xFF, crc >> 8])
        dec = skelcodec.Decoder()
        if kind >= 2:
            dec.decode(payloads[(i % len(payloads)) // 10 * 10])  # give it a keyframe to predict from
        try:
            dec.decode(bytes(p))
        except skelcodec.CorruptFrame as e:
            reasons[e.reason] = reasons.get(e.reason, 0) + 1
    assert reasons.get("truncated", 0) > 0 and reasons.get("bad_crc", 0) > 100
    assert set(reasons) <= {"truncated", "bad_magic", "bad_crc", "bad_body_id", "bad_bitstream"}


def test_peek_reads_the_header(synthetic):
    p = _stream(synthetic[:3], 30)
    h = skelcodec.peek(p[0])
    assert h == {"body_id": 0, "seq": 0, "keyframe": True, "gone": False, "has_orientation": True}
    assert skelcodec.peek(p[2])["seq"] == 2 and not skelcodec.peek(p[2])["keyframe"]


def test_format_1_frames_are_refused_and_format_2_is_marked(synthetic):
    p = _stream(synthetic[:2], 30)
    assert all(x[0] >> 4 == 0xC for x in p)  # format 2
    old = bytearray([0xB1, 0x03, 0x00, 0x00]) + bytes(20)  # a format-1 keyframe header
    crc = zlib.crc32(old) & 0xFFFF
    with pytest.raises(skelcodec.CorruptFrame) as e:
        skelcodec.Decoder().decode(bytes(old + bytes([crc & 0xFF, crc >> 8])))
    assert e.value.reason == "bad_magic"


def test_sequence_wraps_at_13_bits_and_counts_on(synthetic):
    enc, dec = skelcodec.Encoder(7), skelcodec.Decoder()
    enc._seq[0] = skelcodec.SEQ_MOD - 5  # as if 8187 frames had gone before
    seqs, wire = [], []
    for stamp, bodies in synthetic[:12]:
        p = enc.encode(bodies[0], stamp)
        wire.append(skelcodec.peek(p)["seq"])
        d = dec.decode(p)
        if d is not None:
            seqs.append(d["seq"])
    assert wire[:6] == [8188, 8189, 8190, 8191, 0, 1]
    # the decoder joined at a keyframe: from there its counts run on past the wrap, 16 bits wide
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs))) and len(seqs) >= 5
