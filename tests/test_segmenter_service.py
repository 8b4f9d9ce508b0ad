"""The real segmenter service over real sockets: a recorded synthetic session (MCAP, colour as JPEG)
replayed by ``bodycast replay`` into ``bodycast segmenter`` gives a scan.view stream and exactly one
automatic scan.capture; ``bodycast capture front|back|reset`` overrides it; bad frames are counted
drops in the health report, and the service keeps running."""
import json
import signal
import time

import cv2
import numpy as np
import pytest

from bodycast import codec, mcapio
from bodycast.bus import Bus
from bodycast.service import health_check
from helpers_bus import port_offset, run, start, wait_subscribers
from helpers_metrics import scrape, start_tap, stop, val
from segmenter_data import session_frames, source

OFFSET = port_offset()
T0_NS = 1_700_000_000_000_000_000


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = str(tmp_path_factory.mktemp("seg") / "quick.mcap")
    src = source("quick", True, False)
    with mcapio.Writer(path) as w:
        parts = codec.encode(codec.make_header("calibration", 0, T0_NS, "kinect_camera"), src.calibration.to_msg())
        w.write("sensor.calibration", parts, T0_NS, T0_NS)
        for f in session_frames("quick", True):
            st = T0_NS + f.stamp_ns
            log_t = st + 1_000_000
            jpg = cv2.imencode(".jpg", f.color_bgr, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes()
            msgs = {"sensor.depth": ("depth_image", {"width_px": 512, "height_px": 424, "depth_mm": f.depth_mm}),
                    "sensor.body_index": ("body_index_image", {"width_px": 512, "height_px": 424, "body_index": f.body_index}),
                    "sensor.color": ("color_image", {"width_px": 1920, "height_px": 1080, "encoding": "jpeg", "jpeg": jpg}),
                    "sensor.bodies": ("bodies", {"bodies": f.bodies})}
            for topic, (schema, fields) in msgs.items():
                w.write(topic, codec.encode(codec.make_header(schema, f.seq, st, "kinect_camera"), fields), log_t, st)
    return path


@pytest.fixture
def env(monkeypatch):
    monkeypatch.setenv("BODYCAST_PORT_OFFSET", str(OFFSET))


def _collect(bus, until, views, caps, stop=None):
    while time.monotonic() < until:
        for m in bus.poll(50):
            if m.topic == "scan.view":
                views.append(m)
            elif m.topic == "scan.capture":
                caps.append(m)
        if stop is not None and stop():
            return


def test_replay_gives_views_and_one_capture_then_manual_override_and_counted_bad_frames(recording, env):
    seg = start(["segmenter"], OFFSET)
    bus = Bus("test")
    try:
        bus.subscribe("scan.view")
        bus.subscribe("scan.capture")
        end = time.monotonic() + 30
        while health_check("segmenter", 0.5) is None:
            assert seg.poll() is None, seg.stderr.read()[-3000:]
            assert time.monotonic() < end, "segmenter did not come up"
        # one pass at half speed: the capture needs the frames of its stances meshed, and a busy
        # 2-core machine cannot mesh 30 Hz (the segmenter's speed is its bench's, not this test's)
        rep = start(["replay", recording, "--settle", "1.0", "--hold", "1", "--rate", "0.5"], OFFSET)
        views, caps = [], []
        _collect(bus, time.monotonic() + 60, views, caps, stop=lambda: rep.poll() is not None)
        _collect(bus, time.monotonic() + 3, views, caps)
        assert rep.returncode == 0, rep.stderr.read()[-2000:]
        n = len(session_frames("quick", True))
        # how many frames get a view is a speed figure (the segmenter bench's): on a busy 2-core machine
        # the segmenter falls behind and drops the backlog, counted (16 of 60 at load 20 and full speed)
        print(f"{len(views)} scan.view for {n} frames")
        assert len(views) >= 0.1 * n, f"{len(views)} scan.view for {n} frames"
        assert len(caps) == 1, f"{len(caps)} scan.capture"
        cap = caps[0]
        assert cap["mode"] == "auto" and cap["capture_id"] == 1
        phases = source("quick", True, False).phases
        tf = (cap["front"]["stamp_ns"] - T0_NS) / 1e9
        tb = (cap["back"]["stamp_ns"] - T0_NS) / 1e9
        assert phases[0][1] <= tf <= phases[0][2] and phases[2][1] <= tb <= phases[2][2], (tf, tb, phases)
        v = views[-1]["view"]
        assert v["mesh"]["vertices_m"].shape[0] > 5000 and v["mesh"]["texture_jpeg"][:2] == b"\xff\xd8"

        def tex_w_over_box_w(view):
            img = cv2.imdecode(np.frombuffer(view["mesh"]["texture_jpeg"], np.uint8), cv2.IMREAD_COLOR)
            x0, _, x1, _ = view["texture_box_px"]
            return img.shape[1] / (x1 - x0)
        # live views decode the JPEG colour at half size (color_reduce 2); the captured ones are
        # rebuilt from the full-size colour
        assert abs(tex_w_over_box_w(v) - 0.5) < 0.02
        assert abs(tex_w_over_box_w(cap["front"]) - 1.0) < 0.02 and abs(tex_w_over_box_w(cap["back"]) - 1.0) < 0.02
        # the stream is at sensor rate: views keep the sensor's seq and stamps
        assert all(m.header["seq"] == m["view"]["seq"] for m in views)

        # manual override: front replaces the auto front (a new capture with the auto back), back
        # replaces the back, and again; each publishes a new capture
        r = run(["capture", "front"], OFFSET)
        assert r.returncode == 0 and "published capture 2" in r.stdout, (r.stdout, r.stderr)
        r = run(["capture", "back", "--json"], OFFSET)
        assert r.returncode == 0, r.stderr
        rep_json = json.loads(r.stdout)
        assert rep_json["published"] and rep_json["capture_id"] == 3 and rep_json["back_mode"] == "manual"
        r = run(["capture", "back"], OFFSET)
        assert r.returncode == 0 and "published capture 4" in r.stdout, r.stdout
        more = []
        _collect(bus, time.monotonic() + 5, [], more, stop=lambda: len(more) >= 3)
        assert [m["capture_id"] for m in more] == [2, 3, 4] and all(m["mode"] == "manual" for m in more)
        assert more[-1]["back"]["facing"] == "away" and more[-1]["front"]["facing"] == "towards"
        assert abs(tex_w_over_box_w(more[-1]["back"]) - 1.0) < 0.02
        assert run(["capture", "reset"], OFFSET).returncode == 0
        st = json.loads(run(["capture", "status", "--json"], OFFSET).stdout)
        assert st["front"] is None and st["back"] is None and not st["auto_paused"]

        # bad frames over the bus: depth all zero, empty mask, no body -> no view, counted reasons
        pubs = {t: bus.publisher(t) for t in ("sensor.depth", "sensor.body_index", "sensor.color", "sensor.bodies")}
        for p in pubs.values():
            wait_subscribers(bus, p)
        f = session_frames("quick", True)[5]
        jpg = cv2.imencode(".jpg", f.color_bgr)[1].tobytes()
        bad = [("depth_empty", np.zeros_like(f.depth_mm), f.body_index, f.bodies),
               ("mask_empty", f.depth_mm, np.full_like(f.body_index, 255), f.bodies),
               ("no_body", f.depth_mm, f.body_index, [])]
        got = []
        for k, (reason, d, bi, bodies) in enumerate(bad):
            seq, stamp = 5000 + k, time.time_ns()
            pubs["sensor.depth"].publish({"width_px": 512, "height_px": 424, "depth_mm": d}, seq, stamp)
            pubs["sensor.body_index"].publish({"width_px": 512, "height_px": 424, "body_index": bi}, seq, stamp)
            pubs["sensor.color"].publish({"width_px": 1920, "height_px": 1080, "encoding": "jpeg", "jpeg": jpg}, seq, stamp)
            pubs["sensor.bodies"].publish({"bodies": bodies}, seq, stamp)
            _collect(bus, time.monotonic() + 0.5, got, [])
        assert not [m for m in got if m["view"]["seq"] >= 5000]
        end = time.monotonic() + 10
        while True:
            h = health_check("segmenter", 2.0)
            drops = h["drops"].get("scan.view", {})
            if all(drops.get(r, 0) >= 1 for r, *_ in bad) or time.monotonic() > end:
                break
            time.sleep(0.2)
        assert all(drops.get(r, 0) >= 1 for r, *_ in bad), drops
        assert h["segmenter"]["rejected"].get("no_body", 0) >= 1
        assert seg.poll() is None, "the segmenter must survive bad frames"
    finally:
        bus.close()
        if seg.poll() is None:
            seg.send_signal(signal.SIGTERM)
        try:
            rc = seg.wait(10)
        except Exception:
            seg.kill()
            rc = None
    assert rc == 0, seg.stderr.read()[-3000:]


def _health_until(pred, timeout_s: float = 20.0) -> dict:
    end = time.monotonic() + timeout_s
    while True:
        h = health_check("segmenter", 1.0)
        if h is not None and pred(h):
            return h
        assert time.monotonic() < end, h
        time.sleep(0.2)


def test_idle_after_the_capture_while_a_tap_watches_until_a_consumer_or_capture_reset(recording, env):
    """After the automatic capture nobody needs a view: the segmenter stops meshing (its view
    counter stops rising). A tap attached (``bodycast tap --prometheus``, every topic) only watches:
    the segmenter stays idle (health counts the watcher) and the tap still counts the topics that
    flow. A manual capture, a real scan.view consumer or `capture reset` bring meshing back."""
    seg = start(["segmenter"], OFFSET)
    bus = Bus("test")
    rep = tap = None
    try:
        bus.subscribe("scan.capture")  # the rigger's input only: nothing subscribes scan.view
        h = _health_until(lambda h: True, 30)
        assert h["state"] == "meshing" and h["state_why"].startswith("auto capture searching"), h
        rep = start(["replay", recording, "--loop", "--settle", "1.0"], OFFSET)
        caps = []
        _collect(bus, time.monotonic() + 60, [], caps, stop=lambda: caps)
        assert caps and caps[0]["mode"] == "auto"
        h = _health_until(lambda h: h["state"] == "idle")
        assert h["state_why"] == "captured; no scan.view consumer" and h["view_consumers"] == 0, h

        # a tap on every topic: a watcher, not a consumer
        tap, port = start_tap([], OFFSET)
        h = _health_until(lambda h: h["view_watchers"] >= 1)
        assert h["state"] == "idle" and h["view_consumers"] == 0, h
        views, idle = h["segmenter"]["views"], h["frames_idle"]
        depth0 = val(scrape(port), "bodycast_topic_messages_total", topic="sensor.depth")
        time.sleep(1.5)  # frames keep arriving (the replay loops)
        h = health_check("segmenter", 2.0)
        assert h["state"] == "idle" and h["segmenter"]["views"] == views and h["frames_idle"] > idle, h
        m = scrape(port)
        assert val(m, "bodycast_topic_messages_total", topic="sensor.depth") > depth0  # it counts what flows
        assert val(m, "bodycast_topic_messages_total", topic="scan.view") == 0  # and nothing is built for it

        # a manual front while idle waits for a fresh view, then publishes (with the auto back)
        r = run(["capture", "front", "--json"], OFFSET)
        assert r.returncode == 0, r.stderr
        reply = json.loads(r.stdout)
        assert reply["published"] and reply["capture_id"] == 2 and reply["front_mode"] == "manual"
        h = _health_until(lambda h: h["state"] == "idle")
        assert h["segmenter"]["views"] > views
        views = h["segmenter"]["views"]

        # a real consumer (the viewer's compare mode subscribes scan.view) brings meshing back, for
        # as long as it listens; the tap counts those views too
        viewer = Bus("viewer")
        got = []
        try:
            viewer.subscribe("scan.view", latest_only=True)
            _collect(viewer, time.monotonic() + 10, got, [], stop=lambda: got)
            h = health_check("segmenter", 2.0)
        finally:
            viewer.close()
        assert got and h["state"] == "meshing" and h["state_why"] == "scan.view consumer subscribed", h
        assert h["view_consumers"] == 1 and h["view_watchers"] >= 1 and h["segmenter"]["views"] > views, h
        h = _health_until(lambda h: h["state"] == "idle")
        assert h["view_watchers"] >= 1, h  # the tap is still there: idle all the same
        views = h["segmenter"]["views"]
        end = time.monotonic() + 20
        while not val(m := scrape(port), "bodycast_topic_messages_total", topic="scan.view"):
            assert time.monotonic() < end, m
            time.sleep(0.2)
        err, tap = stop(tap), None
        assert "scan.view only watched" in err

        # reset re-arms the automatic capture: meshing again
        assert run(["capture", "reset"], OFFSET).returncode == 0
        h = _health_until(lambda h: h["segmenter"]["views"] > views)
        assert h["state"] == "meshing" and h["state_why"].startswith("auto capture searching"), h
    finally:
        bus.close()
        for p in (tap, rep, seg):
            if p is not None and p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in (tap, rep, seg):
            if p is not None:
                try:
                    p.wait(10)
                except Exception:
                    p.kill()
    assert seg.returncode == 0, seg.stderr.read()[-3000:]
