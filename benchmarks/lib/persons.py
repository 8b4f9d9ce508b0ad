"""Test persons the project has never seen: skinned glTF 2.0 figures with their joint maps.

Made from what we have (the MakeHuman body, :mod:`bodycast.makehuman`) but rigged the way a
Blender Rigify rig is (bones ``spine`` … ``spine.006``, ``shoulder.L``, ``upper_arm.L``,
``forearm.L``, ``hand.L``, ``thigh.L``, ``shin.L``, ``foot.L``, ``toe.L``, and ``.R``), with other
heights, builds, joint placements and mesh resolutions, so the fidelity benchmark can try the
pipeline on bodies nothing was tuned on. Each recipe (:data:`RECIPES`) writes ``NAME.glb`` and
``NAME.joints.json`` (Kinect joint name -> node name, what ``--person/--joint-map`` take) into a
folder given on the command line (never into the repository)::

    python -m benchmarks.lib.persons OUT_DIR [NAME ...]

What a recipe changes (body frame: metres, +X the person's left, +Y up, +Z front, floor y = 0):

* ``height_m``: uniform scale to that height (MakeHuman is 1.67 m);
* ``width`` / ``depth``: scale across (x) and front-to-back (z) about the body's axis (builds);
* ``spine``: ``"makehuman"`` keeps MakeHuman's spine joints (near the back: SpineMid 46 mm in
  front of it), ``"mid"`` puts every spine and neck joint at mid-depth of the body at its height,
  as Rigify's metarig has them;
* ``triangles``: quadric decimation to about that many triangles (low-poly; skin weights, UVs and
  colours copied from the nearest original vertex).

The skin weights are MakeHuman's, summed per new bone (each MakeHuman bone belongs to one Rigify
bone, :data:`MH_TO_RIGIFY`); the bones' heads are MakeHuman's joint positions (moved as the recipe
says), so the figure bends where its joint map says its joints are.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: Rigify bone -> (parent, where its head is: MakeHuman bone whose head it takes)
RIGIFY = {
    "spine": (None, "spine05"),
    "spine.001": ("spine", "spine04"),
    "spine.002": ("spine.001", "spine02"),
    "spine.003": ("spine.002", "spine01"),
    "spine.004": ("spine.003", "neck01"),
    "spine.005": ("spine.004", "neck02"),
    "spine.006": ("spine.005", "head"),
    "shoulder.L": ("spine.003", "clavicle.L"), "shoulder.R": ("spine.003", "clavicle.R"),
    "upper_arm.L": ("shoulder.L", "upperarm01.L"), "upper_arm.R": ("shoulder.R", "upperarm01.R"),
    "forearm.L": ("upper_arm.L", "lowerarm01.L"), "forearm.R": ("upper_arm.R", "lowerarm01.R"),
    "hand.L": ("forearm.L", "wrist.L"), "hand.R": ("forearm.R", "wrist.R"),
    "thigh.L": ("spine", "upperleg01.L"), "thigh.R": ("spine", "upperleg01.R"),
    "shin.L": ("thigh.L", "lowerleg01.L"), "shin.R": ("thigh.R", "lowerleg01.R"),
    "foot.L": ("shin.L", "foot.L"), "foot.R": ("shin.R", "foot.R"),
    "toe.L": ("foot.L", "toe3-1.L"), "toe.R": ("foot.R", "toe3-1.R"),
}
#: the joint map a new user writes for such a rig (Kinect joint -> node)
JOINT_MAP = {
    "SpineBase": "spine", "SpineMid": "spine.002", "SpineShoulder": "spine.004", "Neck": "spine.005",
    "Head": "spine.006",
    "ShoulderLeft": "upper_arm.L", "ElbowLeft": "forearm.L", "WristLeft": "hand.L",
    "ShoulderRight": "upper_arm.R", "ElbowRight": "forearm.R", "WristRight": "hand.R",
    "HipLeft": "thigh.L", "KneeLeft": "shin.L", "AnkleLeft": "foot.L", "FootLeft": "toe.L",
    "HipRight": "thigh.R", "KneeRight": "shin.R", "AnkleRight": "foot.R", "FootRight": "toe.R",
}
#: the spine and neck bones a ``spine="mid"`` recipe moves to mid-depth
SPINE = ("spine", "spine.001", "spine.002", "spine.003", "spine.004", "spine.005", "spine.006")


def mh_to_rigify(mh_name: str) -> str:
    """The Rigify bone a MakeHuman bone's skin weights go to."""
    side = mh_name[-2:] if mh_name[-2:] in (".L", ".R") else ""
    base = mh_name[:-2] if side else mh_name
    table = (
        (("root", "spine05", "pelvis"), "spine"), (("spine04", "spine03"), "spine.001"),
        (("spine02", "breast"), "spine.002"), (("spine01",), "spine.003"), (("neck01",), "spine.004"),
        (("neck02", "neck03"), "spine.005"), (("clavicle", "shoulder01"), "shoulder"),
        (("upperarm",), "upper_arm"), (("lowerarm",), "forearm"), (("wrist", "finger", "metacarpal"), "hand"),
        (("upperleg",), "thigh"), (("lowerleg",), "shin"), (("foot",), "foot"), (("toe",), "toe"),
    )
    for prefixes, bone in table:
        if base.startswith(prefixes):
            if bone in ("shoulder", "upper_arm", "forearm", "hand", "thigh", "shin", "foot", "toe"):
                return bone + (side or ".L")
            return bone
    return "spine.006"  # head, jaw, eyes, tongue, face muscles


