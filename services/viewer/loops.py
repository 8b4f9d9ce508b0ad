"""The viewer's loops: headless screenshot, headless video (:func:`video`), headless frames
(``--frame-log``), interactive window, web page only (``main.py`` picks one). Each pumps the bus into
:class:`~services.viewer.app.Viewer` and steps it; times are ``time.monotonic()`` seconds.
"""
from __future__ import annotations

import time


def pump(rt, viewer, timeout_ms: float) -> float:
    """Hand the viewer the messages waiting, or else wait up to ``timeout_ms`` for some; returns
    the time they were read. Messages already waiting came while the loop was away (rendering):
    they are handed over as having waited up to that long (the jitter buffer leaves their times
    out of its estimate); ones the wait returns with are read as they arrive."""
    t_in = time.monotonic()
    msgs = rt.bus.poll(0)
    waited = t_in - viewer.read_s if msgs and viewer.read_s else 0.0
    if not msgs and timeout_ms > 0:
        msgs = rt.bus.poll(timeout_ms)
    now = viewer.read_s = time.monotonic()
    for m in msgs:
        viewer.handle(m, now, waited)
    return now


def wait_live(rt, viewer, cfg) -> None:
    """Headless: step without rendering until a pose is live (at most ``cfg.wait_s``)."""
    t0 = time.monotonic()
    while rt.running and time.monotonic() - t0 < cfg.wait_s:
        now = pump(rt, viewer, 20)
        viewer.step(now, render=False)
        if viewer.is_live(now):
            return
    if not viewer.is_live(time.monotonic()):
        rt.log.warning("viewer: no live body after %.1f s (%s); rendering anyway", cfg.wait_s,
                       viewer.state.state(time.monotonic()))


def screenshot(rt, viewer, cfg) -> int:
    """One PNG (``cfg.screenshot``) once the body is live."""
    from .video import save_png
    wait_live(rt, viewer, cfg)
    viewer.step(time.monotonic())
    save_png(cfg.screenshot, viewer.renderer.image())
    rt.log.info("viewer: wrote %s (%s)", cfg.screenshot, viewer.state.state(time.monotonic()))
    return 0


def video(rt, viewer, cfg, size) -> int:
    """``cfg.duration`` s of video at ``cfg.video_fps`` to ``cfg.output``, on the video's own clock:
    frame k shows what a viewer with CPU to spare shows at ``t0 + k / video_fps`` (monotonic s;
    ``t0``: when the body went live), the pose the jitter buffer has due then (the buffer keeps
    every frame until its instant: ``main.py`` makes it unbounded for a video), however long this
    machine takes to render it. Ahead of real time the loop waits for that instant, so the frames
    due by then have come; behind it, they are already waiting. A slower machine only takes
    longer (the console says how much); the video never repeats a frame for want of time.
    ``size`` (width, height) px."""
    import sys

    from .video import VideoWriter
    n_total = max(1, int(round(cfg.duration * cfg.video_fps)))
    wait_live(rt, viewer, cfg)
    writer = VideoWriter(cfg.output, cfg.video_fps, size)
    t0 = time.monotonic()
    last_note = t0
    try:
        while rt.running and writer.frames < n_total:
            k = writer.frames
            t_k = t0 + k / cfg.video_fps
            now = pump(rt, viewer, max(0.0, (t_k - time.monotonic()) * 1000))
            if now < t_k:
                continue
            viewer.step(t_k, camera_t=k / cfg.video_fps)  # the pose due at t_k, the camera path on the video's clock
            writer.write(viewer.renderer.image())
            if now - last_note > 2.0:
                last_note = now
                print(f"\rviewer: {writer.frames}/{n_total} frames, {_pace(writer.frames, cfg.video_fps, now - t0)}",
                      end="", file=sys.stderr)
    finally:
        writer.close()
    spent = time.monotonic() - t0
    print(file=sys.stderr)
    first = viewer.first_pose_after_model_s()
    fps = writer.frames / spent if spent > 0 else 0.0
    # the fields are the demo's closing figures (scripts/demo_figures.py reads them)
    rt.log.info("viewer: wrote %s: %d frames at %.0f fps; rendered at %.1f fps (%s); first pose %s after the model",
                cfg.output, writer.frames, cfg.video_fps, fps, _pace(writer.frames, cfg.video_fps, spent),
                "-" if first is None else f"{first:.2f} s",
                extra={"fields": {"frames": writer.frames, "video_fps": cfg.video_fps, "render_fps": round(fps, 2),
                                  "render_s": round(spent, 2),
                                  "first_pose_after_model_s": None if first is None else round(first, 3)}})
    return 0


