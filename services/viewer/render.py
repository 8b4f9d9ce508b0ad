"""pyvista/VTK scene: the room, the animated person (textured, smooth-shaded), texts; on a desktop
window or offscreen (EGL / llvmpipe, no display needed).

Speed (llvmpipe is a CPU rasteriser): no multisampling (pyvista's default MSAA x8 costs ~10x),
no shadows, one light, an unlit room with baked soft light, back faces of the closed body
culled, the person's points and normals written straight into the VTK arrays (no new meshes
per frame), texts re-set only when they change, and the static room drawn once and copied under
each frame while the camera stays put (:mod:`services.viewer.room_cache`).
"""
from __future__ import annotations

import math

import numpy as np

from bodycast.camera import Intrinsics

from .overlay import Overlay
from .room import Room, baked_surface

BACKGROUND = (0.16, 0.17, 0.2)
WINDOW_TITLE = "bodycast viewer"
SKIN_GREY = (0.8, 0.72, 0.66)


def _pv():
    import pyvista as pv
    return pv


def texture_from_jpeg(jpeg: bytes):
    """JPEG bytes -> pyvista Texture (None when empty or undecodable)."""
    if not jpeg:
        return None
    import cv2
    img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        return None
    # tex coords are t = 1 - v (glTF v runs down from the top row; pyvista keeps row 0 at t = 1)
    return _pv().Texture(np.ascontiguousarray(img[:, :, ::-1]))


def polydata(vertices, faces, uv=None, normals=None):
    """A PolyData with float32 points, triangles, optional tex coords (glTF uv) and normals."""
    pv = _pv()
    f = np.asarray(faces, np.int64)
    cells = np.empty((len(f), 4), np.int64)
    cells[:, 0] = 3
    cells[:, 1:] = f
    mesh = pv.PolyData(np.ascontiguousarray(vertices, np.float32), cells.ravel())
    if uv is not None and len(uv) == len(vertices):
        uvt = np.asarray(uv, np.float32).copy()
        uvt[:, 1] = 1.0 - uvt[:, 1]
        mesh.active_texture_coordinates = uvt
    if normals is not None:
        mesh.point_data["Normals"] = np.ascontiguousarray(normals, np.float32)
        mesh.point_data.active_normals_name = "Normals"
    return mesh


