"""``bodycast viewer --output``'s loop (``loops.video``) on a machine too slow for real time: real
skeleton frames over a real bus at 30 Hz, the real offscreen renderer made slow (each render
sleeps 0.1 s first: about 4x slower than a 30 fps video), and the video written must still show a
new pose in every frame (the old loop repeated a frame whenever it fell behind real time, so
about three in four frames here were copies) and say how much slower than real time it ran."""
import logging
import os
import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest

from bodycast.bus import Bus
from bodycast.demo_person import body_model as makehuman_model

from helpers_bus import port_offset, wait_subscribers
from helpers_data import kinectron_bodies

SLOW_S = 0.1  # added to every render
FPS = 30.0


@pytest.fixture(scope="module")
def stream():
    m = makehuman_model()
    return m, kinectron_bodies(m)


def _publish(tx, pbody, pbodies, model, bodies, stop):
    """The model (latched) and 30 Hz skeleton frames, stamped when sent, until ``stop``."""
    pbody.publish(model.to_msg(), 0)
    t0, k = time.monotonic(), 0
    while not stop.is_set():
        stamp = time.time_ns()
        pbodies.publish({"bodies": [bodies[(k + 60) % len(bodies)]]}, k, stamp)  # (60: the person moves there)
        k += 1
        while (left := t0 + k / FPS - time.monotonic()) > 0 and not stop.is_set():
            tx.poll(left * 1000)


def _repeats(imgs, min_pixels=50, level=8) -> int:
    """Consecutive frames of which fewer than ``min_pixels`` differ by more than ``level``."""
    return sum(int((np.abs(a - b).max(2) > level).sum() < min_pixels) for a, b in zip(imgs, imgs[1:]))


def test_a_slow_renderer_still_writes_a_new_pose_every_frame(stream, tmp_path, caplog):
    import av

    from services.viewer import loops
    from services.viewer.app import Viewer
    from services.viewer.camera_path import CameraPath
    from services.viewer.jitter import JitterBuffer
    from services.viewer.render import Renderer

    model, bodies = stream
    old = os.environ.get("BODYCAST_PORT_OFFSET")
    os.environ["BODYCAST_PORT_OFFSET"] = str(port_offset())
    tx, rx = Bus("test-sender"), Bus("viewer")
    stop = threading.Event()
    th = None
    r = Renderer((480, 270), hud=False)
    try:
        pbody, pbodies = tx.publisher("scan.body"), tx.publisher("sensor.bodies")
        rx.subscribe("scan.body")
        rx.subscribe("sensor.bodies")
        wait_subscribers(tx, pbody)
        wait_subscribers(tx, pbodies)
        th = threading.Thread(target=_publish, args=(tx, pbody, pbodies, model, bodies, stop), daemon=True)
        th.start()
        render = r.render
        r.render = lambda: (time.sleep(SLOW_S), render())[1]  # a machine this much slower
        # front: a still camera, so a frame that repeats its pose repeats its pixels
        viewer = Viewer(r, camera=CameraPath("front"), hud=False, jitter=JitterBuffer(50.0, max_frames=None))
        out = tmp_path / "slow.mp4"
        cfg = SimpleNamespace(duration=1.5, video_fps=FPS, output=str(out), wait_s=30.0)
        rt = SimpleNamespace(bus=rx, running=True, log=logging.getLogger("bodycast.viewer.test"))
        t = time.monotonic()
        with caplog.at_level(logging.INFO, logger="bodycast.viewer.test"):
            assert loops.video(rt, viewer, cfg, r.size) == 0
        spent = time.monotonic() - t
    finally:
        stop.set()
        if th is not None:
            th.join(5)  # the publisher polls tx: close it only once the thread is out
        r.close()
        tx.close()
        rx.close()
        if old is None:
            os.environ.pop("BODYCAST_PORT_OFFSET", None)
        else:
            os.environ["BODYCAST_PORT_OFFSET"] = old
    with av.open(str(out)) as c:
        imgs = [f.to_ndarray(format="rgb24").astype(np.int16) for f in c.decode(video=0)]
    assert len(imgs) == 45 and spent > 45 * SLOW_S  # every frame written, slower than real time
    # the person moves in every frame: a repeat only where the stream's and the video's ticks
    # fall together (at most a few), where the old loop wrote ~3 copies of each render
    assert _repeats(imgs) <= 4, _repeats(imgs)
    said = " ".join(rec.getMessage() for rec in caplog.records)
    assert "45 frames" in said and "slower than real time" in said and "after the model" in said
