"""The room drawn once: a cached image of the static room (colour and depth) that each frame starts
from, so a render draws only the person and the texts.

llvmpipe (the CPU rasteriser) pays for every pixel it fills: the room's floor and walls cover the
whole 1280x720 view and cost as much as the person (measured: about 7 ms each on this machine), a
textured background quad costs the same again, while a framebuffer copy of the same format is a
memory copy. So the room is rendered alone into the window's render framebuffer, copied into a
framebuffer object of ours (:meth:`RoomCache.capture`), and copied back at the start of each
frame (the renderer's ``StartEvent``), the renderer told not to clear colour or depth
(``PreserveColorBuffer`` / ``PreserveDepthBuffer``) and the room's actors hidden. The depth comes
along, with the clipping range of the capture kept, so the floor still hides what sinks below it.

The cache is keyed by what the room's pixels depend on (:meth:`RoomCache.key`): the camera
(position, focal point, view up, view angle, window centre, projection), the window size and the
room itself. While the key changes from one frame to the next (the camera orbits, the window is
being resized) frames are drawn whole, as before; once it holds for two renders in a row the room
is captured again (one extra room-only render) and the next frames draw the person only.
"""
from __future__ import annotations

from vtkmodules.vtkRenderingOpenGL2 import vtkOpenGLFramebufferObject

GL_READ_FRAMEBUFFER = 0x8CA8
GL_DRAW_FRAMEBUFFER = 0x8CA9
GL_COLOR_AND_DEPTH = 0x4000 | 0x0100  # GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT
GL_NEAREST = 0x2600
VTK_UNSIGNED_CHAR = 3


class RoomCache:
    """The cached room of the module docstring for one VTK renderer (``renderer``: a
    vtkOpenGLRenderer of ``window``, a vtkOpenGLRenderWindow); ``room_actors()`` gives the room's
    actors now (they change when the room does). :meth:`render` draws one frame."""

    def __init__(self, renderer, window, room_actors):
        self.ren = renderer
        self.window = window
        self.room_actors = room_actors
        self.room_version = 0  # bumped by :meth:`room_changed`
        self._fbo = None
        self._fbo_size = None
        self._key = None  # the key the captured image was made for (None: nothing captured)
        self._last_key = None  # the key of the previous render
        self._range = None  # the clipping range of the capture (near, far) metres
        self._active = False  # frames start from the captured room
        self.captures = 0
        self.cached_frames = 0
        self.full_frames = 0
        renderer.AddObserver("StartEvent", self._on_start)

    def room_changed(self) -> None:
        self.room_version += 1

    def key(self) -> tuple:
        cam = self.ren.GetActiveCamera()
        return (cam.GetPosition(), cam.GetFocalPoint(), cam.GetViewUp(), cam.GetViewAngle(), cam.GetWindowCenter(),
                cam.GetParallelProjection(), tuple(self.window.GetSize()), self.room_version)

    def render(self) -> str:
        """Draw one frame: 'full' (the room drawn with the rest: it moved, or there is no room),
        'cached' (the person over the captured room)."""
        key = self.key()
        if not self.room_actors() or (key != self._key and key != self._last_key):
            self._last_key = key
            self._use(False)
            self.ren.ResetCameraClippingRange()
            self.window.Render()
            self.full_frames += 1
            return "full"
        self._last_key = key
        if key != self._key:
            self.capture(key)
        self._use(True)
        self.ren.GetActiveCamera().SetClippingRange(*self._range)
        self.window.Render()
        self.cached_frames += 1
        return "cached"

    def capture(self, key: tuple) -> None:
        """Render the room alone and keep its colour and depth (the window's render framebuffer
        copied into ours)."""
        self._use(False)
        others = [p for p in _props(self.ren) if p.GetVisibility() and p not in set(self.room_actors())]
        for p in others:
            p.VisibilityOff()
        try:
            self.ren.ResetCameraClippingRange()
            self._range = self.ren.GetActiveCamera().GetClippingRange()
            self.window.Render()
        finally:
            for p in others:
                p.VisibilityOn()
        w, h = self.window.GetSize()
        state = self.window.GetState()
        if self._fbo is None or self._fbo_size != (w, h):
            self._fbo = vtkOpenGLFramebufferObject()
            self._fbo.SetContext(self.window)
            state.PushFramebufferBindings()
            # as the window's own render framebuffer: RGBA8 colour, 32-bit depth, no multisampling
            self._fbo.PopulateFramebuffer(w, h, True, 1, VTK_UNSIGNED_CHAR, True, 32, 0, False)
            state.PopFramebufferBindings()
            self._fbo_size = (w, h)
        self._copy(self.window.GetRenderFramebuffer(), self._fbo)
        self._key = key
        self.captures += 1

    def _use(self, on: bool) -> None:
        if on == self._active:
            return
        for a in self.room_actors():
            a.SetVisibility(not on)
        self.ren.SetPreserveColorBuffer(on)
        self.ren.SetPreserveDepthBuffer(on)
        self._active = on

    def _on_start(self, _obj, _event) -> None:
        if self._active and self._fbo is not None:
            self._copy(self._fbo, self.window.GetRenderFramebuffer())

    def _copy(self, src, dst) -> None:
        w, h = self._fbo_size
        state = self.window.GetState()
        state.PushFramebufferBindings()
        try:
            src.Bind(GL_READ_FRAMEBUFFER)
            dst.Bind(GL_DRAW_FRAMEBUFFER)
            # VTK extents: (x min, x max, y min, y max)
            vtkOpenGLFramebufferObject.Blit([0, w, 0, h], [0, w, 0, h], GL_COLOR_AND_DEPTH, GL_NEAREST)
        finally:
            state.PopFramebufferBindings()

    def status(self) -> dict:
        return {"captures": self.captures, "cached_frames": self.cached_frames, "full_frames": self.full_frames}


def _props(renderer) -> list:
    props = renderer.GetViewProps()
    props.InitTraversal()
    return [props.GetNextProp() for _ in range(props.GetNumberOfItems())]
