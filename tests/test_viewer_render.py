"""Rendering: a headless screenshot of a known pose against the synthetic sensor's ground-truth
body mask (IoU), the room view, compare mode."""
from types import SimpleNamespace

import numpy as np
import pytest

from bodycast.mesh import vertex_normals
from services.viewer.app import Viewer
from bodycast.demo_person import body_model as makehuman_model
from services.viewer.render import Renderer


def _msg(topic, fields, stamp_ns=0, seq=0):
    return SimpleNamespace(topic=topic, fields=fields, header={"stamp_ns": stamp_ns, "seq": seq}, nbytes=100,
                           recv_wall_ns=0)


@pytest.fixture(scope="module")
def synthetic():
    from services.sensor.synthetic import SyntheticSource
    src = SyntheticSource(session="quick", imperfections=False, truth=True, gait="procedural")
    return src, {k: src.frame(k, truth_faces=True) for k in (15, 60, 105)}


@pytest.fixture(scope="module")
def model():
    return makehuman_model()


def _silhouette(actor):
    p = actor.actor.GetProperty()
    p.LightingOff()
    p.SetColor(1.0, 1.0, 1.0)
    actor.actor.SetTexture(None)


def _iou(a, b):
    return (a & b).sum() / (a | b).sum()


def test_screenshot_of_a_known_pose_matches_the_sensor_mask(synthetic, model):
    src, frames = synthetic
    cal = src.calibration
    r = Renderer((cal.depth.width_px, cal.depth.height_px), hud=False, background=(0, 0, 0))
    r.camera_override = True  # look through the depth camera, not the room navigator
    viewer = Viewer(r, jitter_ms=0, room=False, hud=False)
    viewer.handle(_msg("scan.body", model.to_msg()), 0.0)
    # the camera model itself: the truth mesh rendered with the sensor's intrinsics gives its mask
    k0 = 15
    truth_model = type(model)(**{**model.__dict__, "scan_id": 99, "vertices_m": frames[k0].truth["vertices_m"],
                                 "faces": src.faces, "uv": None, "texture_jpeg": b"", "normals": None})
    a = r.set_person(truth_model, truth_model.vertices_m,
                     vertex_normals(truth_model.vertices_m, truth_model.faces).astype(np.float32))
    _silhouette(a)
    r.set_intrinsics_camera(cal.depth)
    r.render()
    gt = frames[k0].body_index == 0
    assert _iou(r.image(mirror=True).max(2) > 128, gt) > 0.99
    r.remove_person(99)
    ious = []
    for k, f in frames.items():
        viewer.handle(_msg("sensor.bodies", {"bodies": f.bodies}, f.stamp_ns + 1, k), 1.0 + k)
        viewer.step(1.0 + k)  # applies the frame, skins, renders
        assert viewer.state.frame.seq == k
        _silhouette(viewer.scene.people[model.scan_id])
        r.set_intrinsics_camera(cal.depth)
        r.render()
        mask = r.image(mirror=True).max(2) > 128
        gt = f.body_index == 0
        assert gt.sum() > 5000
        iou = _iou(mask, gt)
        assert iou >= 0.9, (k, iou)
        ious.append(iou)
    r.close()


def test_room_view_shows_the_person_and_texts(model):
    r = Renderer((640, 360))
    viewer = Viewer(r)
    img0 = None
    viewer.step(0.0)
    img0 = r.image()
    viewer.handle(_msg("scan.body", model.to_msg()), 0.1)
    viewer.step(0.2)
    img1 = r.image()
    assert img1.shape == (360, 640, 3)
    # the person stands in the middle of the view: the centre column changes once the model is in
    diff = np.abs(img1.astype(int) - img0).max(2) > 30
    cols = np.flatnonzero(diff[60:300].any(0))
    assert diff[60:300].sum() > 3000 and 240 < np.median(cols) < 400
    # floor and walls are drawn (not the background colour)
    bg = np.array([0.16, 0.17, 0.2]) * 255
    assert (np.abs(img1[-20:].astype(float) - bg).max(2) > 20).mean() > 0.9
    r.close()


