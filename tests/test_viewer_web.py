"""The viewer's web page (``bodycast viewer --web PORT``) in a real headless browser (Debian's
chromium driven by playwright, software WebGL): it loads without console errors, receives the
model, draws the person where the desktop viewer draws them (silhouette IoU against the desktop
renderer's offscreen image of the same pose from the same camera) and the desktop viewer's room,
follows pose updates, binds the desktop viewer's keys, serves two browsers, swaps a new scan in
without a reload, survives a viewer restart, and enters VR through a ``navigator.xr`` stand-in.
The server's parts have their own tests (tests/test_viewer_web_*.py, one per module).

The stand-in (:data:`XR_STAND_IN`) is injected by this test; it is not a headset: it plays a
WebXR device's side (a session, a local-floor space, two eyes' views of a head pose the test
moves, two controllers with thumbsticks, a select event) so the page's XR path runs for real in
three.js r111's WebXR manager. What a real headset does is in services/viewer/README.md.
The browser tests skip, naming what is missing, without chromium or playwright."""
import math
import time
from types import SimpleNamespace

import numpy as np
import pytest

from benchmarks.web import Sender, arm_pose, browser_missing, get_json, launch, start_viewer, wait_http, wait_page
from bodycast import demo_person
from services.viewer.room import Navigator, Room
from services.viewer.web.http_routes import THREE

from helpers_bus import port_offset

OFFSET = port_offset()
WEB_PORT = 5890 + OFFSET
SIZE = (480, 270)


@pytest.fixture(scope="module")
def model():
    return demo_person.body_model()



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
    f = _state(pg)["frames"]
    pg.evaluate("() => { for (const m of window.bodycast.scene.models) m.root.visible = false;"
                " window.bodycast.scene.dirty = true; }")
    wait_page(pg, f"window.bodycast.state.frames > {f}", 20)  # drawn without the person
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
    wait_page(pg, f"window.bodycast.state.posesApplied > {a0 + 15}", 20)  # and it goes on (the rate: bench web)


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
    # (the wheel's event may reach the page after wheel() returns)
    wait_page(pg, "(([x, y, z]) => Math.hypot(x - %r, y - %r, z - %r) < 2e-3)(window.bodycast.nav.eye)"
              % tuple(float(x) for x in nav.eye), 20)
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
    wait_page(first, "window.bodycast.scene.models.length === 1", 30)  # the old model gone after the cross-fade
    t = time.monotonic()
    n = [_state(pg)["posesApplied"] for pg in (first, second)]
    for pg, k in zip((first, second), n):
        wait_page(pg, f"window.bodycast.state.posesApplied > {k + 10}", 20)
    web = get_json(f"http://127.0.0.1:{WEB_PORT}/latency.json?since={t}")
    assert len(web["applied"]) >= 20  # both pages acknowledge poses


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


def _frames_pass(pg, n: int) -> None:
    """Until the page has rendered ``n`` more frames."""
    wait_page(pg, f"window.bodycast.state.frames > {_state(pg)['frames'] + n}", 30)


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
    wait_page(pg, f"window.bodycast.state.frames > {f0 + 10}", 20)  # the session's frames render the room and person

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
    # (each step waits for the session's frames to show it: a busy machine renders them late)
    pg.evaluate("() => { window.__xr.head.yaw = Math.PI / 2; }")
    wait_page(pg, "window.bodycast.xr.headForward().x > 0.99", 20)
    pg.evaluate("() => { window.__xr.head.yaw = 0; }")
    wait_page(pg, "window.bodycast.xr.headForward().z > 0.99", 20)
    # left thumbstick forward: walks the way the head looks, and never through the far wall
    x0, x1, y0, y1, z0, z1 = room.bounds
    before = head()["h"]
    pg.evaluate("() => { window.__xr.sticks.left = [0, -1]; }")
    wait_page(pg, f"window.bodycast.xr.head().z > {before[2] + 0.2}", 20)
    mid = head()["h"]
    assert abs(mid[0] - before[0]) < 0.05
    wait_page(pg, f"window.bodycast.xr.head().z > {z1 - 0.3 - 0.02}", 60)
    _frames_pass(pg, 30)  # pushing on (30 frames: up to 3.6 m at 1.2 m/s without the bound)
    pg.evaluate("() => { window.__xr.sticks.left = [0, 0]; }")
    end = head()["h"]
    assert abs(end[2] - (z1 - 0.3)) < 0.02, (end, z1)
    # right thumbstick: one snap turn of 30 degrees per push (to the right: the view turns to -X),
    # however long it is held
    pg.evaluate("() => { window.__xr.sticks.right = [1, 0]; }")
    wait_page(pg, "window.bodycast.xr.turns >= 1", 20)
    _frames_pass(pg, 10)
    pg.evaluate("() => { window.__xr.sticks.right = [0, 0]; }")
    _frames_pass(pg, 5)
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
