#!/usr/bin/env bash
# Build bodycast's images (Dockerfile: one per kind of service, sharing their lower layers) on
# this host, reusing the layer cache. No registry is needed: the base comes from base-image.sh.
#   bash docker/build-images.sh                     core sensor rigger viewer (what the sender
#                                                   and receiver profiles use)
#   bash docker/build-images.sh taps device         the Foxglove/Rerun taps, the pose service
# Prints each image's build time and size.
set -euo pipefail
cd "$(dirname "$0")/.."
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(core sensor rigger viewer)
bash docker/base-image.sh
export DOCKER_BUILDKIT=${DOCKER_BUILDKIT:-0}   # the classic builder: no buildx plugin needed
for t in "${targets[@]}"; do
  t0=$(date +%s.%N)
  nice -n 19 docker build -q --target "$t" -t "bodycast-$t:latest" . >/dev/null
  size=$(docker image inspect -f '{{.Size}}' "bodycast-$t:latest")
  awk -v t="$t" -v a="$t0" -v b="$(date +%s.%N)" -v s="$size" \
    'BEGIN { printf "built bodycast-%s:latest in %.0f s, %.2f GB\n", t, b - a, s / 1e9 }'
done