@dataclass(frozen=True)
class Recipe:
    """How a test person differs from MakeHuman (see the module docstring)."""
    height_m: float | None = None
    width: float = 1.0
    depth: float = 1.0
    spine: str = "makehuman"  # makehuman | mid
    triangles: int | None = None
    note: str = ""


RECIPES = {
    "tall": Recipe(height_m=1.94, note="MakeHuman scaled to 1.94 m"),
    "wide": Recipe(width=1.2, depth=1.25, note="a broader, deeper build"),
    "thin": Recipe(width=0.88, depth=0.85, note="a slimmer build"),
    "midspine": Recipe(spine="mid", note="spine and neck joints at mid-depth (as Rigify has them)"),
    "lowpoly": Recipe(triangles=3000, note="decimated to ~3k triangles"),
    "rigify-tall": Recipe(height_m=1.94, spine="mid", triangles=3000,
                          note="the issue's person: 1.94 m, Rigify spine at mid-depth, low-poly"),
    # not a body anyone has: its joints lie 20+ cm behind every surface either camera sees, so a
    # sensor with imperfections reports them inferred and the rigger refuses the capture
    # (``untracked``); the fidelity benchmark's test of a person the rigger cannot model
    "barrel": Recipe(depth=5.0, spine="mid", triangles=3000, note="5x deeper than a person: the rigger cannot model it"),
}


def _mid_depth(V: np.ndarray, y: float, half_width_m: float, band_m: float = 0.012) -> float | None:
    """Mid-depth (z, metres) of the body's cross-section at height y within |x| < half_width_m
    (the trunk or neck, not the arms): the middle of the front-most and back-most vertices."""
    sel = (np.abs(V[:, 1] - y) < band_m) & (np.abs(V[:, 0]) < half_width_m)
    if sel.sum() < 4:
        return None
    z = V[sel, 2]
    return float(0.5 * (z.min() + z.max()))


