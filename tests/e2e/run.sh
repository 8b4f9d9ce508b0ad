#!/usr/bin/env bash
# CI's container stage (after the unit suite): build the images (layer cache reused), then run
# tests/e2e/test_two_hosts.py, sender and receiver as two compose projects with CURVE on. Prints
# that it was skipped, and why, when no Docker Engine answers. Extra arguments go to pytest.
#   bash tests/e2e/run.sh                        with `docker compose` (v2), else docker-compose
#   BODYCAST_COMPOSE=docker-compose bash tests/e2e/run.sh    with docker-compose 1.29
set -euo pipefail
cd "$(dirname "$0")/../.."
if ! err=$(docker info 2>&1 >/dev/null); then
  echo "e2e: skipped: no Docker Engine answers (docker info: $(echo "$err" | tail -1))"
  exit 0
fi
bash scripts/setup.sh >/dev/null
t0=$(date +%s)
echo "e2e: building the images (docker/build-images.sh)"
bash docker/build-images.sh core sensor rigger viewer device
t1=$(date +%s)
echo "e2e: images ready in $((t1 - t0)) s; two hosts up (tests/e2e/test_two_hosts.py)"
BODYCAST_E2E=1 PYTHONUNBUFFERED=1 .venv/bin/python -m pytest tests/e2e -v -s -p no:cacheprovider --timeout 1800 "$@"
echo "e2e: passed; images $((t1 - t0)) s, test $(( $(date +%s) - t1 )) s"
