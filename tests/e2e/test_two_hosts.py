"""The deployment, end to end in containers: sender and receiver as two compose projects, each on
its own Docker network, joined only through the streamer's published ports, with CURVE on.
Run by ``tests/e2e/run.sh`` (CI's container stage) after the images are built; the tests run in
file order on one shared pair of hosts. Artefacts (logs of both sides, a frame of the received
video, the silhouette plot) go to out/e2e/."""
from __future__ import annotations

import json
import re
import time
import urllib.request

import numpy as np
import pytest
import zmq

from compose import ROOT, Project, docker, log, wait_for
from silhouette import read_gray, silhouettes

OUT = ROOT / "out" / "e2e"
SENDER = ["sensor", "segmenter", "rigger", "streamer"]
RECEIVER = ["viewer", "tap"]
TAP_PORT = 19109
# counted from the restarted viewer's first pose: the streamer restarts inside it, and the video
# outlasts even a restart at RESTART_TO_POSE_BOUND_S (the viewer exits when its video ends)
VIDEO_S = 45
MODEL_TIMEOUT_S = 900  # cold: the sensor renders its first pass live (its frame cache is empty)
#: a restarted streamer -> the receiver animating again. A bound, not the target: one run measured
#: 1.9 s, a cold one 4.69 s (against the old 5 s bound), and a busy machine (image builds, other
#: projects) stretches every docker exec the polling makes; the figure itself is printed and goes
#: to the note (README "Deploy on two hosts"), a regression shows there long before this fails.
RESTART_TO_POSE_BOUND_S = 20.0


def keypair() -> tuple[str, str]:
    pub, sec = zmq.curve_keypair()
    return pub.decode(), sec.decode()


def volume_key(project: Project, service: str, name: str) -> str:
    """A key pair made in ``project``'s data volume the README's way (``docker compose run ...
    keys generate``); its Z85 public key (``keys show``), what the other host is given."""
    project.run("run", "--rm", "--no-deps", service, "keys", "generate", "--out", "/data/keys", "--name", name)
    out = project.run("run", "--rm", "--no-deps", service, "keys", "show", f"/data/keys/{name}.key").stdout
    return out.strip().splitlines()[-1].strip()


@pytest.fixture(scope="module")
def hosts():
    OUT.mkdir(parents=True, exist_ok=True)
    tap, intruder = keypair(), keypair()
    sender = Project("bodycast-e2e-sender", ["sender", "record"], {})
    receiver = Project("bodycast-e2e-receiver", ["receiver", "tap"], {
        "BODYCAST_HOST_STREAMER": "host.docker.internal", "BODYCAST_TAP_PORT": str(TAP_PORT),
        "BODYCAST_VIEWER_DURATION": str(VIDEO_S), "BODYCAST_VIEWER_CAMERA": "front", "BODYCAST_VIEWER_HUD": "false"})
    for p in (receiver, sender):
        p.down()
    # CURVE as README "Deploy on two hosts" does it: key files in each host's volume, public keys
    # handed over as Z85 text; the tap's pair is given as Z85 strings in the environment
    streamer_pub = volume_key(sender, "streamer", "streamer")
    viewer_pub = volume_key(receiver, "viewer", "viewer")
    sender.env.update(BODYCAST_STREAMER_CURVE_SECRET="/data/keys/streamer.key_secret",
                      BODYCAST_STREAMER_CURVE_ALLOW=f"{viewer_pub},{tap[0]}")
    receiver.env.update(BODYCAST_VIEWER_CURVE_SECRET="/data/keys/viewer.key_secret", BODYCAST_VIEWER_CURVE_SERVER=streamer_pub,
                        BODYCAST_TAP_CURVE_SECRET=tap[1], BODYCAST_TAP_CURVE_SERVER=streamer_pub)
    h = {"sender": sender, "receiver": receiver, "streamer_pub": streamer_pub, "intruder": intruder, "figures": {}}
    yield h
    for p, side in ((sender, "sender"), (receiver, "receiver")):
        if p.leftovers():  # a test failed before the teardown test: keep what happened
            p.logs(OUT / f"compose-{side}.log")
            p.down()
    log("figures: " + ", ".join(f"{k} {v}" for k, v in h["figures"].items()))


def applied(receiver: Project) -> int:
    st = receiver.status("viewer")
    return st.get("frames_applied", -1) if st.get("state") == "live" else -1


