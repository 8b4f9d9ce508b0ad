"""services/viewer/hud.py: the HUD's figures on the step's clock (a video's own runs behind real time)."""
from services.viewer.hud import HudStats


def test_render_fps_counts_renders_on_a_clock_behind_real_time():
    h = HudStats()
    for k in range(60):  # a video's frames 0..59 at 30 fps, stamped on the video's clock
        h.on_render(100.0 + k / 30)
    assert h.fps(102.0) == 30.0
    assert h.fps(140.0) == 30.0  # asked at real time, 38 s later: the renders are still counted


def test_render_part_and_buffer_part_are_medians():
    h = HudStats()
    for ms in (4.0, 5.0, 6.0):
        h.on_applied(ms)
        h.on_shown(2 * ms)
    assert h.parts_ms()["buffer"] == 5.0 and h.parts_ms()["render"] == 10.0
