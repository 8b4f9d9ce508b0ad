"""The viewer's web page (``bodycast viewer --web PORT``): the pose message, the server's security
and flow control with real sockets, then the page itself in a real headless browser (Debian's
chromium driven by playwright, software WebGL): it loads without console errors, receives the
model, draws the person where the desktop viewer draws them (silhouette IoU against the desktop
renderer's offscreen image of the same pose from the same camera) and the desktop viewer's room,
follows pose updates, binds the desktop viewer's keys, serves two browsers, swaps a new scan in
without a reload, survives a viewer restart, and enters VR through a ``navigator.xr`` stand-in.

The stand-in (:data:`XR_STAND_IN`) is injected by this test; it is not a headset: it plays a
WebXR device's side (a session, a local-floor space, two eyes' views of a head pose the test
moves, two controllers with thumbsticks, a select event) so the page's XR path runs for real in
three.js r111's WebXR manager. What a real headset does is in services/viewer/README.md.
The browser tests skip, naming what is missing, without chromium or playwright."""
import json
import math
import socket
import ssl
import struct
import time
import urllib.error
import urllib.request
from types import SimpleNamespace

import numpy as np
import pytest

from benchmarks.web import Sender, arm_pose, browser_missing, get_json, launch, start_viewer, wait_http, wait_page
from bodycast import bone_frames, demo_person
from bodycast.rotations import quat_to_mat
from bodycast.skeleton import PARENTS
from services.viewer.room import Navigator, Room
from services.viewer.web import poses
from services.viewer.web.server import THREE, WebServer

from helpers_bus import port_offset

OFFSET = port_offset()
WEB_PORT = 5890 + OFFSET
SIZE = (480, 270)


@pytest.fixture(scope="module")
def model():
    return demo_person.body_model()


# ---------------------------------------------------------------------------- the pose message
def _world(local_xyzw: np.ndarray) -> np.ndarray:
    """(25, 3, 3) world rotations from node-local ones (parents first: PARENTS[j] < j or root)."""
    from bodycast.skeleton import TOPO_ORDER
    L = quat_to_mat(local_xyzw)
    R = np.zeros_like(L)
    for j in TOPO_ORDER:
        R[j] = L[j] if PARENTS[j] < 0 else R[PARENTS[j]] @ L[j]
    return R


def test_a_pose_message_is_172_bytes_and_carries_the_bone_rotations(model):
    P = arm_pose(model, 0.4, 1.1)
    frame = {"position_m": P, "stamp_ns": 123456789}
    data = poses.encode(frame, model.bind_rotation_xyzw, 7, model.scan_id)
    assert len(data) == poses.POSE_BYTES == 172 <= 200
    d = poses.decode(data)
    assert (d["number"], d["stamp_ns"], d["scan_id"]) == (7, 123456789, model.scan_id)
    assert np.allclose(d["root_m"], P[0], atol=1e-6)
    # composed down the hierarchy, the local rotations give bodycast.bone_frames's bone frames (the
    # desktop viewer's skinning) to int16 precision
    want = bone_frames.bone_matrices(P, rest=model.bind_rotation_xyzw)
    got = _world(d["local_xyzw"])
    ang = np.degrees(np.arccos(np.clip((np.einsum("jab,jab->j", got, want) - 1) / 2, -1, 1)))
    assert ang.max() < 0.02
    with pytest.raises(ValueError):
        poses.decode(data[:-1])