def animating(receiver: Project, since: int = -1, timeout_s: float = 60, every_s: float = 0.2) -> int:
    """Wait until the viewer is live and applies poses beyond ``since``; its frames_applied."""
    def check():
        a = applied(receiver)
        return a if a > max(since, 0) else 0
    return wait_for("the viewer to animate", check, timeout_s, every_s, on_timeout=lambda: str(receiver.status("viewer")))


def test_sender_services_become_healthy(hosts):
    s = hosts["sender"]
    t0 = time.monotonic()
    s.up()
    for svc in SENDER:
        wait_for(f"sender {svc} healthy", lambda: s.health(svc) == "healthy", 180,
                 on_timeout=lambda: docker("logs", "--tail", "20", s.container(svc), check=False).stderr)
    hosts["figures"]["sender_healthy_s"] = round(time.monotonic() - t0, 1)


def test_sender_builds_and_publishes_the_model(hosts):
    s = hosts["sender"]
    t0 = time.monotonic()
    last = [0.0]

    def published():
        st = s.status("streamer")
        sent = st.get("published", {}).get("net.scan", {}).get("sent", 0)
        if time.monotonic() - last[0] > 30:
            last[0] = time.monotonic()
            se = s.status("sensor")
            log(f"waiting for the model: sensor {se.get('frames')} frames, pass {se.get('passes')}, "
                f"cache {'used' if se.get('from_cache') else 'being filled'}")
        return sent
    wait_for("net.scan at the streamer", published, MODEL_TIMEOUT_S, 2)
    hosts["figures"]["model_s"] = round(time.monotonic() - t0, 1)
    time.sleep(2)
    s.run("stop", "record")  # SIGTERM: the file is finished (summary, footer); the session holds a scan


def test_the_record_profile_wrote_the_session_into_the_volume(hosts):
    s = hosts["sender"]
    names = s.run("run", "--rm", "--no-deps", "--entrypoint", "ls", "record", "/data/recordings").stdout.split()
    assert len(names) == 1 and re.fullmatch(r"session-\d{8}-\d{6}\.mcap", names[0]), names
    info = json.loads(s.run("run", "--rm", "--no-deps", "record", "info", f"/data/recordings/{names[0]}", "--json").stdout)
    assert info["truncated"] is False
    counts = {t: v["messages"] for t, v in info["topics"].items()}
    assert counts.get("sensor.depth", 0) > 30 and counts.get("sensor.bodies", 0) > 30, counts
    (OUT / "recordings").mkdir(exist_ok=True)
    docker("cp", f"{s.container('record')}:/data/recordings/{names[0]}", str(OUT / "recordings" / "session.mcap"))
    hosts["figures"]["recorded_MB"] = round((OUT / "recordings" / "session.mcap").stat().st_size / 1e6, 1)


def test_receiver_animates_the_body_and_every_service_is_healthy(hosts):
    r, s = hosts["receiver"], hosts["sender"]
    t0 = time.monotonic()
    r.up()
    n = animating(r, timeout_s=120)
    hosts["figures"]["receiver_first_pose_s"] = round(time.monotonic() - t0, 1)
    animating(r, since=n)
    for p, names in ((s, SENDER), (r, RECEIVER)):
        for svc in names:
            wait_for(f"{p.name} {svc} healthy", lambda: p.health(svc) == "healthy", 60)
    assert r.status("viewer")["scan_id"]


def test_the_hosts_meet_only_at_the_published_ports(hosts):
    """From the receiver's network the sender's rigger (scan.body, port 5621, not published) is
    unreachable, while the streamer's published port answers at the Docker host."""
    s, r = hosts["sender"], hosts["receiver"]
    rigger_ip = docker("inspect", "-f", "{{range .NetworkSettings.Networks}}{{.IPAddress}}{{end}}",
                       s.container("rigger")).stdout.strip()
    probe = ("import socket, sys\nfor host, port in zip(sys.argv[1::2], sys.argv[2::2]):\n s = socket.socket(); s.settimeout(3)\n"
             " try: s.connect((host, int(port))); print(host, 'open')\n except OSError as e: print(host, 'closed', type(e).__name__)\n")
    r_ = docker("run", "--rm", "--network", r.network(), "--add-host", "host.docker.internal:host-gateway",
                "--entrypoint", "python3", "bodycast-core:latest", "-c", probe, rigger_ip, "5621",
                "host.docker.internal", "5631", timeout=60)
    lines = dict(line.split(" ", 1) for line in r_.stdout.strip().splitlines())
    assert lines[rigger_ip].startswith("closed"), r_.stdout
    assert lines["host.docker.internal"] == "open", r_.stdout
    assert r.network() != s.network()


