#!/usr/bin/env bash
# Build the local base image bodycast-base:bookworm without any container registry:
# debootstrap a minimal Debian 12 from Debian's packages and `docker import` it. The host's CA
# bundle goes in, so pip inside builds trusts the same TLS chain as the host. Idempotent.
set -euo pipefail
IMG=bodycast-base:bookworm
if docker image inspect "$IMG" >/dev/null 2>&1; then echo "base image $IMG present"; exit 0; fi
ROOTFS=${BODYCAST_ROOTFS:-/var/tmp/bodycast-rootfs}
command -v debootstrap >/dev/null || { apt-get update -qq; DEBIAN_FRONTEND=noninteractive apt-get install -y -qq debootstrap >/dev/null; }
if [ ! -x "$ROOTFS/usr/bin/python3" ]; then
  echo "debootstrap: Debian bookworm minbase -> $ROOTFS"
  debootstrap --variant=minbase \
    --include=python3,python3-venv,libgl1,libgomp1,libusb-1.0-0,libegl1,ca-certificates,iproute2 \
    bookworm "$ROOTFS" http://deb.debian.org/debian
fi
cp /etc/ssl/certs/ca-certificates.crt "$ROOTFS/etc/ssl/certs/ca-certificates.crt"
tar -C "$ROOTFS" -c . | docker import -c 'ENV LANG=C.UTF-8' - "$IMG"
echo "built $IMG"
