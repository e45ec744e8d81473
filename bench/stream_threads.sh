#!/usr/bin/env bash
# The pose stream and the compute pool under sketchface-load (HTTP, closed
# loop, the built-in smile): full Draco meshes, pose stream frames and no
# mesh, at 1/16/64 connections, with the pool (--threads, default: online
# CPUs) and with posing on the loop (--threads 0).
#   bench/stream_threads.sh [BUILD_DIR] [SECONDS] [THREADS...]
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build-bench}
secs=${2:-5}
shift $(( $# > 2 ? 2 : $# ))
threads=("$@")
[ ${#threads[@]} -gt 0 ] || threads=("$(nproc)" 0)
load="$build/bench/sketchface-load"
tmp=$(mktemp -d)
pid=
trap '[ -n "$pid" ] && kill $pid 2>/dev/null; wait 2>/dev/null; rm -rf "$tmp"' EXIT
echo "HTTP, closed loop, two front-view lip strokes (a smile), ict-generic; $secs s per row; $(nproc) CPUs."
echo
echo "| threads | mesh | connections | req/s | p50 ms | p90 ms | p99 ms | errors | bytes/reply |"
echo "|---|---|---|---|---|---|---|---|---|"
for n in "${threads[@]}"; do
  "$build/server/sketchfaced" --listen 127.0.0.1:0 --models "$tmp" --access-log off \
    --data "$tmp" --threads "$n" 2>"$tmp/log" &
  pid=$!
  for _ in $(seq 600); do grep -q ready "$tmp/log" && break; sleep 0.1; done
  port=$(sed -n 's/.*HTTP on port \([0-9]*\).*/\1/p' "$tmp/log")
  for fmt in draco stream none; do
    for conns in 1 16 64; do
      "$load" --http --port "$port" --format "$fmt" --connections "$conns" --duration "$secs" \
        --json | python3 -c '
import json, sys
r = json.load(sys.stdin)
l = r["latency_ms"]
print("| %s | %s | %d | %.0f | %.2f | %.2f | %.2f | %d | %.0f |" % (
    sys.argv[1], sys.argv[2], r["connections"], r["req_per_s"], l["p50"], l["p90"], l["p99"],
    r["errors"], r["bytes_received"] / max(r["requests"], 1)))' "$n" "$fmt"
    done
  done
  kill $pid; wait $pid 2>/dev/null || true; pid=
  rm -f "$tmp/log"
done
