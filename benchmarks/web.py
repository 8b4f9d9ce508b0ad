"""``bodycast bench web``: a skeleton frame at the viewer -> the pose applied in the web page, on
loopback, in a headless browser (Debian's chromium, driven by playwright; software WebGL).

The benchmark publishes the demo person on ``net.scan`` and skeleton frames on ``net.skeleton``
(the streamer's topics, :class:`Sender`: the arms swinging at ``--rate`` Hz), runs ``bodycast
viewer --web PORT --jitter-ms 0`` as its own process and opens ``--browsers`` pages. Times come
from the page (``performance.timeOrigin + now()``: when a pose message arrived, when its
rotations were set on the skinned mesh, when the first frame with them was rendered), sent back
over the WebSocket and put on the viewer's clock with the ping offset
(services/viewer/web/connection.py); the viewer serves them as ``/latency.json``.

Output: ``p50_ms`` / ``p99_ms`` (frame at the viewer -> pose applied in the page: bone frames,
the pose message, the socket, the page's decode and joint update), ``shown_p50_ms`` /
``shown_p99_ms`` (-> the first frame rendered with it: adds the wait for the page's next
animation frame), ``send_p50_ms`` / ``send_p99_ms`` (-> written to the socket), ``page_fps``
(frames the page rendered per second: a desktop page draws when a pose or the view changed),
``bytes_per_pose`` (the pose message) and
``ws_bytes_per_pose`` (with its WebSocket frame header). Targets: p99 <= 10 ms, <= 200 B.
``--client socket`` replaces the browsers with stand-ins that only acknowledge (no rendering on
these CPUs): the viewer's share when the page runs on a headset.
"""
from __future__ import annotations

import json
import os
import random
import shutil
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np

from bodycast import demo_person, scancodec, skelcodec

from .lib.options import positive_float, positive_int
from .lib.output import add_json_flag, emit, percentiles

CHROMIUM = "/usr/bin/chromium"
#: software WebGL 2 in a headless chromium (no GPU, no display)
CHROMIUM_ARGS = ["--headless=new", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                 "--disable-gpu-vsync"]
ROOT = Path(__file__).resolve().parent.parent


def browser_missing() -> str | None:
    """Why a headless browser cannot run here (None when it can): Debian's chromium and the
    Python playwright package are both needed (never ``playwright install``)."""
    if not Path(CHROMIUM).is_file():
        return f"{CHROMIUM} not found (Debian package chromium: scripts/setup.sh installs it)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the Python package playwright is not installed (requirements.txt pins it)"
    return None


def _unprivileged_chromium() -> str:
    """The chromium to start: as root, through ``setpriv`` without CAP_SYS_NICE. Chromium raises
    its own GPU and browser processes to nice -8 when it may (root may): its software renderer
    then outranks the viewer on a small shared host, and every other process on it. Without the
    capability it keeps the niceness it was started with (``--browser-nice``)."""
    import tempfile
    setpriv = shutil.which("setpriv")
    if os.geteuid() != 0 or setpriv is None:
        return CHROMIUM
    d = Path(tempfile.gettempdir()) / f"bodycast-chromium-{os.getuid()}"
    d.mkdir(exist_ok=True)
    wrapper = d / "chromium"
    text = f'#!/bin/sh\nexec {setpriv} --inh-caps=-sys_nice --bounding-set=-sys_nice {CHROMIUM} "$@"\n'
    if not wrapper.is_file() or wrapper.read_text() != text:
        tmp = d / f"chromium.{os.getpid()}"
        tmp.write_text(text)
        tmp.chmod(0o755)
        tmp.replace(wrapper)
    return str(wrapper)


def launch(pw):
    """A headless chromium (playwright's ``sync_playwright()`` object ``pw``) that cannot raise its
    own priority (:func:`_unprivileged_chromium`)."""
    return pw.chromium.launch(executable_path=_unprivileged_chromium(), args=CHROMIUM_ARGS)