def _pace(frames: int, fps: float, spent_s: float) -> str:
    """'rendering 2.3x slower than real time' (or 'in real time') for ``frames`` video frames at
    ``fps`` rendered in ``spent_s`` seconds."""
    ratio = spent_s * fps / frames if frames else 0.0
    return f"rendering {ratio:.1f}x slower than real time" if ratio > 1.05 else "rendering in real time"


def interactive(rt, viewer, cfg) -> int:
    """The desktop window until it is closed (its close button, Escape, SIGTERM / SIGINT); the
    controls (``controls.CONTROLS``) and the gamepad drive the navigator. Input events are taken
    just before a step, so the health status (answered while pumping) shows their effect."""
    from .controls import Gamepad, wire
    pl = viewer.renderer.plotter
    pl.show(interactive_update=True, auto_close=False)
    iren = wire(viewer, pl, rt.stop)
    pad = Gamepad(None if cfg.gamepad == "auto" else cfg.gamepad) if cfg.gamepad != "off" else None
    if pad is not None and pad.present:
        rt.log.info("viewer: gamepad %s", pad.path)
    last = time.monotonic()
    while rt.running and pl.render_window is not None:
        iren.ProcessEvents()
        if not rt.running:
            break
        now = time.monotonic()
        if pad is not None and pad.present:
            pad.apply(viewer, now - last)
        last = now
        viewer.step(now)
        pump(rt, viewer, 5)
    return 0


def until_due_ms(viewer, most_ms: float = 20.0) -> float:
    """How long to wait for messages: until the next buffered frame is due, at most ``most_ms``."""
    due = viewer.jitter.next_due_ns()
    return most_ms if due is None else min(most_ms, max(0.0, (due - time.monotonic_ns()) / 1e6))


def serve(rt, viewer) -> int:
    """``--web`` alone: no window and no renderer (the page draws); pump the bus and step the
    viewer (jitter buffer, state, the web bridge) until SIGTERM / SIGINT, waking when the next
    buffered frame is due."""
    import gc
    gc.freeze()  # start-up objects out of the collector's way: shorter pauses per frame (as the probes do)
    while rt.running:
        now = pump(rt, viewer, until_due_ms(viewer))
        viewer.step(now, render=False)
    return 0


def frames(rt, viewer) -> int:
    """``--frame-log`` alone: headless, each pose rendered once as soon as the jitter buffer lets
    it go (and the view every 0.25 s meanwhile), until SIGTERM / SIGINT (bench glass)."""
    import gc
    gc.freeze()
    while rt.running:
        now = pump(rt, viewer, until_due_ms(viewer))
        viewer.step(now, only_changed=True)
    return 0


class FrameLog:
    """``--frame-log FILE``: one JSON line per render that showed a new pose: its ``seq`` and
    sensor ``stamp_ns`` (wall clock), ``recv_wall_ns`` (the bus read it, wall clock),
    ``arrival_s`` / ``applied_s`` / ``shown_s`` (read, out of the jitter buffer, render returned;
    monotonic s), ``shown_wall_ns`` (render returned, wall clock), ``delay_ms`` (the buffer's
    playout delay it was due by), ``scan_id``, and the buffer's ``jitter_ms`` estimate and
    ``unsure`` count then (``jitter``: the viewer's JitterBuffer). Flushed twice a second and on
    close. :meth:`write` is the viewer's ``on_shown``."""

    def __init__(self, path: str, jitter):
        self.f = open(path, "w")
        self.jitter = jitter
        self._flushed = time.monotonic()

    def write(self, frame, shown_s: float, shown_wall_ns: int, scan_id: int | None) -> None:
        """``frame``: the :class:`~services.viewer.frame.SkeletonFrame` shown."""
        import json
        jb = self.jitter
        rec = {"seq": int(frame.seq), "stamp_ns": int(frame.stamp_ns), "recv_wall_ns": frame.recv_wall_ns,
               "arrival_s": frame.arrival_s, "applied_s": frame.applied_s, "shown_s": shown_s,
               "shown_wall_ns": shown_wall_ns, "delay_ms": frame.buffer_delay_ms, "scan_id": scan_id,
               "jitter_ms": round(jb.jitter_ns / 1e6, 3), "unsure": jb.unsure}
        self.f.write(json.dumps(rec) + "\n")
        if shown_s - self._flushed >= 0.5:
            self.f.flush()
            self._flushed = shown_s

    def close(self) -> None:
        self.f.close()