def metric(text: str, name: str, topic: str) -> float:
    m = re.search(rf'^{name}\{{topic="{re.escape(topic)}"\}} ([0-9.e+]+)$', text, re.M)
    return float(m.group(1)) if m else 0.0


def test_the_tap_reports_the_bandwidth_of_both_net_topics(hosts):
    def scrape():
        return urllib.request.urlopen(f"http://127.0.0.1:{TAP_PORT}/metrics", timeout=5).read().decode()
    a = scrape()
    time.sleep(3)
    b = scrape()
    scan = metric(b, "bodycast_topic_bytes_total", "net.scan")
    sk = metric(b, "bodycast_topic_bytes_total", "net.skeleton") - metric(a, "bodycast_topic_bytes_total", "net.skeleton")
    hosts["figures"]["tap_net_scan_bytes"] = int(scan)
    hosts["figures"]["tap_net_skeleton_bytes_per_s"] = int(sk / 3)
    assert scan > 50_000, "the tap saw no body model on net.scan"
    assert sk > 0, "the tap saw no skeleton frames over 3 s"


def test_a_receiver_without_the_allowed_key_gets_nothing(hosts):
    s, r = hosts["sender"], hosts["receiver"]
    before = s.status("streamer").get("curve_refusals", 0)
    res = docker("run", "--rm", "--network", r.network(), "--add-host", "host.docker.internal:host-gateway",
                 "-e", "BODYCAST_HOST_STREAMER=host.docker.internal",
                 "-e", f"BODYCAST_RECORD_CURVE_SECRET={hosts['intruder'][1]}",
                 "-e", f"BODYCAST_RECORD_CURVE_SERVER={hosts['streamer_pub']}",
                 "bodycast-core:latest", "record", "-o", "/tmp/intruder.mcap", "--topics", "net.scan", "net.skeleton",
                 "--duration", "6", timeout=90)
    assert "record: 0 messages" in res.stderr, res.stderr[-800:]
    assert s.status("streamer").get("curve_refusals", 0) > before


def test_a_restarted_receiver_gets_the_latched_model_and_animates(hosts):
    r = hosts["receiver"]
    scan = r.status("viewer")["scan_id"]
    docker("restart", "-t", "5", r.container("viewer"))
    t0 = time.monotonic()
    n = animating(r, timeout_s=90, every_s=0.3)
    hosts["figures"]["receiver_restart_to_pose_s"] = round(time.monotonic() - t0, 2)
    log(f"receiver restart -> animating in {hosts['figures']['receiver_restart_to_pose_s']} s")
    animating(r, since=n)
    assert r.status("viewer")["scan_id"] == scan


def test_the_receiver_animates_again_after_the_streamer_restarts(hosts):
    s, r = hosts["sender"], hosts["receiver"]
    n = animating(r)
    docker("restart", "-t", "5", s.container("streamer"))
    t0 = time.monotonic()
    animating(r, since=n + 1, timeout_s=RESTART_TO_POSE_BOUND_S + 30, every_s=0.1)
    dt = time.monotonic() - t0
    hosts["figures"]["streamer_restart_to_pose_s"] = round(dt, 2)
    log(f"streamer restart -> the receiver animating again in {dt:.2f} s (bound {RESTART_TO_POSE_BOUND_S:.0f} s)")
    assert dt <= RESTART_TO_POSE_BOUND_S, f"the receiver animated again {dt:.1f} s after the streamer came back"


def test_the_received_video_shows_the_moving_person(hosts):
    r = hosts["receiver"]
    c = r.container("viewer")
    wait_for("the viewer to finish its video", lambda: r.health("viewer") == "exited", VIDEO_S + 120, 2)
    assert docker("inspect", "-f", "{{.State.ExitCode}}", c).stdout.strip() == "0"
    video = OUT / "received.mp4"
    docker("cp", f"{c}:/data/received.mp4", str(video))
    frames = read_gray(str(video))
    assert len(frames) >= VIDEO_S * 30 // 3 * 0.9, f"{len(frames)} frames sampled"
    sil = silhouettes(frames)
    save_pictures(video, sil)
    body = (sil.area > 0.003) & (sil.area < 0.5)
    hosts["figures"]["video_frames_with_body"] = f"{body.mean():.0%}"
    hosts["figures"]["silhouette_change_median"] = f"{np.median(sil.change):.2%}"
    assert body.mean() > 0.8, f"a silhouette in only {body.mean():.0%} of the frames"
    assert np.median(sil.change) > 0.0005, "the silhouette does not move"
    xs = sil.centroid[body, 0]
    assert np.nanmax(xs) - np.nanmin(xs) > 2, "the silhouette never moves across the frame"


