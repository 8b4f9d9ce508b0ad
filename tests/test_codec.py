"""bodycast.codec: every schema round-trips with realistic arrays; bad input raises Invalid with a reason."""
from __future__ import annotations

import msgpack
import numpy as np
import pytest

import helpers_bus as h
from bodycast import codec, registry
from bodycast import schema as schemas
from bodycast.schema import Invalid

MESSAGE_SCHEMAS = sorted(n for n, s in schemas.load_all().items() if not s.embedded and n != "header")


def assert_same(a, b, path="msg"):
    if isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray), path
        assert b.dtype == a.dtype and b.shape == a.shape, path
        np.testing.assert_array_equal(a, b, err_msg=path)
    elif isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            assert_same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{path}[{i}]")
    else:
        assert a == b, path


def test_every_registry_schema_is_covered():
    assert set(MESSAGE_SCHEMAS) == {t.schema for t in registry.load().topics.values()}


@pytest.mark.parametrize("name", MESSAGE_SCHEMAS)
def test_round_trip(name):
    fields = h.sample(name)
    hdr = codec.make_header(name, 42, 1_700_000_000_000_000_000, "kinect_camera")
    parts = codec.encode(hdr, fields)
    wire = [memoryview(p).tobytes() for p in parts]  # what crosses the socket
    m = codec.decode(wire, topic="t")
    assert m.header == hdr
    assert_same(fields, m.fields)
    assert m.nbytes == sum(len(w) for w in wire)
    # re-encoding the decoded message gives the same bytes (record/replay rely on stable frames)
    assert [memoryview(p).tobytes() for p in codec.encode(m.header, m.fields)] == wire


def test_inline_and_out_of_band_arrays():
    small = np.arange(12, dtype=np.float64)  # 96 B: inside the body
    big = np.arange(512 * 424, dtype=np.uint16).reshape(424, 512)  # 434 kB: its own frame, no copy
    hdr = codec.make_header("depth_image", 1, 5)
    parts = codec.encode(hdr, {"width_px": 512, "height_px": 424, "depth_mm": big})
    assert len(parts) == 2 and parts[1] is big  # the array itself is the frame (zero-copy send)
    assert len(parts[0]) < 200
    calib = h.sample("calibration")
    calib["depth"]["distortion"] = small
    parts = codec.encode(codec.make_header("calibration", 1, 5), calib)
    assert len(parts) == 1  # all arrays inline
    m = codec.decode(parts)
    np.testing.assert_array_equal(m.fields["depth"]["distortion"], small)
    # non-contiguous and big-endian arrays are sent contiguous little-endian
    d = np.ascontiguousarray(big[:, ::-1]).astype(">u2")
    parts = codec.encode(hdr, {"width_px": 512, "height_px": 424, "depth_mm": d})
    m = codec.decode([memoryview(p).tobytes() for p in parts])
    assert m.fields["depth_mm"].dtype == np.uint16
    np.testing.assert_array_equal(m.fields["depth_mm"], big[:, ::-1])
    # decoded arrays are read-only views of the received (immutable) frames
    assert not m.fields["depth_mm"].flags.writeable


def _mutated_body(name, mutate):
    fields = h.sample(name)
    mutate(fields)
    return codec.encode(codec.make_header(name, 1, 5), fields, validate=False)


@pytest.mark.parametrize("mutate,reason", [
    (lambda f: f.update(depth_mm=f["depth_mm"].astype(np.int32)), "bad_array"),  # wrong dtype
    (lambda f: f.update(depth_mm=f["depth_mm"][:, :100].copy()), "bad_array"),  # shape vs width_px
    (lambda f: f.update(depth_mm=f["depth_mm"].reshape(-1)), "bad_array"),  # wrong ndim
    (lambda f: f.pop("depth_mm"), "missing_field"),
    (lambda f: f.update(width_px="512"), "bad_field"),
    (lambda f: f.update(width_px=0), "out_of_range"),
])
def test_decode_rejects_bad_depth(mutate, reason):
    with pytest.raises(Invalid) as e:
        codec.decode(_mutated_body("depth_image", mutate))
    assert e.value.reason == reason