def test_the_gltf_skin_posed_by_the_message_matches_the_desktop_skinning(model):
    """What three.js does with a pose message (node rotations + root position, bone lengths kept,
    LBS with the glTF's inverse bind matrices), in numpy, against the desktop viewer's LBS of the
    same frame: the same surface (the arms swing rigidly, so the bone lengths agree)."""
    from bodycast.gltf import read_glb, write_glb
    from services.viewer.animate import Skinner
    g = read_glb(write_glb(model))
    P = arm_pose(model, 0.3, 1.2)
    d = poses.decode(poses.encode({"position_m": P}, model.bind_rotation_xyzw, 1, 1))
    # nodes: bind local translations, the message's rotations, the root at the message's position
    bind_local = np.array([g["joint_world"][j][:3, 3] if PARENTS[j] < 0 else
                           (np.linalg.inv(g["joint_world"][PARENTS[j]]) @ g["joint_world"][j])[:3, 3]
                           for j in range(25)])
    from bodycast.skeleton import TOPO_ORDER
    W = np.zeros((25, 4, 4))
    L = quat_to_mat(d["local_xyzw"])
    for j in TOPO_ORDER:
        M = np.eye(4)
        M[:3, :3] = L[j]
        M[:3, 3] = d["root_m"] if PARENTS[j] < 0 else bind_local[j]
        W[j] = M if PARENTS[j] < 0 else W[PARENTS[j]] @ M
    S = W @ g["inverse_bind"]
    v = np.asarray(g["vertices"], np.float64)
    vh = np.c_[v, np.ones(len(v))]
    page = np.einsum("nk,nkab,nb->na", g["weights"], S[g["joints"].astype(int)], vh)[:, :3]
    desktop, _ = Skinner(model, "lbs").pose(P)
    err = np.linalg.norm(page - desktop, axis=1)
    assert err.max() < 0.004 and np.median(err) < 0.001  # metres


# ---------------------------------------------------------------------------- the server, real sockets
def _get(url, headers=None, context=None):
    req = urllib.request.Request(url, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=10, context=context) as r:
            return r.status, dict(r.headers), r.read()
    except urllib.error.HTTPError as e:
        return e.code, dict(e.headers), e.read()


async def _ws_session(url, sends, headers=None, wait_s=0.3):
    from websockets.asyncio.client import connect
    got = []
    async with connect(url, compression=None, additional_headers=headers) as ws:
        for m in sends:
            await ws.send(m)
        end = time.monotonic() + wait_s
        while time.monotonic() < end:
            try:
                import asyncio
                got.append(await asyncio.wait_for(ws.recv(), max(0.01, end - time.monotonic())))
            except Exception:
                break
    return got


def _run(coro):
    import asyncio
    return asyncio.run(coro)


def test_the_server_binds_loopback_and_wants_its_token(model):
    s = WebServer(0, token="s3cret-token")
    assert s.bind == "127.0.0.1"
    s.start()
    try:
        addr = s._server.sockets[0].getsockname()[0]
        assert addr == "127.0.0.1"
        base = f"http://127.0.0.1:{s.port}"
        assert _get(base + "/")[0] == 401
        assert _get(base + "/config.json")[0] == 401
        assert _get(base + "/model.glb")[0] == 401
        code, headers, body = _get(base + "/?token=s3cret-token")
        assert code == 200 and b"main.js" in body
        cookie = headers["Set-Cookie"]
        assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
        assert _get(base + "/config.json", {"Cookie": cookie.split(";")[0]})[0] == 200
        assert _get(base + "/config.json", {"Authorization": "Bearer s3cret-token"})[0] == 200
        assert _get(base + "/config.json", {"Authorization": "Bearer wrong"})[0] == 401
        # the page's code is public; nothing outside its folders is served
        code, headers, _ = _get(base + "/static/main.js")
        assert code == 200 and headers["Content-Type"].startswith("text/javascript")
        for bad in ("/static/../server.py", "/static/%2e%2e/server.py", "/three/../../../etc/passwd",
                    "/three/examples/jsm/../../../../etc/passwd", "/static/.hidden", "/three/three.min.js"):
            assert _get(base + bad)[0] == 404, bad
        assert _get(base + "/server.py", {"Authorization": "Bearer s3cret-token"})[0] == 404
        # a page of another site whose name was re-pointed at this address (DNS rebinding)
        assert _get(base + "/static/main.js", {"Host": f"evil.example:{s.port}"})[0] == 403
        assert _get(base + "/static/main.js", {"Host": f"localhost:{s.port}"})[0] == 200
        with pytest.raises(ValueError):
            WebServer(0, token="has;semicolon")
        # the WebSocket: token, then origin
        from websockets.exceptions import InvalidStatus
        ws = f"ws://127.0.0.1:{s.port}/ws"
        with pytest.raises(InvalidStatus) as e:
            _run(_ws_session(ws, []))
        assert e.value.response.status_code == 401
        with pytest.raises(InvalidStatus) as e:
            _run(_ws_session(ws + "?token=s3cret-token", [], {"Origin": "http://evil.example"}))
        assert e.value.response.status_code == 403
        assert _run(_ws_session(ws + "?token=s3cret-token", [])) is not None
        st = s.stats()
        assert st["refused"] == {"token": 5, "bad_origin": 1, "bad_host": 1} and st["token"] is True
    finally:
        s.close()


