"""bodycast viewer: entry point (reads config, wires the bus, loops). Work lives in sibling modules:
app.py (message handling and one display step), states.py, jitter.py, animate.py (skinning),
room.py, render.py, hud.py, controls.py, video.py."""
from __future__ import annotations

import math
import time

from bodycast.config import COMMON, Setting, add_flags, load

DESCRIPTION = """Animate the received body in a 3D room: on a desktop window, or headless to a video
(--output demo.mp4 / .gif) or one screenshot (--screenshot shot.png).

Input: net.scan + net.skeleton from the streamer (default), or with --direct / viewer_input=local
scan.body + sensor.bodies straight from the rigger and the sensor. Controls: see
services/viewer/README.md (w/a/s/d walk, arrows turn, q/e orbit, r reset, h HUD, l LBS/DQS)."""

SETTINGS = [
    *COMMON,
    Setting("viewer_input", "net", "net: net.scan + net.skeleton (streamer); local: scan.body + sensor.bodies"),
    Setting("skinning", "dqs", "dqs (dual quaternion) or lbs (linear blend); cages models always use rigid LBS"),
    Setting("output", "", "headless: write the view to this .mp4 or .gif, then exit"),
    Setting("duration", 10.0, "seconds of video written by --output", float),
    Setting("video_fps", 30.0, "frame rate of the --output video", float),
    Setting("size", "1280x720", "window / video size, WxH pixels"),
    Setting("screenshot", "", "headless: save one PNG once the body is live (or after wait_s), then exit"),
    Setting("wait_s", 10.0, "headless: longest wait for a live body before recording starts anyway", float),
    Setting("compare", False, "side by side: live raw mesh (scan.view) and the animated model, one camera", bool),
    Setting("hud", True, "show the HUD (fps, latency, kbit/s, frames lost, scan); key h toggles", bool),
    Setting("jitter_ms", 50.0, "jitter buffer: frames play at sensor timing this long after the fastest arrival", float),
    Setting("pause_after_s", 0.5, "no skeleton frame for this long: 'stream paused', last pose held", float),
    Setting("swap_s", 0.8, "cross-fade time when a new scan id arrives", float),
    Setting("gamepad", "auto", "joystick: auto (first /dev/input/js*), a device path, or off"),
    Setting("skeleton_two_paths", True, "connect net.skeleton over both TCP paths the streamer binds (first copy wins)", bool),
    Setting("curve_secret", "", "this viewer's CURVE key pair (.key_secret file or Z85 secret); empty = no encryption"),
    Setting("curve_server", "", "the streamer's CURVE public key (.key file or Z85), needed with curve_secret"),
]


def add_arguments(p):
    add_flags(p, SETTINGS)
    p.add_argument("--direct", action="store_true", help="same as --viewer-input local (no streamer needed)")


def parse_size(s: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in str(s).lower().split("x"))
    except ValueError:
        raise SystemExit(f"bodycast viewer: --size {s!r}: expected WxH, e.g. 1280x720") from None
    if not (16 <= w <= 7680 and 16 <= h <= 4320):
        raise SystemExit(f"bodycast viewer: --size {s!r} out of range")
    return w, h