def build(recipe: Recipe, person=None) -> dict:
    """A recipe applied to MakeHuman (or ``person``, a bodycast.makehuman.Person) ->
    {vertices (N, 3) float32, faces (F, 3) int32, uv (N, 2) float32, colors (N, 3) uint8,
    names [B], parents (B,) int32, heads (B, 3) float32, joints (N, 4) uint16, weights (N, 4)
    float32, texture (S, S, 3) uint8 RGB}, body frame metres."""
    from bodycast import makehuman

    mh = person if person is not None else makehuman.load()
    V = np.asarray(mh.vertices, np.float64).copy()
    mh_heads = {n: np.asarray(h, np.float64) for n, h in zip(mh.bone_names, mh.bone_heads)}
    names = list(RIGIFY)
    index = {n: i for i, n in enumerate(names)}
    heads = np.array([mh_heads[RIGIFY[n][1]] for n in names])
    parents = np.array([index[RIGIFY[n][0]] if RIGIFY[n][0] else -1 for n in names], np.int32)
    if recipe.spine == "mid":
        for n in SPINE:
            h = heads[index[n]]
            z = _mid_depth(V, h[1], 0.05 if n in ("spine.004", "spine.005", "spine.006") else 0.08)
            if z is not None:
                heads[index[n], 2] = z
    elif recipe.spine != "makehuman":
        raise ValueError(f"spine {recipe.spine!r}: makehuman or mid")
    # builds: scale across and front-to-back about the trunk's axis at hip height
    axis_z = _mid_depth(V, mh_heads["spine05"][1], 0.08) or 0.0
    S = np.array([recipe.width, 1.0, recipe.depth])
    c = np.array([0.0, 0.0, axis_z])
    V = (V - c) * S + c
    heads = (heads - c) * S + c
    if recipe.height_m:
        k = recipe.height_m / float(V[:, 1].max() - V[:, 1].min())
        V, heads = V * k, heads * k
    # weights: MakeHuman's, summed per Rigify bone, top 4
    to_new = np.array([index[mh_to_rigify(n)] for n in mh.bone_names])
    n_v = len(V)
    W = np.zeros((n_v, len(names)), np.float64)
    np.add.at(W, (np.repeat(np.arange(n_v), 4), to_new[np.asarray(mh.skin_joints).ravel()]),
              np.asarray(mh.skin_weights, np.float64).ravel())
    top = np.argsort(-W, 1, kind="stable")[:, :4]
    w = np.take_along_axis(W, top, 1)
    w /= w.sum(1, keepdims=True)
    F = np.asarray(mh.faces, np.int32)
    uv = np.asarray(mh.uv, np.float32)
    colors = np.asarray(mh.colors, np.uint8)
    texture = mh.texture(512)
    if recipe.triangles:
        V, F, near = _decimate(V, F, recipe.triangles)
        top, w, uv, colors = top[near], w[near], uv[near], colors[near]
    return {"vertices": V.astype(np.float32), "faces": F.astype(np.int32), "uv": uv, "colors": colors,
            "names": names, "parents": parents, "heads": heads.astype(np.float32),
            "joints": top.astype(np.uint16), "weights": w.astype(np.float32), "texture": texture}


def _decimate(V: np.ndarray, F: np.ndarray, triangles: int):
    """Quadric decimation to about ``triangles`` -> (vertices, faces, (N,) index of each new
    vertex's nearest original vertex, for its attributes)."""
    import open3d as o3d
    from scipy.spatial import cKDTree

    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(V), o3d.utility.Vector3iVector(F))
    m = m.simplify_quadric_decimation(int(triangles))
    m.remove_degenerate_triangles()
    m.remove_unreferenced_vertices()
    V2, F2 = np.asarray(m.vertices), np.asarray(m.triangles, np.int32)
    _, near = cKDTree(V).query(V2)
    return V2, F2, near


