#!/usr/bin/env bash
# Build the local base image bodycast-base:bookworm-r2 without any container registry:
# debootstrap a minimal Debian 12 from Debian's packages and `docker import` it. The host's CA
# bundle goes in (and nothing graphical: Mesa is added by the images that render, Dockerfile), so pip inside builds trusts the same TLS chain as the host. Idempotent.
set -euo pipefail
# the revision (-r2) changes with the package list, so a host with an older base builds the new one
IMG=bodycast-base:bookworm-r2
if docker image inspect "$IMG" >/dev/null 2>&1; then echo "base image $IMG present"; exit 0; fi
ROOTFS=${BODYCAST_ROOTFS:-/var/tmp/bodycast-rootfs-r2}
command -v debootstrap >/dev/null || { apt-get update -qq; DEBIAN_FRONTEND=noninteractive apt-get install -y -qq debootstrap >/dev/null; }
if [ ! -x "$ROOTFS/usr/bin/python3" ]; then
  echo "debootstrap: Debian bookworm minbase -> $ROOTFS (about a minute; log: $ROOTFS.log)"
  debootstrap --variant=minbase \
    --include=python3,python3-venv,libgomp1,libusb-1.0-0,ca-certificates,iproute2 \
    bookworm "$ROOTFS" http://deb.debian.org/debian >"$ROOTFS.log" 2>&1 || { tail -20 "$ROOTFS.log"; exit 1; }
fi
cp /etc/ssl/certs/ca-certificates.crt "$ROOTFS/etc/ssl/certs/ca-certificates.crt"
tar -C "$ROOTFS" -c . | docker import -c 'ENV LANG=C.UTF-8' - "$IMG" >/dev/null
echo "built $IMG"
