"""The baselines' encoders: OSC 1.0 bytes checked by hand and by a decoder written here, the
thesis's skeleton frame (1,400 B of numbers, NRBF framing read back by a reader written here),
the raw Kinect frame's sum, and sizes that are positive and consistent with each other."""
import struct

import numpy as np
import pytest

from benchmarks import baselines as bl
from benchmarks.lib import nrbf
from bodycast.skeleton import N_JOINTS

from helpers_data import KINECTRON, data_path, needs_data


def _body(seed=0, has_orientation=True) -> dict:
    rng = np.random.default_rng(seed)
    p = rng.normal([0, 0.2, 2.0], 0.3, (N_JOINTS, 3)).astype(np.float32)
    q = rng.normal(size=(N_JOINTS, 4))
    q = (q / np.linalg.norm(q, axis=1, keepdims=True)).astype(np.float32)
    return {"position_m": p, "orientation_xyzw": q, "tracking_state": np.full(N_JOINTS, 2, np.uint8),
            "has_orientation": has_orientation}


# ---------------------------------------------------------------- OSC


def test_osc_message_matches_hand_computed_bytes():
    got = bl.osc_message("/VMC/Ext/Bone/Pos", "Hips", 1.0, -2.5)
    want = (b"/VMC/Ext/Bone/Pos\0\0\0"  # 17 chars + NUL, padded to 20
            b",sff\0\0\0\0"  # type tags, NUL, padded to 8
            b"Hips\0\0\0\0"  # 4 chars + NUL, padded to 8
            b"\x3f\x80\x00\x00"  # 1.0 big-endian float32
            b"\xc0\x20\x00\x00")  # -2.5
    assert got == want


def test_osc_bundle_matches_hand_computed_bytes():
    m = bl.osc_message("/a", 1)
    assert m == b"/a\0\0,i\0\0\0\0\0\x01"
    assert bl.osc_bundle([m]) == b"#bundle\0" + b"\0" * 7 + b"\x01" + b"\0\0\0\x0c" + m


def _osc_str(b: bytes, i: int) -> tuple[str, int]:
    end = b.index(b"\0", i)
    return b[i:end].decode("ascii"), (end + 4) & ~3


def _osc_decode_message(b: bytes) -> tuple[str, list]:
    addr, i = _osc_str(b, 0)
    tags, i = _osc_str(b, i)
    assert tags[0] == ","
    args = []
    for t in tags[1:]:
        if t == "s":
            s, i = _osc_str(b, i)
            args.append(s)
        else:
            args.append(struct.unpack_from(">f" if t == "f" else ">i", b, i)[0])
            i += 4
    assert i == len(b)
    return addr, args


def _osc_decode_bundle(b: bytes) -> list[tuple[str, list]]:
    head, i = _osc_str(b, 0)
    assert head == "#bundle" and struct.unpack_from(">Q", b, i)[0] == 1
    i += 8
    out = []
    while i < len(b):
        (n,) = struct.unpack_from(">i", b, i)
        out.append(_osc_decode_message(b[i + 4:i + 4 + n]))
        i += 4 + n
    assert i == len(b)
    return out


def test_vmc_bundle_round_trips():
    body = _body(1)
    msgs = _osc_decode_bundle(bl.vmc_bundle(body))
    assert len(msgs) == 1 + N_JOINTS
    assert msgs[0][0] == "/VMC/Ext/Root/Pos" and msgs[0][1][0] == "root"
    names = [a[0] for addr, a in msgs[1:]]
    assert all(addr == "/VMC/Ext/Bone/Pos" for addr, _ in msgs[1:])
    assert len(set(names)) == N_JOINTS and set(names) == set(bl.VMC_BONES.values())
    for _, a in msgs:
        assert len(a) == 8 and all(isinstance(x, float) for x in a[1:])
    hips = next(a for _, a in msgs[1:] if a[0] == "Hips")  # the root bone: position relative to nothing
    np.testing.assert_allclose(hips[1:4], body["position_m"][0], atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(hips[4:]), 1.0, atol=1e-5)


# ---------------------------------------------------------------- the thesis's skeleton frame