def arm_pose(model, left_rad: float = 0.0, right_rad: float = 0.0) -> np.ndarray:
    """The model's bind joints (25, 3) float32 with the arms swung up sideways by these angles
    about the forward axis through each shoulder (radians; 0 = the bind pose)."""
    from bodycast.skeleton import INDEX
    P = np.asarray(model.joints_m, np.float64).copy()
    for side, a in (("Left", left_rad), ("Right", right_rad)):
        s = INDEX[f"Shoulder{side}"]
        arm = [INDEX[f"{n}{side}"] for n in ("Elbow", "Wrist", "Hand", "HandTip", "Thumb")]
        # the person's left is the sensor's +X: raising it turns the arm towards +Y
        sign = 1.0 if P[INDEX["ShoulderLeft"], 0] > P[INDEX["ShoulderRight"], 0] else -1.0
        ang = a * (sign if side == "Left" else -sign)
        c, sn = np.cos(ang), np.sin(ang)
        d = P[arm] - P[s]
        P[arm] = P[s] + np.stack([c * d[:, 0] - sn * d[:, 1], sn * d[:, 0] + c * d[:, 1], d[:, 2]], 1)
    return P.astype(np.float32)


def body(position_m: np.ndarray) -> dict:
    """A sensor.bodies body (positions only) for :class:`skelcodec.Encoder`."""
    return {"tracking_id": 5, "body_number": 0, "position_m": np.asarray(position_m, np.float32),
            "orientation_xyzw": np.zeros((25, 4), np.float32), "tracking_state": np.full(25, 2, np.uint8),
            "has_orientation": False}


class Sender:
    """The streamer's side for one test or benchmark: ``net.scan`` (latched) and ``net.skeleton``
    at ``rate_hz`` on its own thread and bus, under port offset ``offset``. ``pose(t)`` gives the
    (25, 3) joints at ``t`` seconds (default: :attr:`joints`, which a caller may change at any
    time); :meth:`send_model` publishes a (new) body model."""

    def __init__(self, model, offset: int, rate_hz: float = 30.0, pose=None):
        self.model = model
        self.offset = offset
        self.rate_hz = rate_hz
        self.pose = pose
        self.joints = np.asarray(model.joints_m, np.float32)
        self.sent = 0
        self._models: list = [model]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="bench-web-sender", daemon=True)

    def start(self) -> "Sender":
        self._thread.start()
        return self

    def send_model(self, model) -> None:
        self.model = model
        self._models.append(model)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5)

    def _run(self) -> None:
        os.environ["BODYCAST_PORT_OFFSET"] = str(self.offset)
        from bodycast.bus import Bus
        bus = Bus("bench-web-sender")
        try:
            ps, pk = bus.publisher("net.scan"), bus.publisher("net.skeleton")
            enc = skelcodec.Encoder()
            shown = None
            t0, k = time.monotonic(), 0
            while not self._stop.is_set():
                if self._models and self._models[-1] is not shown:
                    shown = self._models[-1]
                    name, payload = scancodec.encode(shown)
                    ps.publish({"scan_id": int(shown.scan_id), "codec": name, "payload": payload, "raw_bytes": 0},
                               int(shown.scan_id))
                P = self.joints if self.pose is None else self.pose(time.monotonic() - t0)
                stamp = time.time_ns()
                pk.publish({"payload": enc.encode(body(P), stamp)}, k, stamp)
                k += 1
                self.sent = k
                end = t0 + k / self.rate_hz
                while (left := end - time.monotonic()) > 0:
                    bus.poll(left * 1000)
        finally:
            bus.close()


def start_viewer(offset: int, port: int, *extra: str, log=None) -> subprocess.Popen:
    """``bodycast viewer --web PORT`` (no window) under port offset ``offset``; its stderr to ``log``."""
    exe = shutil.which("bodycast") or str(ROOT / ".venv" / "bin" / "bodycast")
    env = {**os.environ, "BODYCAST_PORT_OFFSET": str(offset)}
    return subprocess.Popen([exe, "viewer", "--web", str(port), *extra], env=env, stdout=subprocess.DEVNULL,
                            stderr=log if log is not None else subprocess.DEVNULL)


