"""`bodycast viewer` as a process: headless MP4 (local input) and screenshot (net input) from
real topics on loopback; the README's settings table."""
import threading
import time

import numpy as np
import pytest

from bodycast import scancodec, skelcodec
from bodycast.bus import Bus
from bodycast.config import markdown_table
from bodycast.demo_person import body_model as makehuman_model
from services.viewer.main import SETTINGS
from services.viewer.video import read_video

from helpers_bus import ROOT, port_offset, start
from helpers_data import kinectron_bodies

OFFSET = port_offset()


@pytest.fixture(scope="module")
def stream():
    m = makehuman_model()
    return m, kinectron_bodies(m)


def _publish(offset, model, bodies, net: bool, stop: threading.Event):
    """Publish the model (latched) and 30 Hz skeleton frames until stop is set (own thread, own bus)."""
    import os
    os.environ["BODYCAST_PORT_OFFSET"] = str(offset)
    bus = Bus("test-sender")
    try:
        if net:
            ps, pk = bus.publisher("net.scan"), bus.publisher("net.skeleton")
            name, payload = scancodec.encode(model)
            ps.publish({"scan_id": model.scan_id, "codec": name, "payload": payload, "raw_bytes": 0}, 0)
            enc = skelcodec.Encoder()
        else:
            ps, pk = bus.publisher("scan.body"), bus.publisher("sensor.bodies")
            ps.publish(model.to_msg(), 0)
        t0, k = time.monotonic(), 0
        while not stop.is_set():
            stamp = time.time_ns()
            b = bodies[k % len(bodies)]
            if net:
                pk.publish({"payload": enc.encode(b, stamp)}, k, stamp)
            else:
                pk.publish({"bodies": [b]}, k, stamp)
            k += 1
            end = t0 + k / 30
            while (left := end - time.monotonic()) > 0:
                bus.poll(left * 1000)
    finally:
        bus.close()


def _run_viewer(args, offset, model, bodies, net, timeout=90):
    stop = threading.Event()
    th = threading.Thread(target=_publish, args=(offset, model, bodies, net, stop), daemon=True)
    th.start()
    try:
        p = start(["viewer", *args], offset)
        out, err = p.communicate(timeout=timeout)
        return p.returncode, err
    finally:
        stop.set()
        th.join(5)


def test_headless_mp4_of_the_moving_person(tmp_path, stream):
    model, bodies = stream
    out = tmp_path / "demo.mp4"
    rc, err = _run_viewer(["--direct", "--output", str(out), "--duration", "2", "--video-fps", "15",
                           "--size", "480x270", "--wait-s", "30"], OFFSET, model, bodies, net=False)
    assert rc == 0, err[-2000:]
    n, mid, fps = read_video(out)
    assert n == 30 and fps == pytest.approx(15)
    assert mid.shape == (270, 480, 3) and mid.std() > 10
    import av
    with av.open(str(out)) as c:
        imgs = [f.to_ndarray(format="rgb24").astype(int) for f in c.decode(video=0)]
    # the person moves: the first and last frames differ in the middle of the view
    assert np.abs(imgs[0][40:230, 140:340] - imgs[-1][40:230, 140:340]).max(2).__gt__(40).sum() > 200

    # the default camera for a video orbits once around the person (camera_path.for_video): front
    # (the bluish far wall behind them), behind them half way (the beige wall at the sensor's
    # side), front again at the end
    def blue_minus_red(img):
        top = img[:int(0.15 * len(img))].reshape(-1, 3).mean(0)
        return top[2] - top[0]
    assert blue_minus_red(imgs[0]) > 3 and blue_minus_red(imgs[-1]) > 3
    assert blue_minus_red(imgs[len(imgs) * 45 // 100]) < -3


def test_screenshot_over_the_network_topics(tmp_path, stream):
    import cv2
    model, bodies = stream
    shot = tmp_path / "shot.png"
    rc, err = _run_viewer(["--screenshot", str(shot), "--size", "320x240", "--wait-s", "30", "--no-hud"],
                          OFFSET + 300, model, bodies, net=True)
    assert rc == 0, err[-2000:]
    img = cv2.imread(str(shot))
    assert img.shape == (240, 320, 3)
    # the textured person in the middle of the room view (not floor / wall colours)
    centre = img[40:200, 130:190].astype(int)
    assert np.abs(np.diff(centre, axis=1)).max(2).mean() > 3
    assert "waiting" not in err


def test_readme_has_the_settings_table():
    assert markdown_table(SETTINGS) in (ROOT / "services" / "viewer" / "README.md").read_text()