def test_compare_mode_draws_raw_mesh_and_model_side_by_side(synthetic, model):
    src, frames = synthetic
    f = frames[15]
    r = Renderer((640, 320), compare=True)
    viewer = Viewer(r, jitter_ms=0)
    viewer.step(0.0)
    empty = r.image()
    viewer.handle(_msg("scan.body", model.to_msg()), 0.1)
    v = f.truth["vertices_m"]
    front = vertex_normals(v, src.faces)[:, 2] < 0.2  # a one-view surface: what the sensor sees
    keep = front[src.faces].all(1)
    view = {"mesh": {"vertices_m": v, "faces": src.faces[keep].astype(np.int32)}}
    viewer.handle(_msg("scan.view", {"view": view, "scan_pose": False}), 0.2)
    viewer.handle(_msg("sensor.bodies", {"bodies": f.bodies}, f.stamp_ns + 1), 0.3)
    viewer.step(0.4)
    img = r.image()
    d = np.abs(img.astype(int) - empty).max(2) > 30
    left, right = d[:, :320], d[:, 320:]
    assert left.sum() > 1500 and right.sum() > 1500
    assert viewer.state.bad_total == 0
    r.close()


def test_new_scan_cross_fades_in_the_scene(model, tmp_path):
    from dataclasses import replace

    from services.viewer.video import VideoWriter, read_video
    r = Renderer((320, 180), hud=False)
    viewer = Viewer(r, swap_s=1.0)
    viewer.handle(_msg("scan.body", model.to_msg()), 0.0)
    viewer.step(0.1)
    m2 = replace(model, scan_id=model.scan_id + 1, vertices_m=model.vertices_m + np.float32([0.3, 0, 0]))
    viewer.handle(_msg("scan.body", m2.to_msg()), 1.0)
    frames = []
    for t in (1.0, 1.25, 1.5, 1.75, 2.1):
        viewer.step(t)
        frames.append(r.image())
        shown = viewer.scene.people
        if t < 2.0:
            a_old, a_new = shown[model.scan_id]._opacity, shown[m2.scan_id]._opacity
            assert a_old + a_new == pytest.approx(1.0)
    assert list(viewer.scene.people) == [m2.scan_id]  # the old model is gone after the fade
    assert np.abs(frames[0].astype(int) - frames[-1]).max() > 50
    for name in ("swap.mp4", "swap.gif"):  # the headless writers take these frames
        with VideoWriter(tmp_path / name, 10, (320, 180)) as w:
            for f in frames:
                w.write(f)
        n, mid, _ = read_video(tmp_path / name)
        assert n == len(frames) and mid.std() > 5
    r.close()


def test_a_model_wound_the_other_way_is_not_drawn_inside_out(model):
    from dataclasses import replace
    flipped = replace(model, faces=np.ascontiguousarray(model.faces[:, ::-1]))
    imgs = []
    for m in (model, flipped):
        r = Renderer((320, 180), hud=False)
        viewer = Viewer(r, hud=False)
        viewer.handle(_msg("scan.body", m.to_msg()), 0.0)
        viewer.step(0.1)
        imgs.append(r.image().astype(int))
        r.close()
    assert np.abs(imgs[0] - imgs[1]).mean() < 1.0