def write_glb(data: dict, path) -> Path:
    """The built person as a binary glTF 2.0: one skinned mesh (positions, UVs, JOINTS_0,
    WEIGHTS_0, base-colour texture), one node per bone (rest translations; inverse bind matrices
    = -head), metres, +Y up, +Z the figure's front."""
    import cv2
    import pygltflib as G

    path = Path(path)
    blob = bytearray()
    views, accessors = [], []

    def add(arr: np.ndarray, comp: int, typ: str, target: int | None = None, minmax: bool = False) -> int:
        raw = np.ascontiguousarray(arr).tobytes()
        while len(blob) % 4:
            blob.append(0)
        views.append(G.BufferView(buffer=0, byteOffset=len(blob), byteLength=len(raw), target=target))
        blob.extend(raw)
        kw = {}
        if minmax:
            kw = {"min": arr.min(0).tolist(), "max": arr.max(0).tolist()}
        accessors.append(G.Accessor(bufferView=len(views) - 1, componentType=comp, count=len(arr), type=typ, **kw))
        return len(accessors) - 1

    V = np.asarray(data["vertices"], np.float32)
    pos = add(V, G.FLOAT, G.VEC3, G.ARRAY_BUFFER, minmax=True)
    uv = add(np.asarray(data["uv"], np.float32), G.FLOAT, G.VEC2, G.ARRAY_BUFFER)
    jo = add(np.asarray(data["joints"], np.uint16), G.UNSIGNED_SHORT, G.VEC4, G.ARRAY_BUFFER)
    we = add(np.asarray(data["weights"], np.float32), G.FLOAT, G.VEC4, G.ARRAY_BUFFER)
    ind = add(np.asarray(data["faces"], np.uint32).ravel(), G.UNSIGNED_INT, G.SCALAR, G.ELEMENT_ARRAY_BUFFER)
    heads = np.asarray(data["heads"], np.float64)
    ibm = np.tile(np.eye(4), (len(heads), 1, 1))
    ibm[:, :3, 3] = -heads
    ibm_acc = add(ibm.transpose(0, 2, 1).reshape(-1, 16).astype(np.float32), G.FLOAT, G.MAT4)  # column-major
    ok, png = cv2.imencode(".png", np.asarray(data["texture"], np.uint8)[:, :, ::-1])
    while len(blob) % 4:
        blob.append(0)
    views.append(G.BufferView(buffer=0, byteOffset=len(blob), byteLength=len(png)))
    blob.extend(png.tobytes())
    img_view = len(views) - 1
    names, parents = data["names"], data["parents"]
    nodes = [G.Node(name="body", mesh=0, skin=0)]
    for b, n in enumerate(names):
        p = parents[b]
        t = heads[b] - (heads[p] if p >= 0 else 0.0)
        nodes.append(G.Node(name=n, translation=[float(x) for x in t],
                            children=[1 + int(c) for c in np.flatnonzero(parents == b)]))
    roots = [1 + int(b) for b in np.flatnonzero(parents < 0)]
    g = G.GLTF2(
        asset=G.Asset(version="2.0", generator="bodycast benchmarks.lib.persons"),
        scene=0, scenes=[G.Scene(nodes=[0, *roots])], nodes=nodes,
        meshes=[G.Mesh(primitives=[G.Primitive(attributes=G.Attributes(POSITION=pos, TEXCOORD_0=uv, JOINTS_0=jo,
                                                                        WEIGHTS_0=we), indices=ind, material=0)])],
        skins=[G.Skin(joints=[1 + b for b in range(len(names))], inverseBindMatrices=ibm_acc, skeleton=roots[0])],
        materials=[G.Material(pbrMetallicRoughness=G.PbrMetallicRoughness(baseColorTexture=G.TextureInfo(index=0),
                                                                         metallicFactor=0.0))],
        textures=[G.Texture(source=0)], images=[G.Image(bufferView=img_view, mimeType="image/png")],
        accessors=accessors, bufferViews=views, buffers=[G.Buffer(byteLength=len(blob))])
    g.set_binary_blob(bytes(blob))
    path.parent.mkdir(parents=True, exist_ok=True)
    g.save_binary(str(path))
    return path


def make_person(name: str, out_dir) -> tuple[Path, Path]:
    """Write recipe ``name``'s ``NAME.glb`` and ``NAME.joints.json`` into out_dir -> (glb, joint map)."""
    if name not in RECIPES:
        raise ValueError(f"unknown test person {name!r} (choose from {', '.join(RECIPES)})")
    out = Path(out_dir)
    glb = write_glb(build(RECIPES[name]), out / f"{name}.glb")
    jm = out / f"{name}.joints.json"
    jm.write_text(json.dumps(JOINT_MAP, indent=1) + "\n")
    return glb, jm


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.lib.persons", description=__doc__.split("\n\n")[0])
    p.add_argument("out_dir", help="folder to write NAME.glb and NAME.joints.json into")
    p.add_argument("names", nargs="*", help=f"recipes (default: all): {', '.join(RECIPES)}", metavar="NAME")
    a = p.parse_args(argv)
    bad = [n for n in a.names if n not in RECIPES]
    if bad:
        p.error(f"unknown test person {bad[0]!r} (choose from {', '.join(RECIPES)})")
    for n in a.names or RECIPES:
        glb, jm = make_person(n, a.out_dir)
        print(f"{glb}  {jm}  ({RECIPES[n].note})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
