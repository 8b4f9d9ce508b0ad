#!/usr/bin/env bash
# One-time (and idempotent, < 10 s when nothing changed) set-up of a fresh machine:
# Debian packages VTK/open3d need, the .venv with pinned packages, and the demo person's assets.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}

need=()
for pkg in libgl1 libgomp1 libusb-1.0-0 libegl1 iproute2 xvfb xdotool libjs-three chromium; do  # xvfb, xdotool: the viewer's desktop test; libjs-three: the web page's three.js; chromium: its tests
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
want=$(cat requirements.txt requirements/*.txt pyproject.toml | sha256sum | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  echo "setup: installing Python packages (pinned in requirements.txt)"
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -r requirements.txt
  .venv/bin/python -m pip install -q --no-deps -e .
  echo "$want" > "$stamp"
fi

# The device-and-pose environment (.venv-device): the camera SDKs (pyk4a-bundle, pyrealsense2)
# and the pose model (mediapipe) are built against numpy 1.x; the main .venv keeps numpy 2 for
# open3d/VTK/numba. Everything it needs is pinned in requirements-device.txt (installed --no-deps);
# `bodycast sensor --source k4a|realsense|kinect2` and `bodycast pose` switch to it by themselves.
[ -x .venv-device/bin/python ] || { echo "setup: creating .venv-device"; $PY -m venv .venv-device; }
dstamp=.venv-device/.bodycast-stamp
dwant=$(cat requirements-device.txt pyproject.toml | sha256sum | cut -d' ' -f1)
if [ "$(cat "$dstamp" 2>/dev/null)" != "$dwant" ]; then
  echo "setup: installing the device environment (pinned in requirements-device.txt)"
  .venv-device/bin/python -m pip install -q --upgrade pip
  .venv-device/bin/python -m pip install -q --no-deps -r requirements-device.txt
  .venv-device/bin/python -m pip install -q --no-deps -e .
  echo "$dwant" > "$dstamp"
fi

bash scripts/fetch-person.sh .assets/makehuman
# where Docker is installed: `docker compose` (v2) beside Debian's docker-compose 1.29
bash docker/compose-plugin.sh || echo "setup: no Compose v2 plugin (docker-compose 1.29 still works)" >&2
echo "setup: ready (.venv, .venv-device, .assets/makehuman)"
