"""The ``/ws`` WebSocket (services/viewer/web/pose_socket.py) with real sockets: bad input dropped
and counted, the model and status sent to every page (a late one too), latest-wins flow control,
and every pose published either sent or superseded."""
import asyncio
import json
import struct
import time
from types import SimpleNamespace

import numpy as np

from services.viewer.web import link_messages as lm
from services.viewer.web import pose_message
from services.viewer.web.connection import ACK_TIMEOUT_S, WINDOW

from helpers_web import get, serving, until, ws_session

def _pose(k: int) -> bytes:
    """Pose message number ``k`` (every joint in its bind rotation: what it says does not matter here)."""
    q = np.tile(np.array([0, 0, 0, 32767], "<i2"), len(pose_message.MOVING))
    return pose_message.HEADER.pack(pose_message.POSE, 0, 1, k, k, 0.0, 0.0, 0.0) + q.tobytes()


def test_bad_websocket_input_is_dropped_and_counted():
    with serving() as s:
        ws = f"ws://127.0.0.1:{s.port}/ws"
        junk = ["a text frame", b"", b"\x09" + bytes(15), b"\x02" + bytes(10),  # unknown kind, short APPLIED
                struct.pack("<BxxxIdd", 2, 99, 1.0, 2.0),  # an APPLIED for a pose never sent
                struct.pack("<BxxxId", 3, 98, 1.0),  # a SHOWN for a pose never published
                struct.pack("<BxxxId", 6, 12345, 1.0),  # a PONG for a ping never sent
                struct.pack("<BBxxIff", 4, 0, 1, float("nan"), 0.0)]
        ws_session(ws, junk)
        ws_session(ws, [bytes(200)])  # over the 64-byte limit: the connection is closed (1009)
        assert until(lambda: "too_large" in s.stats()["bad_messages"])  # (counted as the connection ends)
        assert s.stats()["bad_messages"] == {"text": 1, "empty": 1, "unknown_kind": 1, "bad_length": 1,
                                             "unknown_pose": 2, "unknown_ping": 1, "not_finite": 1, "too_large": 1}
        # ...and the server goes on serving
        assert get(f"http://127.0.0.1:{s.port}/config.json")[0] == 200
        assert any(isinstance(m, bytes) and m[0] == lm.PING for m in ws_session(ws))


def test_every_page_gets_the_latest_status_and_scan_a_late_one_too():
    with serving() as s:
        ws = f"ws://127.0.0.1:{s.port}/ws"
        s.send_status({"state": "waiting", "message": "one", "hud": []})
        s.send_status({"state": "live", "message": "two", "hud": ["render 30 fps"]})
        want = [{"type": "status", "state": "live", "message": "two", "hud": ["render 30 fps"]}]
        # (a page that connects before the loop took the second status in gets the first)
        assert until(lambda: [json.loads(m) for m in ws_session(ws) if isinstance(m, str)] == want)
        model = SimpleNamespace(scan_id=4, vertices_m=np.zeros((3, 3)), faces=np.array([[0, 1, 2]]))
        s.loop.call_soon_threadsafe(s.socket.send_text, "scan", lm.scan_text(model, s.session, {}))  # (its thread)
        texts = [json.loads(m) for m in ws_session(ws) if isinstance(m, str)]
        assert [t["type"] for t in texts] == ["scan", "status"] and texts[0]["key"] == f"{s.session}-4"


async def _page(port: int, publish, acknowledge: bool, until_number: int, timeout_s: float) -> list:
    """A page on the socket: ``publish(send)`` runs beside it; returns the pose numbers it got, in
    order, until ``until_number`` came (or ``timeout_s``: slack for a busy machine)."""
    from websockets.asyncio.client import connect
    got = []
    async with connect(f"ws://127.0.0.1:{port}/ws", compression=None) as ws:
        await ws.recv()  # (a ping: this connection is in the server's list)
        task = asyncio.create_task(publish())
        end = time.monotonic() + timeout_s
        while time.monotonic() < end and (not got or got[-1] != until_number):
            try:
                m = await asyncio.wait_for(ws.recv(), 0.2)
            except asyncio.TimeoutError:
                continue
            if isinstance(m, bytes) and m[0] == pose_message.POSE:
                got.append(pose_message.decode(m)["number"])
                if acknowledge:
                    await ws.send(lm.UP[lm.APPLIED].pack(lm.APPLIED, got[-1], 1.0, 1.0))
        await task
    return got


def test_a_page_that_falls_behind_gets_the_newest_pose():
    """100 poses at once to a page that acknowledges nothing: WINDOW of them, then (the window
    timed out) the newest, never the backlog between."""
    with serving() as s:
        async def burst():
            for k in range(1, 101):
                s.publish_pose(_pose(k), k, time.monotonic_ns())

        got = asyncio.run(_page(s.port, burst, False, 100, ACK_TIMEOUT_S + 10))
        # in order, no repeats, the newest last, and no more than the window and the newest
        # (which of the first ones went out depends on how fast the writer ran as they came)
        assert got == sorted(set(got)) and got[-1] == 100 and len(got) <= WINDOW + 1, got
        assert until(lambda: s.stats()["poses_sent"] == len(got))
        assert s.stats()["superseded"] == 100 - len(got)


def test_a_silent_page_gets_a_window_of_poses_a_timeout_not_the_stream():
    """A stream at 100 Hz for 2.5 timeouts to a page that acknowledges nothing: at most WINDOW
    poses per timeout started (the window restarts when it times out), and the newest at the end."""
    with serving() as s:
        n = int(250 * ACK_TIMEOUT_S)

        async def stream():
            for k in range(1, n + 1):
                s.publish_pose(_pose(k), k, time.monotonic_ns())
                await asyncio.sleep(0.01)
        t0 = time.monotonic()
        got = asyncio.run(_page(s.port, stream, False, n, n * 0.01 + ACK_TIMEOUT_S + 10))
        timeouts = (time.monotonic() - t0) / ACK_TIMEOUT_S
        assert got == sorted(set(got)) and got[-1] == n, got
        assert len(got) <= WINDOW * (int(timeouts) + 1), (len(got), timeouts)


def test_a_page_that_acknowledges_gets_the_stream_and_every_pose_is_sent_or_superseded():
    with serving() as s:
        async def stream():
            for k in range(1, 61):
                s.publish_pose(_pose(k), k, time.monotonic_ns())
                await asyncio.sleep(0.01)

        got = asyncio.run(_page(s.port, stream, True, 60, 30))
        assert got == sorted(set(got)) and got[-1] == 60
        assert until(lambda: s.stats()["pages"] == [])
        st = s.stats()
        assert st["poses_published"] == 60 == st["poses_sent"] + st["superseded"] and st["poses_sent"] == len(got)
        assert st["bytes_per_pose"] == pose_message.POSE_BYTES and st["connections"] == 1
        assert st["bad_messages"] == {}
        # the page acknowledged each pose, but its times meant nothing on this clock before a PONG
        assert st["latency_ms"]["applied"]["n"] == 0 and st["latency_ms"]["send"]["n"] == len(got)
