"""The WebSocket's messages besides the pose (services/viewer/web/link_messages.py): what a page may
send is parsed exactly or refused with a counter reason; the server's texts are the JSON the page reads."""
import json
import struct
from types import SimpleNamespace

import numpy as np
import pytest

from bodycast.errors import ReasonError
from services.viewer.web import link_messages as lm


def test_each_kind_a_page_sends_is_read_field_by_field():
    assert lm.parse(struct.pack("<BxxxIdd", lm.APPLIED, 7, 1.5, 2.5)) == (lm.APPLIED, 7, 1.5, 2.5)
    assert lm.parse(struct.pack("<BxxxId", lm.SHOWN, 8, 3.0)) == (lm.SHOWN, 8, 3.0)
    assert lm.parse(struct.pack("<BBxxIff", lm.STATS, 1, 120, 29.5, 0.0)) == (lm.STATS, 1, 120, 29.5, 0.0)
    assert lm.parse(struct.pack("<BxxxId", lm.PONG, 9, 4.0)) == (lm.PONG, 9, 4.0)
    assert max(s.size for s in lm.UP.values()) <= lm.MAX_IN


@pytest.mark.parametrize("msg, reason", [
    ("a text frame", "text"), (b"", "empty"), (b"\x09" + bytes(15), "unknown_kind"),
    (b"\x01" + bytes(171), "unknown_kind"),  # a pose goes down, never up
    (b"\x02" + bytes(10), "bad_length"), (struct.pack("<BxxxIdd", 2, 1, 1.0, 0.0) + b"\x00", "bad_length"),
    (struct.pack("<BBxxIff", 4, 0, 1, float("nan"), 0.0), "not_finite"),
    (struct.pack("<BxxxId", 6, 1, float("inf")), "not_finite"),
])
def test_anything_else_is_refused_with_its_reason(msg, reason):
    with pytest.raises(ReasonError) as e:
        lm.parse(msg)
    assert e.value.reason == reason


def test_a_ping_carries_its_id_and_the_servers_time():
    m = lm.ping(2**32 + 5, 123_456_789_012)
    assert len(m) == lm.PING_MSG.size == 16 and lm.PING_MSG.unpack(m) == (lm.PING, 5, 123_456_789_012)


def test_the_scan_text_keys_the_model_by_session_and_scan():
    model = SimpleNamespace(scan_id=3, vertices_m=np.zeros((10, 3)), faces=np.zeros((4, 3), np.int32))
    m = json.loads(lm.scan_text(model, "ab12", {"eye": [0, 1.6, 0]}))
    assert m == {"type": "scan", "scan_id": 3, "key": "ab12-3", "session": "ab12", "url": "model.glb?key=ab12-3",
                 "room_url": "room.json?key=ab12-3", "start": {"eye": [0, 1.6, 0]}, "vertices": 10, "triangles": 4}
    s = json.loads(lm.status_text({"state": "live", "message": "", "hud": ["a"]}))
    assert s == {"type": "status", "state": "live", "message": "", "hud": ["a"]}