def test_decode_rejects_nan_where_finite():
    def nan(f):
        f["bodies"][0]["position_m"] = f["bodies"][0]["position_m"].copy()
        f["bodies"][0]["position_m"][3, 1] = np.nan
    with pytest.raises(Invalid) as e:
        codec.decode(_mutated_body("bodies", nan))
    assert e.value.reason == "non_finite"
    with pytest.raises(Invalid) as e:
        codec.decode(_mutated_body("calibration", lambda f: f["depth"].update(fx_px=float("inf"))))
    assert e.value.reason == "non_finite"
    # encode refuses to send it in the first place
    bad = h.sample("bodies")
    bad["bodies"][1]["orientation_xyzw"] = np.full((25, 4), np.inf, np.float32)
    with pytest.raises(Invalid):
        codec.encode(codec.make_header("bodies", 1, 5), bad)


def _raw(header: list, fields: dict) -> list:
    return [msgpack.packb({"header": header, **fields}, use_bin_type=True)]


def test_decode_rejects_unknown_schema_wrong_version_and_garbage():
    with pytest.raises(Invalid) as e:
        codec.decode(_raw(["no_such_schema", 1, 0, 0, 0, ""], {}))
    assert e.value.reason == "unknown_schema"
    with pytest.raises(Invalid) as e:
        codec.decode(_raw(["body", 1, 0, 0, 0, ""], {}))  # embedded, not a message
    assert e.value.reason == "unknown_schema"
    with pytest.raises(Invalid) as e:
        codec.decode(_raw(["net_skeleton", 99, 0, 0, 0, ""], {"payload": b"x"}))
    assert e.value.reason == "bad_version"
    for junk, reason in [(b"\xc1\xc1", "not_msgpack"), (b"\x93\x01\x02", "not_msgpack"),
                         (msgpack.packb([1, 2, 3]), "bad_header"), (msgpack.packb({"header": 5}), "bad_header"),
                         (msgpack.packb({1: 2}), "not_msgpack")]:
        with pytest.raises(Invalid) as e:
            codec.decode([junk])
        assert e.value.reason == reason, junk
    with pytest.raises(Invalid) as e:
        codec.decode([])
    assert e.value.reason == "bad_frames"


def test_decode_rejects_bad_array_references():
    parts = codec.encode(codec.make_header("depth_image", 1, 5), h.sample("depth_image"))
    with pytest.raises(Invalid) as e:
        codec.decode(parts[:1])  # buffer frame missing
    assert e.value.reason == "bad_array"
    with pytest.raises(Invalid) as e:
        codec.decode([parts[0], parts[1], b"extra"])  # an unreferenced frame
    assert e.value.reason == "bad_frames"
    with pytest.raises(Invalid) as e:
        codec.decode([parts[0], memoryview(parts[1]).cast("B")[:-2]])  # short buffer
    assert e.value.reason == "bad_array"
    ext = msgpack.ExtType(codec.EXT_INLINE, msgpack.packb(["<c16", [2], b"x" * 32]))
    with pytest.raises(Invalid) as e:
        codec.decode(_raw(["depth_image", 1, 0, 0, 0, ""], {"width_px": 1, "height_px": 1, "depth_mm": ext}))
    assert e.value.reason == "bad_array"


def test_restamp_moves_only_the_stamp_and_keeps_arrays():
    import numpy as np
    from bodycast import codec
    depth = np.arange(424 * 512, dtype=np.uint16).reshape(424, 512)
    h = codec.make_header("depth_image", 7, 1_000, "kinect_depth")
    parts = codec.encode(h, {"width_px": 512, "height_px": 424, "depth_mm": depth})
    body = codec.restamp(parts[0], 5_000, pub_mono_ns=42)
    m = codec.decode([body, *parts[1:]])
    assert m.header["stamp_ns"] == 6_000 and m.header["pub_mono_ns"] == 42
    assert m.header["seq"] == 7 and m.header["frame_id"] == "kinect_depth"
    assert np.array_equal(m["depth_mm"], depth)
    again = codec.restamp(codec.restamp(parts[0], 5_000, 42), -5_000, h["pub_mono_ns"])
    assert again == bytes(parts[0])  # byte-exact round trip