def wait_http(url: str, timeout_s: float = 30.0) -> None:
    """Until ``url`` answers (raises TimeoutError naming it)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        try:
            with urllib.request.urlopen(url, timeout=2) as r:
                r.read()
                return
        except OSError:
            time.sleep(0.1)
    raise TimeoutError(f"{url}: no answer within {timeout_s:g} s")


def get_json(url: str):
    with urllib.request.urlopen(url, timeout=10) as r:
        return json.loads(r.read())


def wait_page(page, expr: str, timeout_s: float = 60.0) -> None:
    """Until the JavaScript expression ``expr`` is true in ``page`` (raises TimeoutError)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if page.evaluate(f"() => {{ try {{ return !!({expr}); }} catch (e) {{ return false; }} }}"):
            return
        time.sleep(0.1)
    raise TimeoutError(f"page: {expr} not true within {timeout_s:g} s")


def add_arguments(p):
    add_json_flag(p)
    p.add_argument("--duration", type=positive_float, default=10.0, help="seconds measured (after --warmup)")
    p.add_argument("--warmup", type=positive_float, default=4.0, help="seconds of poses before measuring")
    p.add_argument("--rate", type=positive_float, default=30.0, help="skeleton frames per second")
    p.add_argument("--browsers", type=positive_int, default=1, help="pages watching at once")
    p.add_argument("--size", default="640x360", help="page viewport WxH")
    p.add_argument("--client", choices=("browser", "socket"), default="browser",
                   help="browser: headless chromium pages (the figures); socket: stand-in pages in this process "
                        "that only acknowledge (the viewer's share when the browser is another device)")
    p.add_argument("--browser-nice", type=int, default=10,
                   help="niceness of the browser (and this process): a headset's browser does not share the "
                        "receiver's CPU; on one small host it should not starve the viewer either (0: off)")


def _measure_browser(args, base: str, w: int, h: int) -> tuple[float, float, list, list]:
    """``--browsers`` headless pages: (t0, t1, frames rendered per page over [t0, t1], page errors)."""
    from playwright.sync_api import sync_playwright
    with sync_playwright() as pw:
        browser = launch(pw)
        pages = []
        for _ in range(args.browsers):
            pg = browser.new_page(viewport={"width": w, "height": h})
            pg.goto(base)
            pages.append(pg)
        for pg in pages:
            wait_page(pg, "window.bodycast.state.posesApplied > 0")
        print(f"bench web: {len(pages)} page(s) live, warming up {args.warmup:g} s", file=sys.stderr)
        time.sleep(args.warmup)
        t0 = time.monotonic()
        f0 = [pg.evaluate("() => window.bodycast.state.frames") for pg in pages]
        time.sleep(args.duration)
        f1 = [pg.evaluate("() => window.bodycast.state.frames") for pg in pages]
        t1 = time.monotonic()
        errors = [e for pg in pages for e in pg.evaluate("() => window.bodycast.state.errors")]
        browser.close()
    return t0, t1, [b - a for a, b in zip(f0, f1)], errors


