"""bodycast viewer: entry point (reads config, wires the bus, loops). Work lives in sibling modules:
loops.py (screenshot, video, window, web page only), app.py (one display step), intake.py
(messages in), scene.py (what is drawn), frame.py (the skeleton frame), states.py, jitter.py,
animate.py (skinning), room.py, render.py, room_cache.py, hud.py, controls.py, video.py, web/
(the WebXR page: --web PORT)."""
from __future__ import annotations

import time

from bodycast.config import add_flags, load

from .settings import SETTINGS, parse_size
from .web.start import start_web

DESCRIPTION = """Animate the received body in a 3D room: on a desktop window, or headless to a video
(--output demo.mp4 / .gif) or one screenshot (--screenshot shot.png).

Input: net.scan + net.skeleton from the streamer (default), or with --direct / --input local
scan.body + sensor.bodies straight from the rigger and the sensor. Controls: see
services/viewer/README.md (w/a/s/d walk, arrows turn, q/e orbit, r reset, h HUD, l LBS/DQS,
? help, Escape quit). --camera orbit (the default for --output) swings once around the person.
--web PORT serves the same room as a web page (WebXR on a headset; see the README's "Watch in VR")."""


def add_arguments(p):
    add_flags(p, SETTINGS)
    p.add_argument("--direct", action="store_true", help="same as --input local (no streamer needed)")


def run(args) -> int:
    cfg = load(SETTINGS, args)
    if getattr(args, "direct", False):
        cfg.input = "local"
    web = start_web(cfg)  # first: a taken port fails before anything else starts
    try:
        return _run(cfg, web)
    finally:
        if web is not None:
            web.close()


def _run(cfg, web) -> int:
    from bodycast.service import Runtime

    from . import camera_path, loops
    from .animate import single_thread_blas
    from .app import Viewer
    from .intake import LOCAL_TOPICS, NET_TOPICS
    from .jitter import JitterBuffer

    single_thread_blas()  # tiny per-frame products: BLAS threads only cost (see animate.py)
    size = parse_size(cfg.size)
    headless = bool(cfg.output or cfg.screenshot or cfg.frame_log)
    video = bool(cfg.output) and not cfg.screenshot  # (a screenshot wins when both are given)
    # a video plays every frame at its own instant, however far behind real time it renders: no bound
    jitter = JitterBuffer(cfg.jitter_ms, cfg.jitter_floor_ms, cfg.jitter_percentile, cfg.jitter_margin_ms,
                          max_frames=None if video else 64)
    web_only = web is not None and not headless  # the page renders: no window, no offscreen renderer
    if web_only:
        renderer = None
    else:
        from .render import Renderer
        renderer = Renderer(size, off_screen=headless, compare=cfg.compare, hud=cfg.hud)
    camera = camera_path.resolve(cfg.camera, headless_video=video)
    frame_log = loops.FrameLog(cfg.frame_log, jitter) if cfg.frame_log else None
    viewer = None

    def status():
        now = time.monotonic()
        if viewer is None:
            return {"state": "starting"}
        # the stream (state, stream_fps, stream_age_s) apart from the render loop (poses_per_s, render_fps)
        return {**viewer.state.health(now), "scan_id": viewer.state.scan_id, "render_fps": viewer.hud.fps(now),
                "bad_messages": {f"{t}:{r}": n for (t, r), n in viewer.state.bad_counts.items()},
                "jitter_dropped": dict(viewer.jitter.dropped), "jitter": viewer.jitter.status(),
                "keyframe_requests": viewer.keyframe_requests,
                "latency_ms": viewer.hud.parts_ms(), "skinning": viewer.method, **viewer.view_status(),
                **({"web": web.stats()} if web is not None else {})}

    import zmq

    from bodycast import curve
    from bodycast.bus import link_hook, receiver_hook, request_keyframe
    curve_hook, _ = curve.from_config(cfg, zmq.Context.instance(), "viewer", "client")
    link = link_hook(curve_hook, cfg.reconnect_ms) if cfg.reconnect_ms > 0 else curve_hook
    net = cfg.input == "net"
    rt = Runtime("viewer", cfg, hook=receiver_hook(link) if net else curve_hook, status=status)
    topics = NET_TOPICS if net else LOCAL_TOPICS
    for t in topics:  # net.skeleton over both TCP paths: the bus drops 2nd copies
        rt.bus.subscribe(t, **({"two_paths": cfg.skeleton_two_paths} if t == "net.skeleton" else {}))
    if cfg.compare:
        rt.bus.subscribe("scan.view", latest_only=True)
    bridge = None
    if web is not None:
        from .web.bridge import WebBridge
        bridge = WebBridge(web)
        rt.log.info("viewer: web page at %s%s; the page skins on its GPU (LBS)", web.url().split("?")[0],
                    ", token required" if web.token else "")
        if not web.token and web.bind not in ("127.0.0.1", "::1", "localhost"):
            rt.log.warning("viewer: the web page is open to the network on %s without a token (--web-token)", web.bind)
    viewer = Viewer(renderer, method=cfg.skinning, pause_after_s=cfg.pause_after_s, swap_s=cfg.swap_s, hud=cfg.hud,
                    camera=camera_path.for_video(camera, cfg.duration) if video else camera_path.CameraPath(camera),
                    jitter=jitter, bus_drops=rt.bus.drops.total, web=bridge,
                    request_keyframe=(lambda: request_keyframe(rt.bus.subs["net.skeleton"])) if net else None,
                    on_shown=frame_log.write if frame_log is not None else None)
    rt.log.info("viewer: input %s (%s), skinning %s, %s", cfg.input, ", ".join(topics), cfg.skinning,
                "web page only" if web_only else "headless" if headless else "window")
    try:
        if cfg.screenshot:
            return loops.screenshot(rt, viewer, cfg)
        if cfg.output:
            return loops.video(rt, viewer, cfg, size)
        if web_only:
            return loops.serve(rt, viewer)
        if cfg.frame_log:
            return loops.frames(rt, viewer)
        return loops.interactive(rt, viewer, cfg)
    finally:
        if frame_log is not None:
            frame_log.close()
        if renderer is not None:
            renderer.close()
        rt.close()