def test_headless_frames_render_each_pose_once_and_log_it(synthetic, model, tmp_path):
    """``--frame-log``: each new pose is rendered once (``only_changed``) and logged with the
    times of its parts, in order; a step with nothing new renders nothing."""
    import json

    from services.viewer.jitter import JitterBuffer
    from services.viewer.loops import FrameLog
    src, frames = synthetic
    r = Renderer((160, 90))
    jitter = JitterBuffer(0.0)
    log = FrameLog(str(tmp_path / "frames.jsonl"), jitter)
    viewer = Viewer(r, jitter=jitter, on_shown=log.write)
    renders = []
    render = r.render
    r.render = lambda: (renders.append(1), render())
    viewer.handle(_msg("scan.body", model.to_msg()), 0.0)
    viewer.step(0.0, only_changed=True)  # the model in its bind pose: drawn, but no pose to log
    n0 = len(renders)
    for i, (k, f) in enumerate(sorted(frames.items())):
        t = 1.0 + i / 30
        viewer.handle(_msg("sensor.bodies", {"bodies": f.bodies}, f.stamp_ns + 1, k), t)
        viewer.step(t, only_changed=True)
        viewer.step(t + 0.01, only_changed=True)  # nothing new: nothing drawn
    assert len(renders) - n0 == len(frames)
    log.close()
    recs = [json.loads(line) for line in (tmp_path / "frames.jsonl").read_text().splitlines()]
    assert [x["seq"] for x in recs] == sorted(frames) and {x["scan_id"] for x in recs} == {model.scan_id}
    for x in recs:
        assert x["arrival_s"] <= x["applied_s"] <= x["shown_s"] and x["delay_ms"] == 0.0
    assert viewer.hud.parts_ms()["render"] > 0 and viewer.hud.parts_ms()["buffer"] == 0.0
    r.close()


def test_the_cached_room_gives_the_picture_of_a_full_render(model):
    """The room drawn once and copied under each frame (room_cache) against the same scene drawn
    whole each time: the same pixels with the person moving (no trail of the last frame), after
    the camera moves (the room drawn again), and after the window's room changes."""
    from services.viewer.room import Navigator, Room
    from services.viewer.animate import Skinner
    sk = Skinner(model)
    room = Room.around(model.vertices_m)
    rs = [Renderer((480, 270), room=room, cache_room=c) for c in (True, False)]
    try:
        actors = [r.set_person(model, *sk.pose(model.joints_m)) for r in rs]
        for r in rs:
            r.set_texts("", ["render 30 fps (dqs)", "frames lost 0"])
        nav = Navigator(room, target=model.joints_m[0])

        def frame(shift_m, nav):
            imgs, modes = [], []
            for r, a in zip(rs, actors):
                pts, nrm = a.buffers()
                v, n = sk.pose(model.joints_m + np.float32(shift_m))
                pts[:], nrm[:] = v, n
                a.modified()
                r.set_camera(*nav.camera())
                modes.append(r.render())
                imgs.append(r.image().astype(int))
            return modes[0], imgs

        def same(imgs):
            return (np.abs(imgs[0] - imgs[1]).max(2) > 8).mean()

        frame((0, 0, 0), nav)
        for k, shift in enumerate(([0.3, 0, 0], [-0.3, 0, 0.2], [0.1, 0.05, 0])):
            mode, imgs = frame(shift, nav)
            assert mode == "cached" and same(imgs) < 0.001, (k, same(imgs))
        assert rs[0].room_cache.captures == 1
        nav.orbit(0.6)  # the camera moves: drawn whole, then the room is captured again
        mode, imgs = frame([0.2, 0, 0], nav)
        assert mode == "full" and same(imgs) < 0.001
        mode, imgs = frame([0.25, 0, 0], nav)
        assert mode == "cached" and same(imgs) < 0.001 and rs[0].room_cache.captures == 2
        for r in rs:
            r.set_room(Room.around(model.vertices_m + np.float32([0.8, 0, 0])))
        frame([0.25, 0, 0], nav)
        mode, imgs = frame([0.3, 0, 0], nav)
        assert mode == "cached" and same(imgs) < 0.001 and rs[0].room_cache.captures == 3
        # and the person is in the picture at all (not only the room)
        bare = rs[1]
        actors[1].actor.VisibilityOff()
        bare.render()
        assert (np.abs(bare.image().astype(int) - imgs[0]).max(2) > 30).mean() > 0.02
    finally:
        for r in rs:
            r.close()
