"""Bad frames produce no view and a counted reason; the segmenter carries on afterwards."""
import dataclasses

import numpy as np
import pytest

from services.segmenter.pipeline import Params, Segmenter
from segmenter_data import frameset, source


@pytest.fixture(scope="module")
def good():
    return source("quick", True, False).frame(8)


def _bad_variants(f):
    fs = frameset(f)
    b = dict(fs.bodies[0])
    nan = dict(b, position_m=np.where(np.arange(25)[:, None] == 3, np.nan, b["position_m"]).astype(np.float32))
    tiny = np.full_like(fs.body_index, 255)
    tiny[200:205, 250:255] = 0
    other = dict(b, body_number=3)
    return {
        "mask_empty": dataclasses.replace(fs, body_index=np.full_like(fs.body_index, 255)),
        "depth_empty": dataclasses.replace(fs, depth_mm=np.zeros_like(fs.depth_mm)),
        "nan_joints": dataclasses.replace(fs, bodies=[nan]),
        "no_body": dataclasses.replace(fs, bodies=[]),
        "depth_missing": dataclasses.replace(fs, depth_mm=None),
        "body_index_missing": dataclasses.replace(fs, body_index=None),
        "too_few_px": dataclasses.replace(fs, body_index=tiny),
        "no_color": dataclasses.replace(fs, color_bgr=None),
        "size_mismatch": dataclasses.replace(fs, depth_mm=fs.depth_mm[:-2]),
        "mask_empty ": dataclasses.replace(fs, bodies=[other]),  # the body's number has no pixels
    }


def test_each_bad_frame_gives_no_view_and_its_reason(good):
    seen = []
    seg = Segmenter(Params(), source("quick", True, False).calibration, on_reject=lambda r, d: seen.append((r, d)))
    for want, fs in _bad_variants(good).items():
        out = seg.process(fs)
        assert out.scan_view is None and out.capture is None
        assert out.reject == want.strip(), (want, out.reject)
    assert [r for r, _ in seen] == [w.strip() for w in _bad_variants(good)]
    assert seg.rejected["mask_empty"] == 2 and sum(seg.rejected.values()) == len(seen)
    # and a good frame after all that still gives a view
    out = seg.process(frameset(good))
    assert out.reject is None and out.scan_view["view"]["valid_px"] > 5000
    assert seg.summary()["rejected"]["nan_joints"] == 1


def test_no_calibration_yet(good):
    seg = Segmenter(Params())
    out = seg.process(frameset(good))
    assert out.reject == "no_calibration" and seg.rejected["no_calibration"] == 1
    seg.set_calibration(source("quick", True, False).calibration)
    assert seg.process(frameset(good)).scan_view is not None


def test_manual_commands_without_a_view_and_unknown_commands():
    seg = Segmenter(Params(), source("quick", True, False).calibration)
    reply, cap = seg.command("front")
    assert not reply["ok"] and cap is None and "no view" in reply["error"]
    reply, cap = seg.command("sideways")
    assert not reply["ok"] and "unknown command" in reply["error"]
    reply, _ = seg.command("status")
    assert reply["ok"] and reply["capture_id"] == 0
