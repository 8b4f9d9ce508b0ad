"""Desktop controls: keyboard, mouse and (when one is plugged in) a gamepad, all driving the
:class:`~services.viewer.room.Navigator` (the walls bound every move).

=================  =====================================================
keys               action
=================  =====================================================
w / s, Up / Down   walk forward / back (0.15 m a press; hold to repeat)
a / d              step left / right
Left / Right       turn left / right (5 degrees)
Page Up / Down     look up / down
q / e              orbit the person left / right (10 degrees)
r                  reset the view (in front of the person)
h                  show / hide the HUD
l                  switch skinning LBS <-> DQS
Escape             quit
=================  =====================================================

Mouse: left-drag orbits the person, right-drag turns the view (and looks up / down), the wheel
walks forward / back.

Gamepad (Linux joystick API, ``/dev/input/js*``, read without extra packages): left stick walks
and steps, right stick turns and looks, shoulder buttons (4 / 5) orbit, button 0 resets the view,
button 1 toggles the HUD. Polled once per frame; absent or unplugged devices are ignored.
"""
from __future__ import annotations

import glob
import math
import os
import struct

WALK_M, TURN_RAD, ORBIT_RAD = 0.15, math.radians(5), math.radians(10)


def key_action(viewer, key: str) -> str | None:
    """Apply one key press (VTK key symbol) to the viewer; returns the action name or None."""
    nav = viewer.nav
    k = key.lower() if len(key) == 1 else key
    if k in ("w", "Up"):
        nav.walk(WALK_M)
    elif k in ("s", "Down"):
        nav.walk(-WALK_M)
    elif k == "a":
        nav.walk(0, -WALK_M)
    elif k == "d":
        nav.walk(0, WALK_M)
    elif k == "Left":
        nav.turn(TURN_RAD)
    elif k == "Right":
        nav.turn(-TURN_RAD)
    elif k == "Prior":
        nav.turn(0, TURN_RAD)
    elif k == "Next":
        nav.turn(0, -TURN_RAD)
    elif k == "q":
        nav.orbit(-ORBIT_RAD)
    elif k == "e":
        nav.orbit(ORBIT_RAD)
    elif k == "r":
        nav.reset()
    elif k == "h":
        viewer.hud_visible = not viewer.hud_visible
    elif k == "l":
        viewer.toggle_method()
    else:
        return None
    return k


def wire(viewer, plotter, stop) -> object:
    """Replace pyvista's default interaction (trackball camera, its own keys) with ours on a
    shown desktop plotter; ``stop()`` is called on Escape or when the window is closed.
    Returns the VTK interactor (the loop calls its ProcessEvents)."""
    from vtkmodules.vtkInteractionStyle import vtkInteractorStyleUser
    iren = plotter.iren.interactor
    iren.SetInteractorStyle(vtkInteractorStyleUser())
    try:
        plotter.iren.clear_key_event_callbacks()
    except AttributeError:
        pass

    def on_key(obj, ev):
        k = iren.GetKeySym() or ""
        if k == "Escape":
            stop()
        else:
            key_action(viewer, k)

    iren.AddObserver("KeyPressEvent", on_key, 10.0)
    iren.AddObserver("ExitEvent", lambda *a: stop(), 10.0)
    viewer._mouse = Mouse(viewer, iren)
    return iren


class Mouse:
    """Left-drag orbit, right-drag turn/look, wheel walk (VTK interactor observers)."""

    def __init__(self, viewer, interactor):
        self.viewer = viewer
        self.iren = interactor
        self.button = None
        self.last = None
        for ev, fn in (("LeftButtonPressEvent", self._down("left")), ("RightButtonPressEvent", self._down("right")),
                       ("LeftButtonReleaseEvent", self._up), ("RightButtonReleaseEvent", self._up),
                       ("MouseMoveEvent", self._move), ("MouseWheelForwardEvent", self._wheel(1)),
                       ("MouseWheelBackwardEvent", self._wheel(-1))):
            interactor.AddObserver(ev, fn, 10.0)

    def _down(self, which):
        def fn(obj, ev):
            self.button, self.last = which, self.iren.GetEventPosition()
        return fn

    def _up(self, obj, ev):
        self.button = None

    def _move(self, obj, ev):
        if self.button is None:
            return
        x, y = self.iren.GetEventPosition()
        dx, dy = x - self.last[0], y - self.last[1]
        self.last = (x, y)
        nav = self.viewer.nav
        if self.button == "left":
            nav.orbit(math.radians(dx * 0.4))
        else:
            nav.turn(-math.radians(dx * 0.2), math.radians(dy * 0.2))

    def _wheel(self, sign):
        def fn(obj, ev):
            self.viewer.nav.walk(sign * WALK_M)
        return fn


class Gamepad:
    """Linux joystick device (``/dev/input/js0`` ...): non-blocking reads of 8-byte events
    (uint32 time ms, int16 value, uint8 type (1 button, 2 axis, 0x80 init), uint8 number)."""

    def __init__(self, path: str | None = None):
        paths = [path] if path else sorted(glob.glob("/dev/input/js*"))
        self.fd = None
        self.path = None
        for p in paths:
            try:
                self.fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK)
                self.path = p
                break
            except OSError:
                continue
        self.axes: dict[int, float] = {}
        self.pressed: list[int] = []

    @property
    def present(self) -> bool:
        return self.fd is not None

    def read(self) -> None:
        self.pressed = []
        while self.fd is not None:
            try:
                data = os.read(self.fd, 8 * 32)
            except BlockingIOError:
                return
            except OSError:  # unplugged
                self.close()
                return
            if not data:
                return
            for i in range(0, len(data) - 7, 8):
                _, value, typ, num = struct.unpack("<IhBB", data[i:i + 8])
                if typ & 0x02:
                    self.axes[num] = value / 32767.0
                elif typ & 0x01 and value and not typ & 0x80:
                    self.pressed.append(num)

    def apply(self, viewer, dt: float) -> None:
        """Move the view by the sticks for dt seconds; buttons as documented above."""
        self.read()
        nav = viewer.nav
        a = {k: (v if abs(v) > 0.15 else 0.0) for k, v in self.axes.items()}
        if a.get(0) or a.get(1):
            nav.walk(-a.get(1, 0.0) * 1.2 * dt, a.get(0, 0.0) * 1.2 * dt)
        if a.get(3) or a.get(4):
            nav.turn(-a.get(3, 0.0) * 1.5 * dt, -a.get(4, 0.0) * 1.0 * dt)
        for b in self.pressed:
            if b == 0:
                nav.reset()
            elif b == 1:
                viewer.hud_visible = not viewer.hud_visible
            elif b == 4:
                nav.orbit(-ORBIT_RAD)
            elif b == 5:
                nav.orbit(ORBIT_RAD)

    def close(self) -> None:
        if self.fd is not None:
            try:
                os.close(self.fd)
            except OSError:
                pass
        self.fd = None