def save_pictures(video, sil) -> None:
    import av
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    with av.open(str(video)) as c:
        for i, f in enumerate(c.decode(c.streams.video[0])):
            if i == 150:
                f.to_image().save(OUT / "received-frame.png")
                break
    fig, ax = plt.subplots(figsize=(7, 3))
    t = np.arange(len(sil.area)) * 3 / 30
    ax.plot(t, sil.area * 100, label="silhouette, % of frame")
    ax.plot(t[10:], sil.change * 100, label="changed over 1 s, % of frame")
    ax.set_xlabel("video time, s"), ax.legend(), fig.tight_layout()
    fig.savefig(OUT / "received-silhouette.png", dpi=100)
    plt.close(fig)


def test_teardown_leaves_no_container_network_or_volume(hosts):
    for p in (hosts["receiver"], hosts["sender"]):
        p.logs(OUT / f"compose-{p.name.rsplit('-', 1)[1]}.log")
        p.down()
        assert p.leftovers() == [], p.leftovers()


def test_the_replay_profile_builds_the_model_from_the_recording(hosts):
    """A third project (its own volume) replays the recorded session instead of a sensor."""
    p = Project("bodycast-e2e-replay", ["replay"], {"BODYCAST_REPLAY_FILE": "/data/recordings/session.mcap",
                                                    "BODYCAST_REPLAY_LOOP": "false"})
    p.down()
    try:
        p.run("up", "--no-start")
        docker("cp", str(OUT / "recordings"), f"{p.container('segmenter')}:/data/")
        t0 = time.monotonic()
        p.up()
        wait_for("net.scan from the replayed session",
                 lambda: p.status("streamer").get("published", {}).get("net.scan", {}).get("sent", 0), 240, 2,
                 on_timeout=lambda: str(p.status("replay")))
        hosts["figures"]["replay_model_s"] = round(time.monotonic() - t0, 1)
    finally:
        p.logs(OUT / "compose-replay.log")
        p.down()
    assert p.leftovers() == []


def test_a_plain_up_on_one_host_runs_the_whole_pipeline(hosts):
    """No flags and no COMPOSE_PROFILES: the committed .env's profiles (sender, receiver, web), here
    with docker-compose 1.29 where it is installed (the two hosts above used the v2 plugin)."""
    import shutil
    cmd = ["docker-compose"] if shutil.which("docker-compose") else None
    p = Project("bodycast-e2e-onehost", None, {}, cmd=cmd)
    p.down()
    try:
        t0 = time.monotonic()
        p.up()
        animating(p, timeout_s=MODEL_TIMEOUT_S)
        hosts["figures"]["one_host_first_pose_s"] = round(time.monotonic() - t0, 1)
        page = urllib.request.urlopen("http://127.0.0.1:8090/", timeout=10).read().decode()
        assert "<html" in page.lower()
        for svc in [*SENDER, "viewer", "viewer-web"]:
            wait_for(f"{svc} healthy", lambda: p.health(svc) == "healthy", 60)
    finally:
        p.logs(OUT / "compose-onehost.log")
        p.down()
    assert p.leftovers() == []


def test_the_pose_profile_gives_the_skeleton_from_colour_and_depth(hosts):
    """#13's compose option: the sensor without its own skeleton, the pose service (device image,
    numpy < 2, mediapipe) standing in on sensor.bodies: the model is built and skeleton frames flow."""
    p = Project("bodycast-e2e-pose", ["sender", "pose"], {"BODYCAST_SENSOR_BODIES": "false"})
    p.down()
    try:
        t0 = time.monotonic()
        p.up()

        def model_and_frames():
            pub = p.status("streamer").get("published", {})
            return pub.get("net.scan", {}).get("sent", 0) and pub.get("net.skeleton", {}).get("sent", 0) > 30
        wait_for("a model and skeleton frames from the pose path", model_and_frames, MODEL_TIMEOUT_S, 2,
                 on_timeout=lambda: str(p.status("pose", "pose")))
        hosts["figures"]["pose_path_model_s"] = round(time.monotonic() - t0, 1)
        st = p.status("pose", "pose")
        assert st["published"]["sensor.bodies"]["sent"] > 30 and st["bodies"] > 0, st
        assert p.status("sensor").get("published", {}).get("sensor.bodies") is None  # the sensor sent none
        for svc in [*SENDER, "pose"]:
            wait_for(f"{svc} healthy", lambda: p.health(svc) == "healthy", 60)
    finally:
        p.logs(OUT / "compose-pose.log")
        p.down()
    assert p.leftovers() == []
