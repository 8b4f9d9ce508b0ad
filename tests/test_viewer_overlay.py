"""The texts over the view (HUD, state banner, help overlay, compare-mode titles) never overlap and
stay inside their view at 640x360, 1280x720 and 1920x1080: boxes measured by VTK's own text
renderer in the offscreen window, after a real render; the help overlay is the README's
controls table."""
import numpy as np
import pytest

from services.viewer.controls import CONTROLS, help_lines, markdown_table
from services.viewer.render import Renderer
from services.viewer.states import PAUSED, WAITING_MODEL, WAITING_SKELETON

from helpers_bus import ROOT

SIZES = [(640, 360), (1280, 720), (1920, 1080)]
# the widest lines the HUD shows (hud.py), with the bad-messages line
HUD = ["render 144 fps  (dqs)", "skeleton latency 1234.5 ms network + 150.0 ms buffer + 999.9 ms render", "skeleton 1234.5 kbit/s",
       "frames lost 123456", "scan 4294967295: 123456 vertices, 246912 triangles, 12345 kB", "bad messages 99999"]
BANNERS = [WAITING_MODEL, WAITING_SKELETON, f"{PAUSED} - last frame 1234.5 s ago"]


def _overlaps(a, b):
    return a[0] < b[1] and b[0] < a[1] and a[2] < b[3] and b[2] < a[3]


def _check(r, size, expect):
    r.render()
    for view, boxes in r.text_boxes().items():
        w, h = r.overlay[view].view_px()
        assert set(boxes) == expect[view], (size, view, boxes)
        for name, (x0, x1, y0, y1) in boxes.items():
            assert 0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h, (size, view, name, boxes[name], (w, h))
        names = sorted(boxes)
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                assert not _overlaps(boxes[a], boxes[b]), (size, view, a, boxes[a], b, boxes[b])


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_hud_banner_and_help_never_overlap(size):
    r = Renderer(size)
    try:
        v = (0, 0)
        for banner in BANNERS:
            r.help_visible = False
            r.set_texts(banner, HUD)  # the case: the banner over the HUD's scan line
            _check(r, size, {v: {"hud", "banner"}})
            # at the default sizes the fonts need no shrinking: full size, readable
            assert r.overlay[v].scale == 1.0
            r.help_visible = True
            r.set_texts(banner, HUD, help_lines=help_lines())
            _check(r, size, {v: {"hud", "banner", "help"}})
        hud_font = r.overlay[v].actors["hud"].GetTextProperty().GetFontSize()
        assert hud_font >= 9
        r.set_texts("", HUD, help_lines=help_lines())  # live: no banner
        _check(r, size, {v: {"hud", "help"}})
        r.hud_visible = False
        r.set_texts(BANNERS[-1], HUD, help_lines=help_lines())
        _check(r, size, {v: {"banner", "help"}})
    finally:
        r.close()


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_compare_mode_texts_never_overlap(size):
    r = Renderer(size, compare=True)
    try:
        r.help_visible = True
        r.set_texts(BANNERS[-1], HUD, help_lines=help_lines())
        _check(r, size, {(0, 0): {"title", "banner"}, (0, 1): {"title", "hud", "banner", "help"}})
    finally:
        r.close()


def test_texts_are_drawn_where_their_boxes_say():
    """The measured boxes are where the pixels are: text pixels inside the boxes, none outside
    (the room is not loaded: a plain background)."""
    r = Renderer((640, 360), background=(0, 0, 0))
    try:
        r.help_visible = True
        r.set_texts(BANNERS[1], HUD, help_lines=help_lines())
        r.render()
        img = r.image().max(2) > 40  # rows top first
        inside = np.zeros_like(img)
        for x0, x1, y0, y1 in r.text_boxes()[(0, 0)].values():
            inside[360 - int(np.ceil(y1)) - 1:360 - int(y0) + 1, int(x0) - 1:int(np.ceil(x1)) + 1] = True
        assert img.sum() > 2000
        assert (img & ~inside).sum() == 0
    finally:
        r.close()


def test_help_overlay_and_readme_come_from_one_table():
    readme = (ROOT / "services" / "viewer" / "README.md").read_text()
    assert markdown_table() in readme  # re-paste: python -c "from services.viewer.controls import markdown_table as t; print(t())"
    text = "\n".join(help_lines())
    for c in CONTROLS:
        assert c.input.replace("`", "") in text
        assert c.action.split()[0] in text
