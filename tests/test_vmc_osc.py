"""bodycast.vmc_osc: the bundle a frame becomes (read back with python-osc's own parser, as a VMC
app would) and the reader's refusals: every bad datagram or message counted under its reason,
the rest of the datagram still read, nothing raised."""
from __future__ import annotations

import struct

import numpy as np
from pythonosc.osc_message_builder import OscMessageBuilder
from pythonosc.osc_packet import OscPacket

from bodycast import vmc, vmc_osc


def _pose() -> vmc.VmcPose:
    return vmc.kinect_to_vmc(vmc.DEFAULT_REST.joints_m + [0, -0.1, 2.4])


def _msg(address, *args) -> bytes:
    b = OscMessageBuilder(address)
    for a in args:
        b.add_arg(a)
    return b.build().dgram


class Drops(list):
    def __call__(self, reason, detail):
        self.append(reason)


def test_one_frame_is_one_bundle_root_bones_ok_time():
    d = vmc_osc.bundle(_pose(), 12.5)
    assert len(d) < 2000  # one datagram, well under any path MTU's fragmentation worries
    msgs = [m.message for m in OscPacket(d).messages]
    addrs = [m.address for m in msgs]
    assert addrs == ["/VMC/Ext/Root/Pos"] + ["/VMC/Ext/Bone/Pos"] * len(vmc.BONES) + ["/VMC/Ext/OK", "/VMC/Ext/T"]
    assert [m.params[0] for m in msgs[1:-2]] == list(vmc.BONES)
    root = msgs[0].params
    assert root[0] == "root" and len(root) == 8 and all(isinstance(v, float) for v in root[1:])
    assert msgs[-2].params == [1, 3, 0, 1]
    assert msgs[-1].params[0] == 12.5
    idle = [m.message for m in OscPacket(vmc_osc.status_bundle(1.0)).messages]
    assert [m.address for m in idle] == ["/VMC/Ext/OK", "/VMC/Ext/T"] and idle[0].params[3] == 0


def test_the_reader_takes_bones_from_single_messages_and_ends_a_frame_at_time():
    drops = Drops()
    r = vmc_osc.Reader(drops)
    r.feed(_msg("/VMC/Ext/Bone/Pos", "LeftUpperArm", 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0))
    assert r.pending and not r.frame_ended
    r.feed(_msg("/VMC/Ext/Root/Pos", "root", 1.0, 0.0, 2.0, 0.0, 0.0, 0.0, 1.0))
    r.feed(_msg("/VMC/Ext/T", 3.0))
    assert r.frame_ended and drops == []
    pose = r.take()
    np.testing.assert_allclose(pose.bones["LeftUpperArm"][1], [0, 0, 0, 1])  # normalised
    np.testing.assert_allclose(pose.root_position, [1, 0, 2])
    assert not r.pending and not r.frame_ended


def test_bad_input_is_counted_by_reason_and_the_rest_of_the_bundle_is_read():
    drops = Drops()
    r = vmc_osc.Reader(drops)
    for junk in (b"", b"hello", b"#bundle\x00" + b"\xff" * 11, _msg("/VMC/Ext/Bone/Pos")[:-3],
                 b"/VMC/Ext/Bone/Pos\x00\x00\x00,sfff"):
        r.feed(junk)
    assert drops == ["bad_packet"] * 5
    drops.clear()
    r.feed(_msg("/VMC/Ext/Bone/Pos", "Hips", 0.0, 1.0))  # too few
    r.feed(_msg("/VMC/Ext/Bone/Pos", 7, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0))  # a number for a name
    r.feed(_msg("/VMC/Ext/Bone/Pos", "Hips", "x", 1.0, 0.0, 0.0, 0.0, 0.0, 1.0))
    r.feed(_msg("/VMC/Ext/Bone/Pos", "Hips", float("nan"), 1.0, 0.0, 0.0, 0.0, 0.0, 1.0))
    r.feed(_msg("/VMC/Ext/Root/Pos", "root", float("inf"), 1.0, 0.0, 0.0, 0.0, 0.0, 1.0))
    r.feed(_msg("/VMC/Ext/Bone/Pos", "Hips", 1e9, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0))
    r.feed(_msg("/VMC/Ext/Bone/Pos", "Spine", 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0))
    assert drops == ["bad_arguments"] * 3 + ["not_finite"] * 2 + ["out_of_range", "bad_quaternion"]
    assert not r.pending and r.bones == {}
    drops.clear()
    # fingers, blend shapes, trackers: well-formed VMC that bodycast does not use, not an error
    r.feed(_msg("/VMC/Ext/Bone/Pos", "LeftIndexProximal", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0))
    r.feed(_msg("/VMC/Ext/Blend/Val", "Joy", 1.0))
    assert drops == [] and r.ignored == 2 and not r.pending
    # a good bundle with one bad message inside: the bad one counted, the good ones kept
    good = vmc_osc.bundle(_pose(), 1.0)
    bad = _msg("/VMC/Ext/Bone/Pos", "Head", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    # splice one more element into the bundle: int32 size then the message
    r.feed(good + struct.pack(">i", len(bad)) + bad)
    assert drops == ["bad_quaternion"] and len(r.bones) == len(vmc.BONES) and r.frame_ended


def test_random_bytes_never_raise():
    rng = np.random.default_rng(5)
    drops = Drops()
    r = vmc_osc.Reader(drops)
    good = vmc_osc.bundle(_pose(), 1.0)
    for k in range(3000):
        d = bytearray(good)
        for i in rng.integers(0, len(d), rng.integers(1, 8)):  # flipped bytes in a real bundle
            d[i] = rng.integers(0, 256)
        r.feed(bytes(d[: rng.integers(1, len(d) + 1)]) if k % 3 == 0 else bytes(d))
        r.feed(rng.bytes(int(rng.integers(0, 200))))
    assert r.datagrams == 6000 and len(drops) > 3000
    assert set(drops) <= set(vmc_osc.REASONS)
    for p, q in r.bones.values():
        assert np.isfinite(p).all() and abs(np.linalg.norm(q) - 1) < 1e-9