def test_bad_websocket_input_is_dropped_and_counted(model):
    s = WebServer(0)
    s.start()
    try:
        ws = f"ws://127.0.0.1:{s.port}/ws"
        junk = ["a text frame", b"", b"\x09" + bytes(15), b"\x02" + bytes(10),  # unknown kind, short APPLIED
                struct.pack("<BxxxIdd", 2, 99, 1.0, 2.0),  # an APPLIED for a pose never sent
                struct.pack("<BxxxId", 6, 12345, 1.0),  # a PONG for a ping never sent
                struct.pack("<BBxxIff", 4, 0, 1, float("nan"), 0.0)]
        _run(_ws_session(ws, junk))
        _run(_ws_session(ws, [bytes(200)]))  # over the 64-byte limit: the connection is closed (1009)
        end = time.monotonic() + 3
        while "too_large" not in s.stats()["bad_messages"] and time.monotonic() < end:
            time.sleep(0.05)  # (the server counts it as the connection ends)
        bad = s.stats()["bad_messages"]
        assert bad == {"text": 1, "empty": 1, "unknown_kind": 1, "bad_length": 1, "unknown_pose": 1,
                       "unknown_ping": 1, "not_finite": 1, "too_large": 1}
        # ...and the server goes on serving
        assert _get(f"http://127.0.0.1:{s.port}/config.json")[0] == 200
        assert any(isinstance(m, bytes) and m[0] == 5 for m in _run(_ws_session(ws, [])))  # pings
    finally:
        s.close()


def test_a_browser_that_falls_behind_gets_the_newest_pose(model):
    """A page that acknowledges nothing gets WINDOW poses, then, after ACK_TIMEOUT_S, the newest
    one: never the backlog between."""
    import asyncio
    from websockets.asyncio.client import connect
    from services.viewer.web.server import ACK_TIMEOUT_S, WINDOW
    s = WebServer(0)
    s.start()

    async def slow():
        async with connect(f"ws://127.0.0.1:{s.port}/ws", compression=None) as ws:
            await asyncio.sleep(0.2)
            for k in range(1, 101):
                s.publish_pose(poses.encode({"position_m": np.asarray(model.joints_m), "stamp_ns": k},
                                            model.bind_rotation_xyzw, k, 1), k, time.monotonic_ns())
            got = []
            end = time.monotonic() + ACK_TIMEOUT_S + 1.0
            while time.monotonic() < end:
                try:
                    m = await asyncio.wait_for(ws.recv(), 0.2)
                except asyncio.TimeoutError:
                    continue
                if isinstance(m, bytes) and m[0] == poses.POSE:
                    got.append(poses.decode(m)["number"])
            return got
    try:
        got = _run(slow())
        # in order, no repeats, the newest last, and no more than the window and the newest
        # (which of the first ones went out depends on how fast the writer ran as they came)
        assert got == sorted(set(got)) and got[-1] == 100 and len(got) <= WINDOW + 1, got
        assert s.stats()["superseded"] >= 100 - WINDOW - 1
    finally:
        s.close()