class PersonActor:
    """One body model in the scene; ``update`` writes posed vertices / normals in place."""

    def __init__(self, plotter, model, vertices, normals, subplot=None):
        from vtkmodules.util.numpy_support import vtk_to_numpy
        self.model = model
        from bodycast.mesh import outward_faces
        faces = outward_faces(vertices, model.faces)  # a mesh wound the other way is not drawn inside out
        self.mesh = polydata(vertices, faces, model.uv, normals)
        tex = texture_from_jpeg(model.texture_jpeg)
        kw = dict(texture=tex) if tex is not None and self.mesh.active_texture_coordinates is not None else dict(
            color=SKIN_GREY)
        self.actor = plotter.add_mesh(self.mesh, smooth_shading=False, ambient=0.28, diffuse=0.75, specular=0.06,
                                      specular_power=12, reset_camera=False, copy_mesh=False, **kw)
        self.actor.prop.interpolation = "gouraud"
        # the body model is closed: skip the faces turned away (about half the triangles) early
        self.actor.GetProperty().BackfaceCullingOn()
        self.points = vtk_to_numpy(self.mesh.GetPoints().GetData())
        self.normals = vtk_to_numpy(self.mesh.GetPointData().GetNormals())
        self.plotter = plotter
        self._opacity = 1.0

    def buffers(self) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) float32 views of the VTK points and normals (write, then call :meth:`modified`)."""
        return self.points, self.normals

    def modified(self) -> None:
        self.mesh.GetPoints().Modified()
        self.mesh.GetPointData().GetNormals().Modified()
        self.mesh.Modified()

    def update(self, vertices, normals) -> None:
        self.points[:] = vertices
        self.normals[:] = normals
        self.modified()

    def set_opacity(self, a: float) -> None:
        a = float(min(max(a, 0.0), 1.0))
        if a != self._opacity:  # (setting it re-sorts the render passes)
            self.actor.GetProperty().SetOpacity(a)
            self.actor.SetVisibility(a > 0.003)
            self._opacity = a

    def remove(self) -> None:
        self.plotter.remove_actor(self.actor, render=False)


def soft_lit_quad(quad: np.ndarray, room: Room, name: str, cell_m: float = 0.25):
    """A room surface as a PolyData grid of quads with its baked (unlit) colours
    (:func:`services.viewer.room.baked_surface`: cell colours on the floor, point colours on walls)."""
    g = baked_surface(quad, room, name, cell_m)
    q = g["quads"]
    mesh = _pv().PolyData(g["points"], np.concatenate([np.full((len(q), 1), 4), q], 1).ravel())
    (mesh.cell_data if g["per_cell"] else mesh.point_data)["rgb"] = g["rgb"]
    return mesh


class Renderer:
    """The viewer's window (or offscreen buffer). ``compare``: two side-by-side views (the live raw
    mesh left, the animated model right) sharing one camera."""

    def __init__(self, size=(1280, 720), off_screen=True, compare=False, room: Room | None = None,
                 hud=True, background=BACKGROUND, cache_room: bool = True):
        """``cache_room``: draw the room once per camera position (:mod:`.room_cache`; not in
        compare mode, whose two views share the window)."""
        pv = _pv()
        self.size = tuple(int(s) for s in size)
        self.compare = compare
        shape = (1, 2) if compare else (1, 1)
        theme = pv.themes.Theme()
        theme.multi_samples = 0  # MSAA x8 (pyvista's default) makes llvmpipe ~10x slower
        theme.anti_aliasing = None
        self.plotter = pl = pv.Plotter(off_screen=off_screen, window_size=list(self.size), shape=shape,
                                       border=False, lighting="none", theme=theme, title=WINDOW_TITLE)
        pl.set_background(background)
        self.views = [(0, 0), (0, 1)] if compare else [(0, 0)]
        self.overlay = {}  # view -> Overlay (HUD, title, help, banner)
        for view in self.views:
            pl.subplot(*view)
            self.overlay[view] = Overlay(pl.renderer)
        if compare:
            pl.link_views()
        self.room = None
        self._room_actors = []
        self.room_cache = None
        if cache_room and not compare:
            from .room_cache import RoomCache
            self.room_cache = RoomCache(pl.renderer, pl.render_window, lambda: self._room_actors)
        if room is not None:
            self.set_room(room)
        self.hud_visible = hud
        self.help_visible = False
        self.person: dict = {}  # (view, scan_id) -> PersonActor
        self.raw_actor = None
        self._raw_mesh = None
        self._grab = None

    # -- texts
    def set_texts(self, message: str = "", hud_lines=(), title: str | None = None, help_lines=()) -> None:
        """Banner message (bottom centre), HUD lines (upper right of the model view), optional
        title (upper left), the help lines when ``help_visible`` (model view, upper left); laid
        out so they never overlap (:mod:`services.viewer.overlay`)."""
        for view in self.views:
            model_view = view == self.views[-1]
            if self.compare:
                title = "live raw mesh (scan.view)" if view == (0, 0) else "animated body model"
            texts = dict(banner=message, hud="\n".join(hud_lines) if (self.hud_visible and model_view) else "",
                         help="\n".join(help_lines) if (self.help_visible and model_view) else "")
            if title is not None:
                texts["title"] = title
            self.overlay[view].set(**texts)

    def text_boxes(self) -> dict:
        """{view: {text name: (x0, x1, y0, y1) view pixels}} of the texts shown."""
        return {view: o.boxes() for view, o in self.overlay.items()}

    # -- scene
    def set_room(self, room: Room) -> None:
        """Floor and walls, unlit (CPU fill rate): their soft light is baked into vertex colours."""
        self.room = room
        if self.room_cache is not None:
            self.room_cache.room_changed()
        for a in self._room_actors:
            self.plotter.remove_actor(a, render=False)
        self._room_actors = []
        for view in self.views:
            self.plotter.subplot(*view)
            self.plotter.renderer.remove_all_lights()
            for name, quad in room.surfaces().items():
                mesh = soft_lit_quad(quad, room, name)
                self._room_actors.append(self.plotter.add_mesh(mesh, scalars="rgb", rgb=True, lighting=False,
                                                               reset_camera=False, show_scalar_bar=False))
            self._lights(room)

    def _lights(self, room: Room) -> None:
        """One soft key light riding with the camera, above and to the right of the eye (every
        light costs a pass over the person's pixels on llvmpipe); the person's ambient term is
        the fill. The room itself is unlit (baked)."""
        pv = _pv()
        key = pv.Light(position=(0.5, 0.9, 1.0), focal_point=(0.0, 0.0, 0.0), light_type="camera light",
                       intensity=1.0)
        key.positional = False
        self.plotter.renderer.add_light(key)

    def set_person(self, model, vertices, normals, key=None) -> dict:
        """Add a model (shown in the model view); returns {view: PersonActor}."""
        view = self.views[-1]
        self.plotter.subplot(*view)
        a = PersonActor(self.plotter, model, vertices, normals)
        self.person[(view, model.scan_id if key is None else key)] = a
        return a

    def remove_person(self, key) -> None:
        a = self.person.pop((self.views[-1], key), None)
        if a is not None:
            a.remove()

    def set_raw_mesh(self, vertices, faces, uv=None, texture_jpeg=b"") -> None:
        """Compare mode: replace the live raw mesh (left view)."""
        if not self.compare:
            return
        self.plotter.subplot(*self.views[0])
        if self.raw_actor is not None:
            self.plotter.remove_actor(self.raw_actor, render=False)
        mesh = polydata(vertices, faces, uv)
        tex = texture_from_jpeg(texture_jpeg) if uv is not None else None
        kw = dict(texture=tex) if tex is not None else dict(color=SKIN_GREY)
        self.raw_actor = self.plotter.add_mesh(mesh, ambient=0.3, diffuse=0.75, reset_camera=False, **kw)
        self._raw_mesh = mesh

    # -- camera and output
    def set_camera(self, position, focal_point, view_up=(0, 1, 0), view_angle_deg: float = 50.0) -> None:
        for view in self.views:
            self.plotter.subplot(*view)
            cam = self.plotter.renderer.GetActiveCamera()
            cam.SetPosition(*position)
            cam.SetFocalPoint(*focal_point)
            cam.SetViewUp(*view_up)
            cam.SetViewAngle(view_angle_deg)
            cam.SetWindowCenter(0.0, 0.0)
            self.plotter.renderer.camera_set = True  # pyvista: do not reset it on the first render
            self.plotter.renderer.ResetCameraClippingRange()

    def set_intrinsics_camera(self, intr: Intrinsics) -> None:
        """Look through a Kinect-convention camera at the origin (+Z forward, +Y up) with these
        intrinsics; :meth:`image` then returns the mirrored image the sensor would give when
        ``mirror=True``. The window must be intr.width_px x intr.height_px."""
        W, H = intr.width_px, intr.height_px
        self.set_camera((0, 0, 0), (0, 0, 1), (0, 1, 0), math.degrees(2 * math.atan(H / 2 / intr.fy_px)))
        cam = self.plotter.renderer.GetActiveCamera()
        # principal point: VTK's image is the sensor's mirrored horizontally (u_vtk = W - 1 - u)
        cam.SetWindowCenter(2 * ((W - 1) / 2 - intr.cx_px) / W * -1, 2 * (intr.cy_px - (H - 1) / 2) / H)
        self.plotter.renderer.ResetCameraClippingRange()

    def render(self) -> str:
        """Draw a frame: 'cached' (the person over the room drawn earlier) or 'full'."""
        if self.room_cache is not None:
            return self.room_cache.render()
        for view in self.views:
            self.plotter.subplot(*view)
            self.plotter.renderer.ResetCameraClippingRange()
        self.plotter.render_window.Render()  # pyvista's render() is a no-op before show()
        return "full"

    def image(self, mirror: bool = False) -> np.ndarray:
        """(H, W, 3) uint8 RGB of the last render, top row first (mirror: flip left-right, as the
        Kinect's image). Reads the back buffer straight into numpy (no VTK filter pipeline)."""
        from vtkmodules.util.numpy_support import vtk_to_numpy
        if self._grab is None:
            from vtkmodules.vtkRenderingCore import vtkWindowToImageFilter
            self._grab = vtkWindowToImageFilter()
            self._grab.SetInput(self.plotter.render_window)
            self._grab.SetInputBufferTypeToRGB()
            self._grab.ReadFrontBufferOff()
            self._grab.ShouldRerenderOff()
        self._grab.Modified()
        self._grab.Update()
        out = self._grab.GetOutput()
        w, h, _ = out.GetDimensions()
        img = vtk_to_numpy(out.GetPointData().GetScalars()).reshape(h, w, 3)[::-1]
        return np.ascontiguousarray(img[:, ::-1] if mirror else img)

    def scene_state(self) -> dict:
        """What the window shows, for ``bodycast health viewer``: how the actors are drawn
        (``representation``: the set of VTK representations in use, 'surface' unless something
        switched it), stereo rendering on or off, the window's VTK interactor style (None on a
        desktop window wired by ``controls.wire``: VTK's default keys are off), the camera as
        rendered (model view; metres, camera space; view angle degrees), and the texts shown."""
        reps = set()
        for view in self.views:
            self.plotter.subplot(*view)
            for a in self.plotter.renderer.GetActors():
                if a.GetVisibility():
                    reps.add(a.GetProperty().GetRepresentationAsString().lower())
        self.plotter.subplot(*self.views[-1])
        cam = self.plotter.renderer.GetActiveCamera()
        rw = self.plotter.render_window
        iren = getattr(getattr(self.plotter, "iren", None), "interactor", None)
        style = iren.GetInteractorStyle() if iren is not None else None
        return {"representation": sorted(reps), "stereo": bool(rw is not None and rw.GetStereoRender()),
                "interactor_style": None if style is None else style.GetClassName(),
                "camera": {"position": [round(x, 4) for x in cam.GetPosition()],
                           "focal_point": [round(x, 4) for x in cam.GetFocalPoint()],
                           "view_up": [round(x, 4) for x in cam.GetViewUp()],
                           "view_angle_deg": round(cam.GetViewAngle(), 3),
                           "parallel": bool(cam.GetParallelProjection())},
                "texts": sorted(n for n, t in self.overlay[self.views[-1]].texts.items() if t),
                "room_cache": None if self.room_cache is None else self.room_cache.status()}

    def close(self) -> None:
        self.plotter.close()
