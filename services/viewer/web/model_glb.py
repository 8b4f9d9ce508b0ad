"""The body model as the .glb the page loads: the skinned glTF 2.0 of :mod:`bodycast.gltf` (the
writer ``bodycast export`` uses), its faces wound counter-clockwise seen from outside
(:func:`bodycast.mesh.outward_faces`, the one home of winding), as the desktop renderer draws
them: three.js culls back faces, so a mesh wound the other way would show inside out."""
from __future__ import annotations

import dataclasses

from bodycast.gltf import write_glb
from bodycast.mesh import outward_faces


def glb_bytes(model) -> tuple[bytes, int]:
    """A BodyModel (``vertices_m`` (N, 3) metres, ``faces`` (F, 3) int) -> (the .glb bytes, its
    scan id)."""
    model = dataclasses.replace(model, faces=outward_faces(model.vertices_m, model.faces))
    return write_glb(model), int(model.scan_id)