def test_tls_with_a_self_signed_certificate_made_once(tmp_path, model):
    from services.viewer.web.tls import ensure_certificate, server_context
    cert, key, made = ensure_certificate(tmp_path / "tls", ["192.0.2.7", "receiver.lan"])
    assert made and (key.stat().st_mode & 0o777) == 0o600
    assert ensure_certificate(tmp_path / "tls", ["192.0.2.7", "receiver.lan"])[2] is False  # kept
    from cryptography import x509
    san = x509.load_pem_x509_certificate(cert.read_bytes()).extensions.get_extension_for_class(
        x509.SubjectAlternativeName).value
    assert {"localhost", "receiver.lan"} <= set(san.get_values_for_type(x509.DNSName))
    assert {"127.0.0.1", "192.0.2.7"} <= {str(a) for a in san.get_values_for_type(x509.IPAddress)}
    s = WebServer(0, ssl=server_context(tmp_path / "tls"))
    s.start()
    try:
        ctx = ssl.create_default_context(cafile=str(cert))
        code, headers, body = _get(f"https://127.0.0.1:{s.port}/config.json", context=ctx)
        assert code == 200 and json.loads(body)["pose"]["bytes"] == 172
        assert s.url().startswith("https://")
    finally:
        s.close()


def test_a_taken_web_port_is_one_line_and_exit_2():
    from helpers_bus import run
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = held.getsockname()[1]
        r = run(["viewer", "--web", str(port)], OFFSET + 150, timeout=60)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert str(port) in r.stderr
    r = run(["viewer", "--web", "70000"], OFFSET + 150, timeout=60)
    assert r.returncode == 2 and "1..65535" in r.stderr


# ---------------------------------------------------------------------------- the page in a browser
_MISSING = browser_missing() or (None if (THREE / "build" / "three.module.js").is_file()
                                 else f"{THREE} not found (Debian package libjs-three)")
browser = pytest.mark.skipif(_MISSING is not None, reason=f"needs a headless browser: {_MISSING}")
HIDE_TEXTS = "#hud, #banner, #help, #vr-button { display: none !important; }"


class Live:
    """One viewer process serving the page, the streamer's side (:class:`Sender`), a browser."""

    def __init__(self, model, tmp):
        from playwright.sync_api import sync_playwright
        self.model = model
        self.log = open(tmp / "viewer.log", "w+")
        self.sender = Sender(model, OFFSET, 30.0).start()
        self.viewer = self.start_viewer()
        self.pw = sync_playwright().start()
        self.browser = launch(self.pw)
        self.pages = []

    def start_viewer(self):
        p = start_viewer(OFFSET, WEB_PORT, "--jitter-ms", "0", "--log-level", "info", log=self.log)
        wait_http(f"http://127.0.0.1:{WEB_PORT}/config.json")
        return p

    def page(self, init_script: str | None = None):
        pg = self.browser.new_page(viewport={"width": SIZE[0], "height": SIZE[1]})
        pg.console = []
        pg.on("console", lambda m: pg.console.append((m.type, m.text)))
        pg.on("pageerror", lambda e: pg.console.append(("pageerror", str(e))))
        if init_script:
            pg.add_init_script(init_script)
        pg.goto(f"http://127.0.0.1:{WEB_PORT}/")
        wait_page(pg, "window.bodycast.state.ready && window.bodycast.state.scanId !== null")
        self.pages.append(pg)
        return pg

    def first(self):
        """The first page (opened now when a test runs on its own)."""
        return self.pages[0] if self.pages else self.page()

    def close(self):
        self.browser.close()  # (its pages with it)
        self.pw.stop()
        self.sender.stop()
        self.viewer.terminate()
        self.viewer.wait(15)
        self.log.close()


@pytest.fixture(scope="module")
def live(model, tmp_path_factory):
    if _MISSING is not None:
        pytest.skip(f"needs a headless browser: {_MISSING}")
    lv = Live(model, tmp_path_factory.mktemp("web"))
    yield lv
    lv.close()


def _state(pg) -> dict:
    return pg.evaluate("() => JSON.parse(JSON.stringify(window.bodycast.state))")


def _show(pg) -> np.ndarray:
    """The page's image, once poses sent after the sender's joints changed have been applied."""
    n = _state(pg)["posesApplied"]
    wait_page(pg, f"window.bodycast.state.posesApplied > {n + 8}", 20)  # (the sender sends the new joints)
    import cv2
    png = pg.screenshot()
    return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1]


