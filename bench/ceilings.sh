#!/usr/bin/env bash
# The performance suite of issue 7: our figures next to their physical
# ceilings and peers, all on loopback, each row a JSON line in RESULTS.
#   bench/ceilings.sh [BUILD_DIR] [RESULTS.jsonl]   (bench/run.sh runs it)
# BENCH_SECONDS (default 3) per load row; WRK_THREADS (default 1). Items:
# 1 bench/pose_load.sh, 2a sketchface-draco-ceiling (here), 2b/2c
# bench/http_peers.sh, 3 bench/stages.sh, 5 bench/memory.sh, 6
# bench/animation.sh, 7 bench/fanout.sh (the fanout branch's; skipped when
# absent), 8 bench/scaling.sh. Item 4 (Draco settings) is sketchface-draco.
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build-bench}
results=${2:-/dev/null} # the rows are printed either way
secs=${BENCH_SECONDS:-3}
tmp=$(mktemp -d)
bench_pids=()
cleanup() {
  for pid in "${bench_pids[@]}"; do kill "$pid" 2>/dev/null || true; done
  wait 2>/dev/null || true
  rm -rf "$tmp"
}
trap cleanup EXIT
for f in lib pose_load stages http_peers memory animation scaling; do
  # shellcheck source=/dev/null
  . "bench/$f.sh"
done
for tool in wrk nginx curl; do
  command -v $tool >/dev/null || echo "bench: $tool not installed (bash deploy/install-deps.sh): its rows are skipped" >&2
done

echo "### models and requests"
models_and_requests

start_server s --characters characters
bench_pids+=("$s_pid")

echo "### 2a. Draco's own encode time for a posed mesh (reused encoder)"
head -1 "$requests" | curl -s -H 'Content-Type: application/json' -H 'Accept: application/octet-stream' \
  --data-binary @- -o "$tmp/posed.raw" "http://127.0.0.1:$s_http/v1/characters/ict-generic/pose"
"$build/bench/sketchface-draco-ceiling" characters/ict-generic "$tmp/posed.raw" 50 |
  python3 -c 'import json, sys; r = json.load(sys.stdin); r.update(section="draco_ceiling"); print(json.dumps(r))' |
  tee -a "$results"

echo "### 3. per-stage cost"
stages
echo "### 1. pose throughput and latency"
pose_load
echo "### 2b/2c. HTTP peers (nginx)"
http_peers
echo "### 6. animation"
animation
echo "### 8. scaling"
scaling
stop_server "$s_pid"
echo "### 5. memory"
memory

echo "### 7. fan-out"
if [ -f bench/fanout.sh ]; then
  # The fanout branch's script: bench/fanout.sh BUILD_DIR prints one JSON line.
  line=$(bash bench/fanout.sh "$build" | grep '^{' | tail -1 || true)
  if [ -n "$line" ]; then
    python3 -c 'import json, sys; r = json.loads(sys.argv[1]); r.update(section="fanout"); print(json.dumps(r))' "$line" |
      tee -a "$results"
  else
    emit '{"section":"fanout","available":false,"note":"bench/fanout.sh printed no JSON line"}'
  fi
else
  emit '{"section":"fanout","available":false,"note":"bench/fanout.sh is not in this tree"}'
  echo "not available (bench/fanout.sh is not in this tree)"
fi