def run(args) -> int:
    from bodycast.service import Runtime

    from .animate import single_thread_blas
    from .app import LOCAL_TOPICS, NET_TOPICS, Viewer
    from .render import Renderer

    single_thread_blas()  # tiny per-frame products: BLAS threads only cost (see animate.py)
    cfg = load(SETTINGS, args)
    if getattr(args, "direct", False):
        cfg.viewer_input = "local"
    if cfg.viewer_input not in ("net", "local"):
        raise SystemExit(f"bodycast viewer: viewer_input {cfg.viewer_input!r}: expected net or local")
    if cfg.skinning not in ("dqs", "lbs"):
        raise SystemExit(f"bodycast viewer: skinning {cfg.skinning!r}: expected dqs or lbs")
    size = parse_size(cfg.size)
    headless = bool(cfg.output or cfg.screenshot)
    renderer = Renderer(size, off_screen=headless, compare=cfg.compare, hud=cfg.hud)
    viewer = Viewer(renderer, method=cfg.skinning, jitter_ms=cfg.jitter_ms, pause_after_s=cfg.pause_after_s,
                    swap_s=cfg.swap_s, hud=cfg.hud)

    def status():
        now = time.monotonic()
        return {"state": viewer.state.state(now), "scan_id": viewer.state.scan_id,
                "frames_applied": viewer.state.frames_applied, "render_fps": viewer.hud.fps(now),
                "bad_messages": {f"{t}:{r}": n for (t, r), n in viewer.state.bad_counts.items()},
                "jitter_dropped": dict(viewer.jitter.dropped), "skinning": viewer.method}

    import zmq

    from bodycast import keys, skelcodec
    from bodycast.bus import Bus
    curve, _ = keys.from_config(cfg, zmq.Context.instance(), "viewer", "client")
    net = cfg.viewer_input == "net"
    bus = Bus("viewer", hook=skelcodec.receiver_hook(curve) if net else curve)
    rt = Runtime("viewer", cfg, bus=bus, status=status)
    topics = NET_TOPICS if net else LOCAL_TOPICS
    if net:
        rt.bus.subscribe("net.scan")
        skelcodec.subscribe(rt.bus, "net.skeleton", two_paths=cfg.skeleton_two_paths)  # the bus drops 2nd copies
    else:
        for t in topics:
            rt.bus.subscribe(t)
    if cfg.compare:
        rt.bus.subscribe("scan.view", latest_only=True)
    viewer.bus_drops = rt.bus.drops.total
    rt.log.info("viewer: input %s (%s), skinning %s, %s", cfg.viewer_input, ", ".join(topics), cfg.skinning,
                "headless" if headless else "window")
    try:
        if cfg.screenshot:
            return _screenshot(rt, viewer, cfg)
        if cfg.output:
            return _record(rt, viewer, cfg, size)
        return _interactive(rt, viewer, cfg)
    finally:
        renderer.close()
        rt.close()


def _pump(rt, viewer, timeout_ms: float) -> float:
    msgs = rt.bus.poll(max(0.0, timeout_ms))
    now = time.monotonic()
    for m in msgs:
        viewer.handle(m, now)
    return now


def _wait_live(rt, viewer, cfg) -> None:
    t0 = time.monotonic()
    while rt.running and time.monotonic() - t0 < cfg.wait_s:
        now = _pump(rt, viewer, 20)
        viewer.step(now, render=False)
        if viewer.is_live(now):
            return
    if not viewer.is_live(time.monotonic()):
        rt.log.warning("viewer: no live body after %.1f s (%s); rendering anyway", cfg.wait_s,
                       viewer.state.state(time.monotonic()))


def _screenshot(rt, viewer, cfg) -> int:
    from .video import save_png
    _wait_live(rt, viewer, cfg)
    viewer.step(time.monotonic())
    save_png(cfg.screenshot, viewer.renderer.image())
    rt.log.info("viewer: wrote %s (%s)", cfg.screenshot, viewer.state.state(time.monotonic()))
    return 0


def _record(rt, viewer, cfg, size) -> int:
    import sys

    from .video import VideoWriter
    n_total = max(1, int(round(cfg.duration * cfg.video_fps)))
    _wait_live(rt, viewer, cfg)
    writer = VideoWriter(cfg.output, cfg.video_fps, size)
    t_start = time.monotonic()
    written = 0
    last_note = 0.0
    try:
        while rt.running and written < n_total:
            now = time.monotonic()
            next_t = t_start + written / cfg.video_fps
            now = _pump(rt, viewer, (next_t - now) * 1000)
            if now < next_t:
                continue
            viewer.step(now)
            img = viewer.renderer.image()
            due = min(n_total, int(math.floor((time.monotonic() - t_start) * cfg.video_fps)) + 1)
            for _ in range(max(1, due - written)):  # a slow frame repeats, the video keeps real time
                writer.write(img)
                written += 1
            if now - last_note > 2.0:
                last_note = now
                print(f"\rviewer: {written}/{n_total} frames, {viewer.state.state(now)}", end="", file=sys.stderr)
    finally:
        writer.close()
    print(file=sys.stderr)
    rt.log.info("viewer: wrote %s: %d frames at %.0f fps", cfg.output, written, cfg.video_fps)
    return 0


def _interactive(rt, viewer, cfg) -> int:
    from .controls import Gamepad, wire
    pl = viewer.renderer.plotter
    pl.show(interactive_update=True, auto_close=False)
    iren = wire(viewer, pl, rt.stop)
    pad = Gamepad(None if cfg.gamepad == "auto" else cfg.gamepad) if cfg.gamepad != "off" else None
    if pad is not None and pad.present:
        rt.log.info("viewer: gamepad %s", pad.path)
    last = time.monotonic()
    while rt.running and pl.render_window is not None:
        now = _pump(rt, viewer, 5)
        if pad is not None and pad.present:
            pad.apply(viewer, now - last)
        last = now
        viewer.step(now)
        iren.ProcessEvents()
    return 0