def _page_person_mask(pg):
    pg.add_style_tag(content=HIDE_TEXTS)
    with_person = _show(pg)
    pg.evaluate("() => { for (const m of window.bodycast.scene.models) m.root.visible = false;"
                " window.bodycast.scene.dirty = true; }")
    time.sleep(0.3)
    import cv2
    room_only = cv2.imdecode(np.frombuffer(pg.screenshot(), np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1]
    pg.evaluate("() => { for (const m of window.bodycast.scene.models) m.root.visible = true;"
                " window.bodycast.scene.dirty = true; }")
    return _mask(with_person, room_only), with_person, room_only


def _mask(a, b):
    return np.abs(a.astype(int) - b.astype(int)).max(2) > 12


def _desktop(model, joints):
    """The desktop renderer's offscreen images (person in the room, room only) of this pose from
    the start view, LBS (the page's skinning)."""
    from services.viewer.animate import Skinner
    from services.viewer.render import Renderer
    room = Room.around(model.vertices_m)
    r = Renderer(SIZE, off_screen=True, room=room, hud=False)
    try:
        v, n = Skinner(model, "lbs").pose(joints)
        a = r.set_person(model, v, n)
        r.set_camera(*Navigator(room, target=model.joints_m[0]).camera())
        r.set_texts("", [])
        r.render()
        with_person = r.image()
        a.set_opacity(0.0)
        r.render()
        return with_person, r.image()
    finally:
        r.close()


def _iou(a, b) -> float:
    return float((a & b).sum() / max(1, (a | b).sum()))


POSE_A = (0.35, 0.5)  # arms a little away from the body (radians, left / right)
POSE_B = (1.3, 0.1)  # the left arm up, the right one down


@browser
def test_the_page_loads_the_model_and_draws_the_person_and_room_like_the_desktop(live, model):
    joints = arm_pose(model, *POSE_A)
    live.sender.joints = joints
    pg = live.page()
    st = _state(pg)
    assert st["scanId"] == model.scan_id and st["modelsLoaded"] == 1 and st["connected"] and not st["errors"]
    errors = [m for m in pg.console if m[0] in ("error", "pageerror")]
    assert not errors, errors
    mask, img, room_only = _page_person_mask(pg)
    d_img, d_room = _desktop(model, joints)
    d_mask = _mask(d_img, d_room)
    assert d_mask.sum() > 3000  # the person fills a good part of the view
    iou = _iou(mask, d_mask)
    print(f"silhouette IoU page vs desktop: {iou:.3f} ({mask.sum()} / {d_mask.sum()} px)")
    assert iou >= 0.9
    # the room: the desktop's surfaces and baked colours (texts hidden; edges differ by a pixel)
    diff = np.abs(room_only.astype(int) - d_room.astype(int)).max(2)
    assert np.median(diff) <= 3 and (diff > 25).mean() < 0.03, (np.median(diff), (diff > 25).mean())
    # the pose came over the socket, skinned on the page's GPU: no vertex data per frame
    web = get_json(f"http://127.0.0.1:{WEB_PORT}/latency.json?since=0")
    assert len(web["applied"]) > 0 and len(web["shown"]) > 0
    live.mask_a = mask


@browser
def test_the_page_follows_pose_updates(live, model):
    pg = live.first()
    if not hasattr(live, "mask_a"):  # (run on its own)
        live.sender.joints = arm_pose(model, *POSE_A)
        live.mask_a = _page_person_mask(pg)[0]
    joints = arm_pose(model, *POSE_B)
    live.sender.joints = joints
    mask, _, _ = _page_person_mask(pg)
    d_img, d_room = _desktop(model, joints)
    iou_b = _iou(mask, _mask(d_img, d_room))
    change = _iou(mask, live.mask_a)
    print(f"pose B: IoU page vs desktop {iou_b:.3f}; against pose A {change:.3f}")
    assert iou_b >= 0.9 and change < 0.85
    a0 = _state(pg)["posesApplied"]
    time.sleep(1.0)
    assert _state(pg)["posesApplied"] - a0 > 15  # at the stream's rate (30 Hz), give or take


@browser
def test_the_desktop_viewers_keys_move_the_page_view(live, model):
    """The same key presses on the page and on the desktop viewer's navigator (controls.key_action)
    leave the eye in the same place, looking the same way."""
    from services.viewer.controls import key_action
    pg = live.first()
    room = Room.around(model.vertices_m)
    nav = Navigator(room, target=model.joints_m[0])
    stand_in = SimpleNamespace(nav=nav, camera_path=None)
    root = [float(x) for x in live.sender.joints[0]]
    nav.target = np.array(root, np.float64)
    for dom, vtk in (("w", "w"), ("ArrowLeft", "Left"), ("Shift+D", "d"), ("PageUp", "Prior"), ("q", "q"),
                     ("ArrowDown", "Down"), ("e", "e")):
        pg.keyboard.press(dom)
        key_action(stand_in, vtk)
    pg.keyboard.press("Control+w")  # chords are the desktop's: nothing happens
    got = pg.evaluate("() => ({eye: window.bodycast.nav.eye, yaw: window.bodycast.nav.yaw,"
                      " pitch: window.bodycast.nav.pitch})")
    assert np.allclose(got["eye"], nav.eye, atol=2e-3), (got, nav.eye)
    assert abs(got["yaw"] - nav.yaw) < 1e-3 and abs(got["pitch"] - nav.pitch) < 1e-3
    # the mouse: a left drag orbits 0.4 degrees a pixel, the wheel walks 0.15 m a notch
    pg.mouse.move(200, 150)
    pg.mouse.down()
    pg.mouse.move(250, 150, steps=5)
    pg.mouse.up()
    nav.orbit(math.radians(0.4) * 50)
    pg.mouse.wheel(0, -100)
    nav.walk(0.15)
    time.sleep(0.2)
    got = pg.evaluate("() => window.bodycast.nav.eye")
    assert np.allclose(got, nav.eye, atol=2e-3), (got, nav.eye)
    # ? shows the help (the controls table), h hides the HUD
    pg.keyboard.press("?")
    assert pg.evaluate("() => !document.getElementById('help').hidden")
    assert "orbit the person" in pg.evaluate("() => document.getElementById('help').textContent")
    pg.keyboard.press("r")
    nav.reset()
    assert np.allclose(pg.evaluate("() => window.bodycast.nav.eye"), nav.eye, atol=2e-3)


@browser
def test_two_browsers_and_a_new_scan_swaps_in_without_a_reload(live, model):
    first = live.first()
    boot = _state(first)["boot"]
    second = live.page()
    new = demo_person.rigid_copy(model, scan_id=2)  # the cages method's form (its _PART attribute rides in the glTF)
    live.sender.send_model(new)
    for pg in (first, second):
        wait_page(pg, "window.bodycast.state.scanId === 2", 30)
    assert _state(first)["boot"] == boot  # the same page, no reload
    time.sleep(1.2)  # past the cross-fade (swap_s)
    assert first.evaluate("() => window.bodycast.scene.models.length") == 1
    n = [_state(pg)["posesApplied"] for pg in (first, second)]
    time.sleep(0.7)
    assert all(_state(pg)["posesApplied"] > k for pg, k in zip((first, second), n))
    web = get_json(f"http://127.0.0.1:{WEB_PORT}/latency.json?since={time.monotonic() - 1}")
    assert len(web["applied"]) > 20  # both pages acknowledge poses


@browser
def test_the_page_survives_a_viewer_restart(live, model):
    pg = live.first()
    st = _state(pg)
    live.viewer.terminate()
    live.viewer.wait(15)
    wait_page(pg, "!window.bodycast.state.connected", 10)
    live.viewer = live.start_viewer()
    # it reconnects by itself, gets the model again (a new viewer session) and the poses resume
    wait_page(pg, f"window.bodycast.state.modelsLoaded > {st['modelsLoaded']}", 30)
    a = _state(pg)["posesApplied"]
    wait_page(pg, f"window.bodycast.state.posesApplied > {a + 10}", 20)
    st2 = _state(pg)
    assert st2["boot"] == st["boot"] and st2["connected"] and st2["scanId"] == st["scanId"]


# A WebXR device's side, played by the test (see the module docstring): an immersive-vr session
# whose animation frames (every 16 ms) show a head pose the test sets (window.__xr.head: position
# in the local-floor space, yaw), two controllers with xr-standard thumbsticks (window.__xr.sticks),
# the right one's ray pointing 45 degrees down ahead of the head, and its select event.
XR_STAND_IN = r"""
(() => {
  const xr = window.__xr = { head: { pos: [0, 1.6, 0], yaw: 0 }, sticks: { left: [0, 0], right: [0, 0] },
                             frames: 0, requested: null, session: null };
  const rotY = (yaw, p) => { const c = Math.cos(yaw), s = Math.sin(yaw);
    return [c, 0, -s, 0, 0, 1, 0, 0, s, 0, c, 0, p[0], p[1], p[2], 1]; };  // column-major
  const pitchDown = (yaw, p) => { const c = Math.cos(yaw), s = Math.sin(yaw), k = Math.SQRT1_2;
    // about Y by yaw after about X by -45 degrees: its -Z (the ray) points ahead and down
    return [c, 0, -s, 0, -s * k, k, -c * k, 0, s * k, k, c * k, 0, p[0], p[1], p[2], 1]; };
  const inverse = (m) => { const r = [m[0], m[4], m[8], 0, m[1], m[5], m[9], 0, m[2], m[6], m[10], 0, 0, 0, 0, 1];
    for (let i = 0; i < 3; i++) r[12 + i] = -(r[i] * m[12] + r[4 + i] * m[13] + r[8 + i] * m[14]); return r; };
  const proj = (() => { const n = 0.05, f = 100, t = Math.tan(Math.PI / 4);
    return [1 / t, 0, 0, 0, 0, 1 / t, 0, 0, 0, 0, -(f + n) / (f - n), -1, 0, 0, -2 * f * n / (f - n), 0]; })();
  class Space {}
  const source = (handedness) => ({ handedness, targetRaySpace: new Space(), targetRayMode: 'tracked-pointer',
                                    gamepad: { axes: [0, 0, 0, 0], buttons: [], mapping: 'xr-standard' } });
  const left = source('left'), right = source('right');
  class Session extends EventTarget {
    constructor() { super(); this.inputSources = [left, right]; this.renderState = {}; this.ended = false; }
    updateRenderState(s) { Object.assign(this.renderState, s); }
    requestReferenceSpace(type) { xr.space = type; return Promise.resolve(new Space()); }
    requestAnimationFrame(cb) {
      return setTimeout(() => { if (this.ended) return; xr.frames++;
        left.gamepad.axes = [0, 0, ...xr.sticks.left]; right.gamepad.axes = [0, 0, ...xr.sticks.right];
        cb(performance.now(), frame); }, 16);
    }
    cancelAnimationFrame(id) { clearTimeout(id); }
    end() { this.ended = true; this.dispatchEvent(new Event('end')); return Promise.resolve(); }
    select() { const e = new Event('select'); e.inputSource = right; e.frame = frame; this.dispatchEvent(e); }
  }
  const view = (dx) => { const h = xr.head, c = Math.cos(h.yaw), s = Math.sin(h.yaw);
    const m = rotY(h.yaw, [h.pos[0] + c * dx, h.pos[1], h.pos[2] - s * dx]);
    return { eye: dx < 0 ? 'left' : 'right', projectionMatrix: proj, transform: { matrix: m, inverse: { matrix: inverse(m) } } }; };
  const frame = {
    getViewerPose: () => ({ views: [view(-0.032), view(0.032)] }),
    getPose: (space) => { const h = xr.head;
      if (space === right.targetRaySpace) return { transform: { matrix: pitchDown(h.yaw, [h.pos[0], h.pos[1] - 0.3, h.pos[2]]) } };
      return null; },
  };
  window.XRWebGLLayer = class { constructor(session, gl) { this.framebuffer = null; this.gl = gl; }
    getViewport(v) { const w = this.gl.drawingBufferWidth, h = this.gl.drawingBufferHeight;
      return { x: v.eye === 'left' ? 0 : w / 2, y: 0, width: w / 2, height: h }; } };
  Object.defineProperty(navigator, 'xr', { configurable: true, value: {
    isSessionSupported: (mode) => Promise.resolve(mode === 'immersive-vr'),
    requestSession: (mode, init) => { xr.requested = { mode, init }; xr.session = new Session(); return Promise.resolve(xr.session); },
    addEventListener() {}, removeEventListener() {} } });
})();
"""


@browser
def test_entering_vr_through_a_webxr_stand_in(live, model):
    pg = live.page(XR_STAND_IN)
    button = pg.locator("#vr-button")
    button.wait_for()
    assert button.text_content() == "ENTER VR"
    button.click()
    wait_page(pg, "window.bodycast.state.xr && window.__xr.frames > 5")
    req = pg.evaluate("() => window.__xr.requested")
    assert req["mode"] == "immersive-vr" and "local-floor" in req["init"]["optionalFeatures"]
    assert pg.evaluate("() => window.__xr.space") == "local-floor"
    f0 = _state(pg)["frames"]
    time.sleep(0.5)
    assert _state(pg)["frames"] > f0 + 10  # the session's frames render the room and person

    def head():
        return pg.evaluate("() => { const h = window.bodycast.xr.head(), f = window.bodycast.xr.headForward();"
                           " return {h: [h.x, h.y, h.z], f: [f.x, f.y, f.z]}; }")
    nav_eye = pg.evaluate("() => window.bodycast.nav.eye")
    room = Room.around(model.vertices_m)
    # the headset's floor space starts at the desktop eye, facing the person (+Z), the head 1.6 m up
    h = head()
    assert np.allclose([h["h"][0], h["h"][2]], [nav_eye[0], nav_eye[2]], atol=0.05)
    assert abs(h["h"][1] - (room.floor_y + 1.6)) < 0.05 and h["f"][2] > 0.99
    # head tracking: turning the head 90 degrees left turns the view (towards +X, the sensor's left)
    pg.evaluate("() => { window.__xr.head.yaw = Math.PI / 2; }")
    time.sleep(0.2)
    assert head()["f"][0] > 0.99
    pg.evaluate("() => { window.__xr.head.yaw = 0; }")
    time.sleep(0.2)
    # left thumbstick forward: walks the way the head looks, and never through the far wall
    before = head()["h"]
    pg.evaluate("() => { window.__xr.sticks.left = [0, -1]; }")
    time.sleep(0.5)
    mid = head()["h"]
    assert mid[2] - before[2] > 0.2 and abs(mid[0] - before[0]) < 0.05
    time.sleep(5.5)  # at 1.2 m/s: far past the far wall without the bound
    pg.evaluate("() => { window.__xr.sticks.left = [0, 0]; }")
    x0, x1, y0, y1, z0, z1 = room.bounds
    end = head()["h"]
    assert abs(end[2] - (z1 - 0.3)) < 0.02, (end, z1)
    # right thumbstick: one snap turn of 30 degrees per push (to the right: the view turns to -X)
    pg.evaluate("() => { window.__xr.sticks.right = [1, 0]; }")
    time.sleep(0.3)
    pg.evaluate("() => { window.__xr.sticks.right = [0, 0]; }")
    time.sleep(0.2)
    f = head()["f"]
    assert pg.evaluate("() => window.bodycast.xr.turns") == 1
    assert abs(math.degrees(math.atan2(f[0], f[2])) + 30) < 1.0, f
    # select on the right controller: teleport to where its ray meets the floor (inside the walls)
    # (its ray leaves 1.3 m above the floor, 45 degrees down: the floor 1.3 m ahead, past the far
    # wall's margin in z, so the landing is pushed back inside)
    h0 = head()["h"]
    pg.evaluate("() => window.__xr.session.select()")
    wait_page(pg, "window.bodycast.xr.teleports === 1")
    h1 = head()["h"]
    assert abs(h1[0] - (h0[0] + 1.3 * f[0])) < 0.05 and abs(h1[2] - (z1 - 0.3)) < 0.02, (h0, h1)
    # leaving VR: the desktop view goes on from where the head was
    pg.evaluate("() => window.__xr.session.end()")
    wait_page(pg, "!window.bodycast.state.xr")
    assert np.allclose(pg.evaluate("() => window.bodycast.nav.eye")[::2], [h1[0], h1[2]], atol=0.05)
    errors = [m for m in pg.console if m[0] in ("error", "pageerror")]
    assert not errors, errors
