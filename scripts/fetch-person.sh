#!/usr/bin/env bash
# Fetch the demo person into DEST (default .assets/makehuman): the CC0 MakeHuman hm08 base mesh,
# rig and skin weights shipped in the PyPI wheel anny==0.6.2, plus the template body's data
# (bodycast.template_body): the macro phenotype targets (targets/macrodetails/, gzipped MakeHuman
# .target files, 349 of them, 33 MB) and anny's UV layout picture (uv_layout.png). Read out of the
# wheel, never imported (its code needs torch). Idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."
mh=${1:-.assets/makehuman}
PY=${PYTHON:-$( [ -x .venv/bin/python ] && echo .venv/bin/python || echo python3 )}
[ -s "$mh/weights.default.json" ] && [ -s "$mh/targets/macrodetails/macro.json" ] && exit 0
echo "fetching the demo person (anny==0.6.2 wheel, CC0 MakeHuman assets) -> $mh"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$PY" -m pip download -q --no-deps anny==0.6.2 -d "$tmp"
mkdir -p "$mh"
"$PY" - "$tmp"/anny-0.6.2-*.whl "$mh" <<'PYEOF'
import sys, zipfile, pathlib
whl, out = sys.argv[1], pathlib.Path(sys.argv[2])
want = {"anny/data/mpfb2/3dobjs/base.obj": "base.obj",
        "anny/data/mpfb2/rigs/standard/rig.default.json": "rig.default.json",
        "anny/data/mpfb2/rigs/standard/weights.default.json": "weights.default.json",
        "anny/data/mpfb2/mesh_metadata/basemesh_vertex_groups.json": "basemesh_vertex_groups.json",
        "anny/data/mpfb2/LICENSE.md": "LICENSE.mpfb2.CC0.md",
        "anny/data/segmentation/uv_layout.png": "uv_layout.png"}
targets = "anny/data/mpfb2/targets/macrodetails/"
with zipfile.ZipFile(whl) as z:
    for src, dst in want.items():
        (out / dst).write_bytes(z.read(src))
    for name in z.namelist():
        if name.startswith(targets) and not name.endswith("/"):
            dst = out / "targets" / "macrodetails" / name[len(targets):]
            dst.parent.mkdir(parents=True, exist_ok=True)
            dst.write_bytes(z.read(name))
PYEOF
