#!/usr/bin/env bash
# Set up, then run the whole pipeline end to end on this machine:
#   synthetic Kinect session (rendered once, cached) -> replay at 30 fps -> segmenter -> rigger
#   -> streamer -> viewer (headless) -> out/demo.mp4, with a bandwidth tap on the way.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${BODYCAST_DEMO_OUT:-out}
mkdir -p "$OUT/logs"
phases="$OUT/logs/phases.tsv"  # "phase<TAB>unix s" as each phase starts: scripts/demo_figures.py reads it
phase() { printf '%s\t%s\n' "$1" "$(date +%s.%N)" >>"$phases"; }
: >"$phases"
phase "set-up"
bash scripts/setup.sh
. .venv/bin/activate
export PYTHONUNBUFFERED=1
rec="$OUT/demo.mcap"

phase "session (rendered once, cached)"
echo "== 1/4 the scripted capture session (synthetic Kinect v2 streams; cached once rendered)"
# the walking legs follow the CMU walk where the third-party data is there (../shared/data, or
# $BODYCAST_DATA); without it the demo falls back to the sensor's procedural walk
bvh="${BODYCAST_DATA:-../shared/data}/bvh/131_01.bvh"
gait=()
[ -f "$bvh" ] && gait=(--gait "$bvh")
bodycast sensor --source synthetic --session default --color-jpeg "${gait[@]}" --record "$rec"
bodycast info "$rec"

phase "services start"
echo "== 2/4 starting segmenter, rigger, streamer, viewer, tap (logs in $OUT/logs)"
pids=()
cleanup() { for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done; wait 2>/dev/null || true; }
trap cleanup EXIT
for svc in segmenter rigger streamer; do
  bodycast "$svc" >"$OUT/logs/$svc.log" 2>&1 & pids+=($!)
done
bodycast tap --prometheus "${BODYCAST_DEMO_METRICS_PORT:-9109}" >"$OUT/logs/tap.log" 2>&1 & pids+=($!)
bodycast viewer --output "$OUT/demo.mp4" --duration "${BODYCAST_DEMO_SECONDS:-15}" --wait-s 60 \
  >"$OUT/logs/viewer.log" 2>&1 & viewer=$!
sleep 3  # let every service bind and connect before the replay starts

phase "replay, build, video"
echo "== 3/4 replaying the session at 30 fps into the pipeline"
bodycast replay "$rec" --settle 1 --restamp >"$OUT/logs/replay.log" 2>&1 &
replay=$!; pids+=($replay)
bodycast topic bw net.skeleton --duration 8 --window 8 2>/dev/null | tail -1 | sed 's/^/net.skeleton bandwidth: /' || true
wait "$viewer" || { echo "viewer failed, see $OUT/logs/viewer.log"; tail -20 "$OUT/logs/viewer.log"; exit 1; }

phase "end"
echo "== 4/4 results"
curl -s "localhost:${BODYCAST_DEMO_METRICS_PORT:-9109}/metrics" 2>/dev/null \
  | grep -E '^bodycast_topic_bytes_total\{topic="net\.|^bodycast_topic_messages_total\{topic="net\.' || true
echo "video: $OUT/demo.mp4"
python scripts/demo_figures.py "$OUT" || true
