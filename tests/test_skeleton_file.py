"""bodycast.skeleton_file's readers and the sensor's skeleton-file source: the real kinectron
JSON and LabanotationSuite CSV samples, a generated NTU RGB+D .skeleton file, and strict errors
for malformed input."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from bodycast import codec
from bodycast.camera import kinect2
from bodycast.errors import SourceError
from bodycast.skeleton import INDEX, JOINTS, LEAVES, MIRROR, N_JOINTS
from bodycast.skeleton_file import detect_format, guess_format, load_recording, read_skeleton_file
from services.sensor.skeleton_source import SkeletonFileSource

from helpers_data import GESTURES, KINECTRON, shared_data


@pytest.fixture(scope="module")
def kinectron():
    src = SkeletonFileSource(shared_data(KINECTRON))
    return src, list(src.frames())


@pytest.fixture(scope="module")
def kinectron_raw():
    return json.loads(shared_data(KINECTRON).read_text())


def _stack(frames, key):
    return np.stack([f.bodies[0][key] for f in frames])


def _check_anatomy(P: np.ndarray):
    """P: (F, 25, 3) positions of a person facing the camera. Medians over frames."""
    y = np.median(P[..., 1], axis=0)
    x = np.median(P[..., 0], axis=0)
    J = INDEX
    chain = ["Head", "Neck", "SpineShoulder", "SpineMid", "SpineBase"]
    for a, b in zip(chain, chain[1:]):
        assert y[J[a]] > y[J[b]], f"{a} not above {b}"
    for side in ("Left", "Right"):
        assert y[J["SpineBase"]] > y[J["Knee" + side]] > y[J["Ankle" + side]], side
        assert y[J["SpineBase"]] > y[J["Foot" + side]]
        assert y[J["Shoulder" + side]] > y[J["Hip" + side]]
    # facing the sensor, the person's left is the sensor's right: lower +X (+X = sensor's left)
    for j, name in enumerate(JOINTS):
        if "Left" in name:
            assert x[j] < x[MIRROR[j]], f"{name} not on the body's left side (x {x[j]:.3f} vs {x[MIRROR[j]]:.3f})"
    # every bone is short: neighbours in the hierarchy are neighbours in space
    from bodycast.skeleton import bones
    for p, c in bones():
        assert np.median(np.linalg.norm(P[:, c] - P[:, p], axis=-1)) < 0.55, (JOINTS[p], JOINTS[c])


# ----------------------------------------------------------------------------------- kinectron

def test_kinectron_frames_timing_and_ids(kinectron, kinectron_raw):
    src, frames = kinectron
    assert src.name == "skeleton-file" and src.format == "kinectron-json"
    assert src.frame_count == len(frames) == len(kinectron_raw) == 286
    assert [f.seq for f in frames] == list(range(286))
    stamps = np.array([f.stamp_ns for f in frames])
    assert stamps[0] == kinectron_raw[0]["record_timestamp"] * 1_000_000
    assert (stamps == np.array([r["record_timestamp"] for r in kinectron_raw]) * 1_000_000).all()
    assert np.all(np.diff(stamps) > 0)
    assert 9.4 < src.duration_s < 9.8
    assert 29.0 < (len(frames) - 1) / src.duration_s < 31.0
    assert abs(np.median(np.diff(stamps)) / 1e6 - 33.3) < 1.0
    for f in frames:
        assert f.color_bgr is None and f.depth_mm is None and f.body_index is None
        assert len(f.bodies) == 1
        b = f.bodies[0]
        assert b["tracking_id"] == 72057594037928243 and b["body_number"] == 0
        assert b["has_orientation"] is True
        assert (b["tracking_state"] == 2).all()
    assert src.has_orientation
    assert src.calibration.source == "skeleton-file"


def test_kinectron_values_joint_order_and_quaternions(kinectron, kinectron_raw):
    _, frames = kinectron
    P = _stack(frames, "position_m")
    Q = _stack(frames, "orientation_xyzw")
    assert P.shape == (286, 25, 3) and P.dtype == np.float32
    assert Q.shape == (286, 25, 4) and Q.dtype == np.float32
    r = kinectron_raw[100]["joints"][INDEX["ElbowRight"]]
    np.testing.assert_allclose(P[100, INDEX["ElbowRight"]], [r["cameraX"], r["cameraY"], r["cameraZ"]], rtol=1e-6)
    np.testing.assert_allclose(Q[100, INDEX["ElbowRight"]],
                               [r["orientationX"], r["orientationY"], r["orientationZ"], r["orientationW"]], rtol=1e-6)
    assert 1.6 < P[..., 2].min() and P[..., 2].max() < 2.7  # 1.7-2.6 m away
    _check_anatomy(P)
    norms = np.linalg.norm(Q, axis=-1)
    assert (norms[:, list(LEAVES)] == 0).all(), "leaf joints carry zero quaternions"
    inner = [j for j in range(N_JOINTS) if j not in LEAVES]
    np.testing.assert_allclose(norms[:, inner], 1.0, atol=1e-5)


def test_kinectron_positions_project_onto_its_own_depth_pixels(kinectron, kinectron_raw):
    """The file also stores each joint's depth-image position (normalised): projecting the camera-space
    joint through the published (nominal Kinect v2) intrinsics must land there — this pins the axis
    convention (+X sensor's left, mirrored image) and the calibration choice."""
    src, frames = kinectron
    d = src.calibration.depth
    P = _stack(frames, "position_m").reshape(-1, 3)
    uv = d.project(P)
    ref = np.array([[j["depthX"] * d.width_px, j["depthY"] * d.height_px] for r in kinectron_raw for j in r["joints"]])
    err = np.linalg.norm(uv - ref, axis=-1)
    assert np.median(err) < 3.0 and np.percentile(err, 99) < 6.0, (np.median(err), err.max())


def test_bodies_validate_against_the_schema(kinectron):
    _, frames = kinectron
    for src_frames in (frames[:3], list(SkeletonFileSource(shared_data(GESTURES[0])).frames())[:3]):
        for f in src_frames:
            parts = codec.encode(codec.make_header("bodies", f.seq, f.stamp_ns), {"bodies": f.bodies})
            back = codec.decode(parts).fields["bodies"]
            np.testing.assert_array_equal(back[0]["position_m"], f.bodies[0]["position_m"])


# ----------------------------------------------------------------------------------- CSV

def _csv_lines(p: Path) -> list[str]:
    return [ln for ln in p.read_text().split("\n") if ln.strip()]


@pytest.mark.parametrize("path", GESTURES, ids=lambda p: p.split("/")[-1])
def test_labanotation_csv(path):
    path = shared_data(path)
    lines = _csv_lines(path)
    assert 154 <= len(lines) <= 213
    src = SkeletonFileSource(path)
    frames = list(src.frames())
    assert src.format == "labanotation-csv" and src.frame_count == len(frames) == len(lines)
    assert src.has_orientation is False
    stamps = np.array([f.stamp_ns for f in frames])
    ticks = np.array([int(ln.split(",")[0]) for ln in lines])
    assert (stamps == ticks * 100).all() and stamps[0] == ticks[0] * 100
    steps_ms = np.diff(stamps) / 1e6
    assert abs(np.median(steps_ms) - 33.0) < 0.5 and steps_ms.min() > 30
    P = _stack(frames, "position_m")
    for k in (0, len(lines) // 2, len(lines) - 1):  # the file's own numbers, in JointType order
        vals = lines[k].rstrip(",").split(",")[1:]
        exp = np.array(vals, float).reshape(25, 4)
        np.testing.assert_allclose(P[k], exp[:, :3], rtol=1e-6)
        assert (frames[k].bodies[0]["tracking_state"] == exp[:, 3]).all()
    for f in frames:
        b = f.bodies[0]
        assert b["has_orientation"] is False and not b["orientation_xyzw"].any()
        assert set(np.unique(b["tracking_state"])) <= {0, 1, 2}
    _check_anatomy(P)


# ----------------------------------------------------------------------------------- NTU

def _ntu_joint_line(p, q_xyzw, state, calib):
    """One NTU joint line: x y z depthX depthY colorX colorY orientationW X Y Z trackingState."""
    du, dv = calib.depth.project(p[None])[0]
    cu, cv = calib.color.project((calib.depth_to_color(p[None]))[0][None])[0]
    x, y, z, w = q_xyzw
    vals = [*p, du, dv, cu, cv, w, x, y, z]
    return " ".join(f"{v:.7g}" for v in vals) + f" {int(state)}"


def write_ntu(path: Path, frames_bodies: list[list[tuple[int, np.ndarray, np.ndarray, np.ndarray]]]) -> None:
    """Write an NTU RGB+D .skeleton file. frames_bodies: per frame a list of bodies
    (bodyID, (25,3) positions m, (25,4) quaternions x,y,z,w, (25,) tracking states)."""
    calib = kinect2()
    out = [str(len(frames_bodies))]
    for bodies in frames_bodies:
        out.append(str(len(bodies)))
        for tid, pos, quat, state in bodies:
            out.append(f"{tid} 0 1 1 1 1 0 0.02764709 0.05745083 2")
            out.append("25")
            for j in range(25):
                out.append(_ntu_joint_line(pos[j], quat[j], state[j], calib))
    path.write_text("\r\n".join(out) + "\r\n")  # NTU files use CRLF line ends


@pytest.fixture(scope="module")
def ntu_case(tmp_path_factory, kinectron):
    """24 frames: body A (from kinectron) in 0-22, body B (A shifted 0.8 m to the sensor's left) in
    frames 4-15, body C (new id, listed before A) in 17-22, and an empty last frame 23."""
    _, frames = kinectron
    rng = np.random.default_rng(3)
    A, B, C = 72057594037931101, 72057594037931102, 72057594037931999
    fb, expect = [], []
    for i in range(24):
        pos = frames[i].bodies[0]["position_m"].astype(np.float64)
        quat = frames[i].bodies[0]["orientation_xyzw"].astype(np.float64)
        state = rng.choice([1, 2], 25, p=[0.1, 0.9])
        bodies = [] if i == 23 else [(A, pos, quat, state)]
        if 4 <= i < 16:
            bodies.append((B, pos + [0.8, 0.0, 0.3], quat, np.full(25, 2)))
        if 17 <= i < 23:
            bodies.insert(0, (C, pos + [-0.7, 0.0, 0.2], quat, np.full(25, 1)))
        fb.append(bodies)
    p = tmp_path_factory.mktemp("ntu") / "S001C001P001R001A001.skeleton"
    write_ntu(p, fb)
    return p, fb, (A, B, C)


def test_ntu_round_trip_multi_body_and_w_first(ntu_case):
    path, fb, (A, B, C) = ntu_case
    assert detect_format(path) == "ntu-skeleton"
    src = SkeletonFileSource(path)
    frames = list(src.frames())
    assert src.format == "ntu-skeleton" and src.frame_count == 24 and src.has_orientation
    assert [f.stamp_ns for f in frames] == [round(i * 1e9 / 30) for i in range(24)]
    for f, bodies in zip(frames, fb):
        assert [b["tracking_id"] for b in f.bodies] == [t for t, *_ in bodies]
        for b, (tid, pos, quat, state) in zip(f.bodies, bodies):
            np.testing.assert_allclose(b["position_m"], pos, rtol=1e-6, atol=1e-7)
            np.testing.assert_allclose(b["orientation_xyzw"], quat, rtol=1e-6, atol=1e-7)  # W-first in the file
            assert (b["tracking_state"] == state).all() and b["has_orientation"] is True
    numbers = {(f.seq, b["tracking_id"]): b["body_number"] for f in frames for b in f.bodies}
    assert {numbers[(s, A)] for s in range(23)} == {0}
    assert {numbers[(s, B)] for s in range(4, 16)} == {1}
    assert {numbers[(s, C)] for s in range(17, 23)} == {1}, "a new id takes the lowest free body number"
    assert frames[23].bodies == []
    q = frames[0].bodies[0]["orientation_xyzw"][INDEX["ElbowLeft"]]
    line = path.read_bytes().decode().splitlines()[3 + INDEX["ElbowLeft"] + 1].split()
    assert float(line[7]) == pytest.approx(q[3], rel=1e-6) and float(line[8]) == pytest.approx(q[0], rel=1e-6)
    _check_anatomy(np.stack([b["position_m"] for f in frames for b in f.bodies if b["tracking_id"] == A]))


def test_load_recording_gives_what_the_source_replays(ntu_case):
    """The floor's readers (what benchmarks and tests load) and the sensor's source agree."""
    path, fb, _ = ntu_case
    fmt, frames = read_skeleton_file(path)
    rec = load_recording(path)
    src = list(SkeletonFileSource(path).frames())
    assert fmt == "ntu-skeleton" and len(rec) == len(frames) == len(src) == len(fb)
    assert [s for s, _ in rec] == [f.stamp_ns for f in frames] == [f.stamp_ns for f in src]
    for (_, bodies), f in zip(rec, src):
        assert [b["tracking_id"] for b in bodies] == [b["tracking_id"] for b in f.bodies]
        for b, c in zip(bodies, f.bodies):
            np.testing.assert_array_equal(b["position_m"], c["position_m"])
            assert not b["position_m"].flags.writeable and b is not c


# ----------------------------------------------------------------------------------- malformed input

def _raises(path, line, field_part, msg_part=""):
    with pytest.raises(SourceError) as ei:
        SkeletonFileSource(path)
    e = ei.value
    assert e.file == str(path) and e.line == line, str(e)
    assert field_part in (e.field or ""), str(e)
    assert msg_part in e.message, str(e)
    text = str(e)
    assert text.startswith(f"{path}:{line}: " if line else f"{path}: ") and str(path) in text
    if field_part:
        assert f"field {e.field}: " in text
    return e


@pytest.fixture(scope="module")
def csv_lines():
    return shared_data(GESTURES[0]).read_text().split("\n")


def _write(tmp_path, name, lines):
    p = tmp_path / name
    p.write_text("\n".join(lines))
    return p


def test_csv_truncated_line(tmp_path, csv_lines):
    lines = list(csv_lines)
    lines[4] = lines[4][: len(lines[4]) // 2].rsplit(",", 1)[0]
    _raises(_write(tmp_path, "t.csv", lines), 5, "joint", "truncated")


def test_csv_letter_in_number(tmp_path, csv_lines):
    lines = list(csv_lines)
    vals = lines[6].split(",")
    vals[1 + 4 * INDEX["Head"] + 1] = "0.3x8"
    lines[6] = ",".join(vals)
    _raises(_write(tmp_path, "l.csv", lines), 7, "joint 3 (Head) Y", "not a number")


def test_csv_nan_and_inf(tmp_path, csv_lines):
    for bad in ("nan", "inf", "1e40"):
        lines = list(csv_lines)
        vals = lines[9].split(",")
        vals[1 + 4 * 20 + 2] = bad
        lines[9] = ",".join(vals)
        _raises(_write(tmp_path, "n.csv", lines), 10, "joint 20 (SpineShoulder) Z", "finite")


def test_csv_bad_state_timestamp_and_joint_count(tmp_path, csv_lines):
    lines = list(csv_lines)
    vals = lines[2].split(",")
    vals[4] = "3"
    lines[2] = ",".join(vals)
    _raises(_write(tmp_path, "s.csv", lines), 3, "joint 0 (SpineBase) trackingState")
    lines = list(csv_lines)
    lines[3], lines[4] = lines[4], lines[3]
    _raises(_write(tmp_path, "ts.csv", lines), 5, "timestamp", "not increasing")
    lines = list(csv_lines)
    lines[0] = lines[0].rstrip(",") + ",0.1,0.2,0.3,2,"  # 26 joints
    _raises(_write(tmp_path, "j.csv", lines), 1, "after joint 24", "got 105")
    lines = list(csv_lines)
    lines.insert(8, "")
    _raises(_write(tmp_path, "e.csv", lines), 9, "timestamp", "empty line")


def test_kinectron_errors(tmp_path, kinectron_raw):
    recs = json.loads(json.dumps(kinectron_raw[:12]))
    bad = json.loads(json.dumps(recs))
    del bad[5]["joints"][7]
    p = tmp_path / "j.json"
    p.write_text(json.dumps(bad))
    _raises(p, 1, "[5].joints", "expected 25 joints, got 24")

    bad = json.loads(json.dumps(recs))
    bad[3]["joints"][2]["cameraX"] = float("nan")
    p.write_text(json.dumps(bad))  # json writes NaN
    _raises(p, 1, "[3].joints[2].cameraX", "finite")

    bad = json.loads(json.dumps(recs))
    bad[4]["joints"][0]["cameraZ"] = "2.1"
    p.write_text(json.dumps(bad, indent=1))  # pretty-printed: the record's own line is reported
    text = p.read_text()
    starts = [i + 1 for i in range(len(text)) if text.startswith("\n {", i)]  # record openings
    e = _raises(p, text.count("\n", 0, starts[4]) + 1, "[4].joints[0].cameraZ", "expected a number")
    assert e.line > 100

    bad = json.loads(json.dumps(recs))
    bad[8]["record_timestamp"] = bad[7]["record_timestamp"] - 5
    p.write_text(json.dumps(bad))
    _raises(p, 1, "[8].record_timestamp", "backwards")

    bad = json.loads(json.dumps(recs))
    bad[2]["trackingId"] = "12a"
    p.write_text(json.dumps(bad))
    _raises(p, 1, "[2].trackingId")

    p.write_text(json.dumps(recs, indent=1)[:-5000])  # truncated
    with pytest.raises(SourceError) as ei:
        SkeletonFileSource(p)
    assert ei.value.line is not None and ei.value.line > 100 and "JSON" in ei.value.message
    assert str(ei.value).startswith(f"{p}:{ei.value.line}: ")

    bad = json.loads(json.dumps(recs))
    for r in bad[:7]:
        r["record_timestamp"] = 50
    for k, r in enumerate(bad[:7]):
        r["bodyIndex"] = k % 6
    p.write_text(json.dumps(bad))
    _raises(p, 1, "[6].bodyIndex", "twice")


def test_kinectron_groups_bodies_of_one_instant(tmp_path, kinectron_raw):
    recs = json.loads(json.dumps(kinectron_raw[:4]))
    two = json.loads(json.dumps(recs[1]))
    two["bodyIndex"], two["trackingId"] = 3, "72057594037928999"
    recs.insert(2, two)  # same record_timestamp as recs[1]
    p = tmp_path / "two.json"
    p.write_text(json.dumps(recs))
    src = SkeletonFileSource(p)
    frames = list(src.frames())
    assert src.frame_count == 4 and [len(f.bodies) for f in frames] == [1, 2, 1, 1]
    assert [b["body_number"] for b in frames[1].bodies] == [0, 3]
    assert frames[1].bodies[1]["tracking_id"] == 72057594037928999


def _ntu_lines(ntu_case):
    return ntu_case[0].read_bytes().decode().split("\r\n")


def test_ntu_errors(tmp_path, ntu_case):
    base = _ntu_lines(ntu_case)
    # line 1 frame count, 2 body count, 3 body info, 4 joint count, 5..29 joints of body 0
    lines = list(base)
    lines[3] = "24"
    _raises(_write(tmp_path, "a.skeleton", lines), 4, "joint count", "expected 25 joints, got 24")
    lines = list(base)
    t = lines[6].split()
    t[1] = "0.1l5"
    lines[6] = " ".join(t)
    _raises(_write(tmp_path, "b.skeleton", lines), 7, "joint 2 (Neck) y", "not a number")
    lines = list(base)
    t = lines[8].split()
    t[9] = "NaN"
    lines[8] = " ".join(t)
    _raises(_write(tmp_path, "c.skeleton", lines), 9, "joint 4 (ShoulderLeft) orientationY", "finite")
    lines = list(base)
    lines[10] = " ".join(lines[10].split()[:7])
    _raises(_write(tmp_path, "d.skeleton", lines), 11, "joint 6 (WristLeft) orientationW", "got 7")
    lines = list(base)
    lines[1] = "7"
    _raises(_write(tmp_path, "e.skeleton", lines), 2, "body count", "at most 6")
    lines = list(base)[:200]
    e = _raises(_write(tmp_path, "f.skeleton", lines), 200, "", "unexpected end of file")
    lines = list(base) + ["1"]
    _raises(_write(tmp_path, "g.skeleton", lines), len(base) + 1, "frame count", "extra data")
    lines = list(base)
    t = lines[2].split()
    t[0] = "-5"
    lines[2] = " ".join(t)
    _raises(_write(tmp_path, "h.skeleton", lines), 3, "bodyID", "unsigned 64-bit")
    lines = list(base)
    t = lines[2].split()
    t[9] = "2.5"
    lines[2] = " ".join(t)
    _raises(_write(tmp_path, "i.skeleton", lines), 3, "trackingState", "integer")


def test_missing_unknown_and_binary_files(tmp_path):
    _raises(tmp_path / "nope.json", None, "", "no such file")
    _raises(tmp_path, None, "", "directory")
    p = tmp_path / "notes.txt"
    p.write_text("hello world\nthis is not a skeleton\n")
    _raises(p, None, "", "unknown skeleton file format")
    p = tmp_path / "blob.skeleton"
    p.write_bytes(b"12\n\xff\xfe\x00garbage")
    _raises(p, 2, "", "UTF-8")
    p = tmp_path / "empty.csv"
    p.write_text("\n\n")
    _raises(p, None, "", "empty")


def test_format_detected_by_content(tmp_path, csv_lines, ntu_case):
    for name, text, fmt in (("a.dat", "\n".join(csv_lines), "labanotation-csv"),
                            ("b.dat", ntu_case[0].read_text(), "ntu-skeleton"),
                            ("c.dat", shared_data(KINECTRON).read_text()[:200000].rsplit(',{"bodyIndex"', 1)[0] + "]",
                             "kinectron-json")):
        p = tmp_path / name
        p.write_text(text)
        assert detect_format(p) == fmt
        assert SkeletonFileSource(p).format == fmt
    assert math.isfinite(SkeletonFileSource(tmp_path / "a.dat").duration_s)


def test_guess_format_is_plain():
    """The one format guess: by extension first, else by the text's head (no file needed)."""
    assert guess_format("a.JSON", "") == "kinectron-json"
    assert guess_format("a.skeleton", "[") == "ntu-skeleton"  # the extension wins
    assert guess_format("a.dat", '  [{"bodyIndex": 0}]') == "kinectron-json"
    assert guess_format("a.dat", "0," + "1,2,3,2," * 25 + "\n") == "labanotation-csv"
    assert guess_format("a.dat", "12\n1\n") == "ntu-skeleton"
    with pytest.raises(SourceError, match="a.dat: unknown skeleton file format"):
        guess_format("a.dat", "hello\n")
