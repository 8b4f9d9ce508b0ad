"""The compact wire form of a template model (``template-jpeg/1``, :mod:`bodycast.template_codec`):
round trip through the scan codec the streamer and viewers use, its size, and the refusals of a
truncated, foreign or malformed payload. Needs the template's targets (skipped without them)."""
import msgpack
import numpy as np
import pytest

from bodycast import scancodec, schema, template_body, template_codec
from bodycast.model import BodyModel
from services.rigger.build import Params, build_model

from rigger_data import capture


@pytest.fixture(scope="module")
def built():
    cap, _, _ = capture(False)
    return build_model(cap, Params(method="template"))[0]


@pytest.fixture(scope="module")
def wire(built):
    return scancodec.encode(BodyModel.from_msg(built.to_msg()))  # what the streamer does with scan.body


def test_round_trip_rebuilds_the_senders_body_under_64_kb(built, wire):
    name, payload = wire
    assert name == template_codec.CODEC
    print(f"\ntemplate wire form: {len(payload)} bytes (texture {len(built.texture_jpeg)})")
    assert len(payload) < 64 * 1024
    got = scancodec.decode(name, payload, built.scan_id)
    assert got.method == "template" and got.scan_id == built.scan_id
    np.testing.assert_array_equal(got.faces, built.faces)
    np.testing.assert_allclose(got.vertices_m, built.vertices_m, atol=1e-5)  # the same surface, not a copy of it
    np.testing.assert_allclose(got.normals, built.normals, atol=1e-4)
    np.testing.assert_array_equal(got.skin_joints, built.skin_joints)
    np.testing.assert_allclose(got.skin_weights, built.skin_weights, atol=1e-6)
    np.testing.assert_allclose(got.uv, built.uv)
    np.testing.assert_allclose(got.joints_m, built.joints_m)
    assert got.texture_jpeg == built.texture_jpeg
    schema.validate("body_model", got.to_msg())


def test_scan_body_message_carries_the_template_fields(built):
    msg = built.to_msg()
    schema.validate("body_model", msg)
    tp = msg["template"]
    assert tp["id"] == template_body.template_id(template_body.load())
    assert tp["displacement_m"].shape == (template_body.N_BODY,) and tp["bone_stretch"].shape == (25,)
    # the rigger rounded the offsets to the wire's steps already: nothing is lost on the way
    np.testing.assert_allclose(template_codec.quantize_displacement(tp["displacement_m"]), tp["displacement_m"])


@pytest.mark.parametrize("cut", [0.1, 0.5, 0.99])
def test_truncated_payload_is_refused(wire, cut):
    name, payload = wire
    with pytest.raises(scancodec.ScanCodecError) as e:
        scancodec.decode(name, payload[:int(len(payload) * cut)])
    assert e.value.reason in ("not_msgpack", "bad_payload")


def _edit(payload: bytes, **changes) -> bytes:
    d = msgpack.unpackb(payload, raw=False)
    d.update(changes)
    return msgpack.packb(d, use_bin_type=True)


def test_foreign_template_and_bad_payloads_are_refused_with_a_reason(wire):
    name, payload = wire
    cases = {"foreign_template": _edit(payload, template="mh-hm08/23/000000000000"),
             "bad_payload": _edit(payload, v=2)}
    for reason, p in cases.items():
        with pytest.raises(scancodec.ScanCodecError) as e:
            scancodec.decode(name, p)
        assert e.value.reason == reason, str(e.value)
    for bad in (dict(w=b"\0" * 8), dict(disp=b"not zlib"), dict(stretch=np.full(25, np.nan, "<f4").tobytes()),
                dict(joints_m=b"\0" * 12)):
        with pytest.raises(scancodec.ScanCodecError) as e:
            scancodec.decode(name, _edit(payload, **bad))
        assert e.value.reason == "bad_payload", (bad, str(e.value))
    with pytest.raises(scancodec.ScanCodecError) as e:
        scancodec.decode(name, b"\x93garbage")
    assert e.value.reason in ("not_msgpack", "bad_payload")


def test_receiver_without_the_template_says_so(wire, tmp_path, monkeypatch):
    name, payload = wire
    template_body._load_cached.cache_clear()
    monkeypatch.setenv("BODYCAST_ASSETS", str(tmp_path))
    try:
        with pytest.raises(scancodec.ScanCodecError) as e:
            scancodec.decode(name, payload)
        assert e.value.reason == "no_template" and "fetch-person.sh" in str(e.value)
    finally:
        template_body._load_cached.cache_clear()


def test_a_bigger_texture_is_reencoded_to_fit_64_kib(built):
    import cv2
    m = BodyModel.from_msg(built.to_msg())
    rng = np.random.default_rng(0)  # noise: a texture JPEG cannot squeeze at quality 95
    m.texture_jpeg = cv2.imencode(".jpg", rng.integers(0, 255, (512, 512, 3), np.uint8),
                                  [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes()
    assert len(m.texture_jpeg) > 100_000
    name, payload = scancodec.encode(m)
    got = scancodec.decode(name, payload)
    assert len(payload) < len(m.texture_jpeg) and got.texture_jpeg != m.texture_jpeg
    assert cv2.imdecode(np.frombuffer(got.texture_jpeg, np.uint8), cv2.IMREAD_COLOR).shape == (512, 512, 3)


def test_other_models_keep_the_draco_codec(built):
    other = BodyModel.from_msg(built.to_msg())
    other.template = None
    other.method = "skin"
    name, _ = scancodec.encode(other)
    assert name == "draco-jpeg/1"
    with pytest.raises(ValueError):
        template_codec.encode(other)
    name, _ = scancodec.encode(BodyModel.from_msg(built.to_msg()), texture_format="webp")
    assert name == "draco-webp/1"  # the compact form sends JPEG only