def _lps(b: bytes, i: int) -> tuple[str, int]:
    n, shift = 0, 0
    while True:
        c = b[i]
        i += 1
        n |= (c & 0x7F) << shift
        shift += 7
        if not c & 0x80:
            return b[i:i + n].decode(), i + n


def read_nrbf(b: bytes) -> tuple[list[str], list[float], list[int], list[bytes]]:
    """A reader for the records benchmarks.lib.nrbf writes: (class names declared, every float in
    order, every int32 array element and Int32 member, every byte array)."""
    i32 = lambda i: struct.unpack_from("<i", b, i)[0]  # noqa: E731
    assert b[0] == nrbf.HEADER and struct.unpack_from("<4i", b, 1) == (1, -1, 1, 0)
    i = 17
    meta: dict[int, tuple[str, list]] = {}  # object id -> (class name, [(binary type, primitive type)])
    classes, floats, ints, blobs = [], [], [], []

    def values(members, i):
        for bt, pt in members:
            if bt == nrbf.BT_PRIMITIVE:
                if pt == nrbf.PT_SINGLE:
                    floats.append(struct.unpack_from("<f", b, i)[0])
                else:
                    ints.append(i32(i))
                i += 4
            else:  # a MemberReference
                assert b[i] == nrbf.MEMBER_REFERENCE
                i += 5
        return i

    def record(i):
        t = b[i]
        i += 1
        if t == nrbf.BINARY_LIBRARY:
            _, i = _lps(b, i + 4)
        elif t == nrbf.CLASS_WITH_MEMBERS_AND_TYPES:
            oid, (name, i) = i32(i), _lps(b, i + 4)
            n = i32(i)
            i += 4
            for _ in range(n):
                _, i = _lps(b, i)
            bts = list(b[i:i + n])
            i += n
            members = []
            for bt in bts:
                if bt in (nrbf.BT_PRIMITIVE, nrbf.BT_PRIMITIVE_ARRAY):
                    members.append((bt, b[i]))
                    i += 1
                else:
                    assert bt == nrbf.BT_CLASS
                    _, i = _lps(b, i)
                    i += 4
                    members.append((bt, None))
            i += 4  # library id
            meta[oid] = (name, members)
            classes.append(name)
            i = values(members, i)
        elif t == nrbf.CLASS_WITH_ID:
            i = values(meta[i32(i + 4)][1], i + 8)
        elif t == nrbf.ARRAY_SINGLE_PRIMITIVE:
            n, pt = i32(i + 4), b[i + 8]
            i += 9
            if pt == nrbf.PT_INT32:
                ints.extend(struct.unpack_from(f"<{n}i", b, i))
                i += 4 * n
            else:
                blobs.append(b[i:i + n])
                i += n
        elif t == nrbf.BINARY_ARRAY:
            assert b[i + 4] == 0 and i32(i + 5) == 1
            n = i32(i + 9)
            assert b[i + 13] == nrbf.BT_CLASS
            _, i = _lps(b, i + 14)
            i += 4
            for _ in range(n):
                i = record(i)
        else:
            raise AssertionError(f"unexpected record type {t} at {i - 1}")
        return i

    while b[i] != nrbf.MESSAGE_END:
        i = record(i)
    assert i == len(b) - 1
    return classes, floats, ints, blobs


def test_thesis_frame_numbers_are_1400_bytes():
    for has_or in (True, False):
        assert len(bl.thesis_frame_numbers(_body(2, has_or))) == 1400


def test_thesis_frame_framing_reads_back_to_the_same_numbers():
    body = _body(3)
    framed = bl.thesis_frame(body)
    classes, floats, ints, blobs = read_nrbf(framed)
    assert classes == ["SkeletonFrame", "SerializableVector3", "SerializableQuaternion"]
    assert np.asarray(floats, np.float32).tobytes() == bl.thesis_frame_numbers(body)
    np.testing.assert_array_equal(np.asarray(floats[:75], np.float32).reshape(25, 3), body["position_m"])
    assert not ints and not blobs
    assert 1400 < len(framed) < bl.THESIS_FRAME_BYTES  # framing is most of the rest; the thesis's classes had more


