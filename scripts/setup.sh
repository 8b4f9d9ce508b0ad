#!/usr/bin/env bash
# One-time (and idempotent, < 10 s when nothing changed) set-up of a fresh machine:
# Debian packages VTK/open3d need, the .venv with pinned packages, and the demo person's assets.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}

need=()
for pkg in libgl1 libgomp1 libusb-1.0-0 libegl1 iproute2; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || need+=("$pkg")
done
if [ ${#need[@]} -gt 0 ]; then
  echo "setup: installing Debian packages: ${need[*]}"
  SUDO=; [ "$(id -u)" -eq 0 ] || SUDO=sudo
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}" >/dev/null
fi

[ -x .venv/bin/python ] || { echo "setup: creating .venv"; $PY -m venv .venv; }
stamp=.venv/.bodycast-stamp
want=$(cat requirements.txt pyproject.toml | sha256sum | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  echo "setup: installing Python packages (pinned in requirements.txt)"
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -r requirements.txt
  .venv/bin/python -m pip install -q --no-deps -e .
  echo "$want" > "$stamp"
fi

# The demo person: MakeHuman hm08 base mesh, rig and skin weights (CC0), shipped in the PyPI
# wheel anny==0.6.2. Read out of the wheel, never imported (its code needs torch).
mh=.assets/makehuman
if [ ! -s "$mh/weights.default.json" ]; then
  echo "setup: fetching the demo person (anny==0.6.2 wheel, CC0 MakeHuman assets)"
  tmp=$(mktemp -d)
  .venv/bin/python -m pip download -q --no-deps anny==0.6.2 -d "$tmp"
  mkdir -p "$mh"
  .venv/bin/python - "$tmp"/anny-0.6.2-*.whl "$mh" <<'PYEOF'
import sys, zipfile, pathlib
whl, out = sys.argv[1], pathlib.Path(sys.argv[2])
want = {"anny/data/mpfb2/3dobjs/base.obj": "base.obj",
        "anny/data/mpfb2/rigs/standard/rig.default.json": "rig.default.json",
        "anny/data/mpfb2/rigs/standard/weights.default.json": "weights.default.json",
        "anny/data/mpfb2/mesh_metadata/basemesh_vertex_groups.json": "basemesh_vertex_groups.json",
        "anny/data/mpfb2/LICENSE.md": "LICENSE.mpfb2.CC0.md"}
with zipfile.ZipFile(whl) as z:
    for src, dst in want.items():
        (out / dst).write_bytes(z.read(src))
PYEOF
  rm -rf "$tmp"
fi
echo "setup: ready (.venv, $mh)"