def _measure_socket(args, base: str) -> tuple[float, float, list, list]:
    """``--browsers`` stand-in pages in this process: WebSocket clients speaking the page's side of
    the protocol (a PONG per ping, an APPLIED per pose, at once; no rendering): the viewer's share
    of the latency when the browser runs on another device (a headset), not on these CPUs."""
    import asyncio

    from websockets.asyncio.client import connect

    from services.viewer.web import link_messages as lm
    from services.viewer.web.pose_message import POSE
    stop = threading.Event()

    async def client():
        async with connect(base.replace("http", "ws", 1) + "ws", compression=None) as ws:
            while not stop.is_set():
                try:
                    m = await asyncio.wait_for(ws.recv(), 0.2)
                except asyncio.TimeoutError:
                    continue
                if not isinstance(m, bytes):
                    continue
                now = time.time() * 1e3  # (page ms: a wall clock, as performance.timeOrigin + now())
                number = int.from_bytes(m[4:8], "little")  # the ping id or pose number (both at byte 4)
                if m[0] == lm.PING:
                    await ws.send(lm.UP[lm.PONG].pack(lm.PONG, number, now))
                elif m[0] == POSE:
                    await ws.send(lm.UP[lm.APPLIED].pack(lm.APPLIED, number, now, now))

    async def clients():
        await asyncio.gather(*(client() for _ in range(args.browsers)))

    th = threading.Thread(target=lambda: asyncio.run(clients()), name="bench-web-clients", daemon=True)
    th.start()
    time.sleep(args.warmup)
    t0 = time.monotonic()
    time.sleep(args.duration)
    t1 = time.monotonic()
    stop.set()
    th.join(5)
    return t0, t1, [], []


def run(args) -> int:
    try:
        w, h = (int(x) for x in args.size.lower().split("x"))
    except ValueError:
        raise ValueError(f"--size {args.size!r}: expected WxH, e.g. 640x360") from None
    why = browser_missing() if args.client == "browser" else None
    if why:
        raise FileNotFoundError(f"bodycast bench web needs a headless browser: {why}")

    offset = random.Random(os.getpid() * 31 + time.time_ns()).randrange(1000, 24000, 150)
    port = 5890 + offset
    model = demo_person.body_model()
    swing = lambda t: arm_pose(model, 0.6 + 0.5 * np.sin(2 * np.pi * 0.5 * t), 0.6 + 0.5 * np.cos(2 * np.pi * 0.5 * t))
    sender = Sender(model, offset, args.rate, pose=swing).start()
    viewer = start_viewer(offset, port, "--jitter-ms", "0")
    base = f"http://127.0.0.1:{port}/"
    try:
        wait_http(base + "config.json")
        if args.browser_nice and args.client == "browser":
            os.nice(args.browser_nice)  # the viewer has started at the usual priority; the browser inherits this
        if args.client == "browser":
            t0, t1, frames, errors = _measure_browser(args, base, w, h)
        else:
            t0, t1, frames, errors = _measure_socket(args, base)
        samples = get_json(base + f"latency.json?since={t0}")
        os.environ["BODYCAST_PORT_OFFSET"] = str(offset)
        from bodycast.service import health_check
        web = (health_check("viewer") or {}).get("web", {})
    finally:
        sender.stop()
        viewer.terminate()
        try:
            viewer.wait(10)
        except subprocess.TimeoutExpired:
            viewer.kill()
    applied, shown, send = (percentiles(samples[k]) for k in ("applied", "shown", "send"))
    bpp = web.get("bytes_per_pose")
    out = {"p50_ms": applied["p50_ms"], "p99_ms": applied["p99_ms"], "max_ms": applied["max_ms"],
           "shown_p50_ms": shown["p50_ms"], "shown_p99_ms": shown["p99_ms"],
           "send_p50_ms": send["p50_ms"], "send_p99_ms": send["p99_ms"],
           "page_fps": round(float(np.mean(frames)) / (t1 - t0), 1) if frames else None,
           "bytes_per_pose": bpp, "ws_bytes_per_pose": None if bpp is None else bpp + (2 if bpp < 126 else 4),
           "poses_applied": len(samples["applied"]), "frames_sent": sender.sent,
           "superseded": web.get("superseded"), "client": args.client, "browsers": args.browsers,
           "viewport": f"{w}x{h}" if args.client == "browser" else None, "rate_hz": args.rate,
           "browser_nice": args.browser_nice if args.client == "browser" else None, "page_errors": errors[:5]}
    return emit(out, args.json)
