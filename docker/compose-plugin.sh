#!/usr/bin/env bash
# Make `docker compose` (the Compose v2 plugin) available when the Docker CLI has none: Debian 12
# packages only docker-compose 1.29, so take the plugin from Debian 13's docker-compose package
# (a static Go binary; pinned by version and checksum) into ~/.docker/cli-plugins. Idempotent;
# does nothing where `docker compose version` already answers or Docker is absent.
set -euo pipefail
command -v docker >/dev/null || exit 0
docker compose version >/dev/null 2>&1 && exit 0
VER=2.26.1-4
SHA=47681197cb2b1ab88206b42a1a92fc75f50d9530a6322d03494a473eed0408ea
URL=https://deb.debian.org/debian/pool/main/d/docker-compose/docker-compose_${VER}_amd64.deb
dest=${DOCKER_CONFIG:-$HOME/.docker}/cli-plugins
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
echo "setup: installing the Compose v2 plugin (Debian docker-compose $VER) -> $dest"
curl -fsSL --retry 3 -o "$tmp/c.deb" "$URL"
echo "$SHA  $tmp/c.deb" | sha256sum -c --quiet
dpkg-deb -x "$tmp/c.deb" "$tmp/x"
mkdir -p "$dest"
install -m 755 "$tmp/x/usr/libexec/docker/cli-plugins/docker-compose" "$dest/docker-compose"
docker compose version