def test_bone_positions_are_bone_midpoints():
    p = _body(4)["position_m"]
    b = bl.bone_positions(p)
    np.testing.assert_allclose(b[0], p[0])
    np.testing.assert_allclose(b[1], 0.5 * (p[0] + p[1]), atol=1e-7)  # SpineMid's bone starts at SpineBase


def test_nrbf_primitive_arrays_and_nested_objects_read_back():
    o = nrbf.Obj("Root", [("n", 7), ("ids", np.arange(5, dtype=np.int32)), ("rgb", b"\x01\x02\x03"),
                          ("kids", [nrbf.Obj("Kid", [("v", nrbf.Structs("V2", ("x", "y"), np.ones((3, 2), np.float32)))])] * 2)])
    classes, floats, ints, blobs = read_nrbf(nrbf.serialize(o))
    assert classes == ["Root", "Kid", "V2"]
    assert ints == [7, 0, 1, 2, 3, 4] and blobs == [b"\x01\x02\x03"] and floats == [1.0] * 12


# ---------------------------------------------------------------- sizes


def test_raw_kinect_frame_is_the_sum_of_its_parts():
    r = bl.raw_kinect_frame()
    assert r["bytes"] == 1920 * 1080 * 4 + 512 * 424 * 2 + 512 * 424 + r["skeleton_bytes"] == 8_946_664
    assert r["thesis_bytes"] == 8_900_664 and r["difference_bytes"] == 46_000


def test_skeleton_baselines_sizes_are_positive_and_consistent():
    frames = [(i * 33_000_000, [_body(i)]) for i in range(40)]
    r = bl.skeleton_baselines(frames)
    assert r["frames"] == 40
    t, z, o = r["thesis_frame"], r["float32_zstd"], r["vmc_osc"]
    assert t["numbers_bytes"] == 1400 < t["framed_bytes"]
    assert z["raw_bytes"] == 700 and 0 < z["per_frame_bytes"] and 0 < z["stream_bytes"]
    # 26 messages, each 20-B address + type tags + a padded name + 28 B of floats, plus bundle framing
    assert 26 * (20 + 12 + 28) < o["bundle_bytes"] < 26 * (20 + 12 + 28 + 24) + 16
    with pytest.raises(ValueError):
        bl.skeleton_baselines([(0, [])])


def test_zstd_stream_shares_context_across_frames():
    same = [bl.float32_joints(_body(5))] * 20
    alone, stream = bl.zstd_sizes(same)
    assert len(set(alone)) == 1 and stream[-1] < alone[-1]  # a repeated frame costs little in a stream


@needs_data(KINECTRON)
def test_skeleton_baselines_on_the_kinect_recording():
    from benchmarks.skeleton import measure
    from bodycast.skeleton_file import load_recording

    frames = load_recording(data_path(KINECTRON))
    r = bl.skeleton_baselines(frames)
    ours = measure(frames)["bytes_per_frame_mean"]
    assert r["frames"] == 286
    assert ours < r["float32_zstd"]["stream_bytes"] < r["float32_zstd"]["raw_bytes"] < r["vmc_osc"]["bundle_bytes"]


def test_model_baselines_are_consistent():
    from bodycast import demo_person

    m = demo_person.scan_like(1, 256)
    r = bl.model_baselines(m)
    n, f = len(m.vertices_m), len(m.faces)
    un = r["uncompressed_model"]
    assert un["bytes"] == n * (12 + 12 + 8) + f * 12 + un["texture_rgb_bytes"] == sum(
        v for k, v in un.items() if k.endswith("_bytes") and k != "bytes")
    ts = r["thesis_scan_file"]
    assert ts["parts"] == 21 and ts["part_triangles"] + ts["linking_triangles"] == f
    assert ts["bytes"] > n * (12 + 8) + f * 12  # every triangle and vertex went in, with framing on top
    assert 0 < r["draco_geometry_bytes"] < n * 12 + f * 12
    assert r["draco_geometry_bytes"] < r["net_scan_payload_bytes"] < un["bytes"]
