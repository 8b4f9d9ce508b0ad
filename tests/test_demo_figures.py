"""scripts/demo_figures.py: the demo's closing figures from its logs and its real video file."""
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import demo_figures  # noqa: E402

from services.viewer.video import VideoWriter  # noqa: E402


def _video(path: Path, pictures: list[int], size=(160, 96)) -> None:
    """An MP4 whose k-th frame is a white square at x = pictures[k] px on grey."""
    w = VideoWriter(path, 30.0, size)
    for x in pictures:
        img = np.full((size[1], size[0], 3), 60, np.uint8)
        img[30:60, x:x + 30] = 255
        w.write(img)
    w.close()


def test_repeated_frames_are_counted_from_the_encoded_video(tmp_path):
    # 3 moves, then the same picture 4 more times (a slideshow), then 2 moves
    _video(tmp_path / "demo.mp4", [10, 20, 30, 30, 30, 30, 30, 40, 50])
    v = demo_figures.still_frames(tmp_path / "demo.mp4")
    assert v == {"frames": 9, "repeated_frames": 4, "longest_repeat_run": 4}


def test_phases_milestones_and_stills(tmp_path):
    logs = tmp_path / "logs"
    logs.mkdir()
    (logs / "phases.tsv").write_text("set-up\t100.0\nsession\t104.5\nend\t130.0\n")
    (logs / "segmenter.log").write_text(json.dumps({"ts": 200.0, "msg": "published scan.capture"}) + "\n")
    (logs / "rigger.log").write_text("not json\n" + json.dumps(
        {"ts": 202.5, "msg": "scan.body published", "timings_s": {"total": 2.1}}) + "\n")
    (logs / "viewer.log").write_text("\n".join(json.dumps(r) for r in [
        {"ts": 202.7, "msg": "body model 3 received"}, {"ts": 203.0, "msg": "first animated pose of body model 3"},
        {"ts": 230.0, "msg": "viewer: wrote out/demo.mp4: 9 frames", "frames": 9, "render_fps": 12.5}]) + "\n")
    _video(tmp_path / "demo.mp4", list(range(0, 90, 10)))
    d = demo_figures.figures(tmp_path)
    assert d["phases_s"] == {"set-up": 4.5, "session": 25.5}
    assert (d["capture_to_model_s"], d["rigger_build_s"], d["capture_to_first_pose_s"]) == (2.5, 2.1, 3.0)
    assert d["viewer"] == {"frames": 9, "render_fps": 12.5}
    assert d["video"]["repeated_frames"] == 0
    stills = demo_figures.write_stills(tmp_path / "demo.mp4", tmp_path / "img")
    assert [p.name for p in stills] == ["demo-front.png", "demo-left.png", "demo-back.png", "demo-right.png"]
    assert all(p.stat().st_size > 0 for p in stills)


def test_a_missing_video_is_reported_not_raised(tmp_path):
    (tmp_path / "logs").mkdir()
    d = demo_figures.figures(tmp_path)
    assert "error" in d["video"] and d["capture_to_model_s"] is None
    assert "missing" in demo_figures._text(d)
