"""The viewer's settings (``bodycast config viewer`` prints them; the README holds the table) and the
parsing of the ones that need more than a type."""
from __future__ import annotations

from bodycast.config import COMMON, Setting, scoped
from bodycast.curve import client_settings

from .camera_path import MODES as CAMERA_MODES

SETTINGS = [
    *COMMON,
    *scoped("viewer", [
        Setting("input", "net", "net: net.scan + net.skeleton (streamer); local: scan.body + sensor.bodies",
                choices=("net", "local")),
        Setting("skinning", "dqs", "dqs (dual quaternion) or lbs (linear blend); cages models always use rigid LBS",
                choices=("dqs", "lbs")),
        Setting("output", "", "headless: write the view to this .mp4 or .gif, then exit"),
        Setting("duration", 10.0, "seconds of video written by --output", float),
        Setting("video_fps", 30.0, "frame rate of the --output video", float),
        Setting("size", "1280x720", "window / video size, WxH pixels"),
        Setting("frame_log", "", "write one JSON line per rendered pose to this file (seq, sensor stamp, arrival, "
                "applied, rendered); alone (no --output, --screenshot) it renders headless, each pose once as soon "
                "as it is due, until SIGTERM (bodycast bench glass)"),
        Setting("screenshot", "", "headless: save one PNG once the body is live (or after wait_s), then exit"),
        Setting("wait_s", 10.0, "headless: longest wait for a live body before recording starts anyway", float),
        Setting("camera", "auto", "front: stay in front of the person (you move it); follow: ride along as they "
                "walk; orbit: once around them (front, left, back, right), then in front; auto: orbit for "
                "--output, front otherwise", choices=("auto", *CAMERA_MODES)),
        Setting("compare", False, "side by side: live raw mesh (scan.view) and the animated model, one camera", bool),
        Setting("hud", True, "show the HUD (fps, latency, kbit/s, frames lost, scan); key h toggles", bool),
        Setting("jitter_ms", 50.0, "jitter buffer ceiling: frames play at sensor timing at most this long after the "
                "fastest recent arrival, ms (0: as soon as they arrive)", float),
        Setting("jitter_floor_ms", 0.0, "jitter buffer floor: the playout delay never goes below this, ms "
                "(= jitter_ms: a fixed delay)", float),
        Setting("jitter_percentile", 95.0, "the playout delay follows this percentile of the arrival jitter over "
                "the last 2 s (plus jitter_margin_ms)", float),
        Setting("jitter_margin_ms", 2.0, "added to the jitter percentile to make the playout delay, ms", float),
        Setting("pause_after_s", 0.5, "no skeleton frame for this long: 'stream paused', last pose held", float),
        Setting("swap_s", 0.8, "cross-fade time when a new scan id arrives", float),
        Setting("gamepad", "auto", "joystick: auto (first /dev/input/js*), a device path, or off"),
        Setting("reconnect_ms", 1000, "net.* connections: a streamer silent this long is dropped and reconnected "
                "(ZMTP heartbeats; retries every 100 ms), ms; 0 = libzmq's defaults (TCP back-off: seconds)", int),
        Setting("skeleton_two_paths", True, "connect net.skeleton over both TCP paths the streamer binds (first copy wins)", bool),
        *client_settings("this viewer"),
        Setting("web", 0, "serve the WebXR page and its pose WebSocket on this TCP port (0 = off); without --output "
                "or --screenshot the viewer then opens no window", int),
        Setting("web_bind", "127.0.0.1", "address the web page binds on (0.0.0.0: every interface; set web_token then)"),
        Setting("web_token", "", "a browser must present this token (?token= once, then a cookie); empty = none"),
        Setting("web_tls", False, "serve the page over HTTPS / WSS (WebXR on a headset needs a secure context)", bool),
        Setting("web_tls_dir", "out/keys/web-tls", "cert.pem + key.pem for web_tls; a self-signed pair is made "
                "there when missing"),
        Setting("web_names", "", "more names / addresses of this host, comma separated: for the self-signed "
                "certificate, and host names the page may be opened by (e.g. the receiver's LAN name)"),
    ]),
]


def parse_size(s: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in str(s).lower().split("x"))
    except ValueError:
        raise SystemExit(f"bodycast viewer: --size {s!r}: expected WxH, e.g. 1280x720") from None
    if not (16 <= w <= 7680 and 16 <= h <= 4320):
        raise SystemExit(f"bodycast viewer: --size {s!r} out of range")
    return w, h
