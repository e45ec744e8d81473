#!/usr/bin/env bash
# Throughput and latency of sketchfaced over loopback, measured with
# sketchface-load: both transports, with Draco meshes and without a mesh,
# closed loop, then an open-loop run at a fixed rate.
#   bench/server_load.sh [BUILD_DIR] [SECONDS]
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build-bench}
secs=${2:-5}
tmp=$(mktemp -d)
"$build/server/sketchfaced" --listen 127.0.0.1:0 --listen-binary 127.0.0.1:0 \
  --models "$tmp" --data "$tmp/data" --access-log off 2>"$tmp/log" &
pid=$!
trap 'kill $pid 2>/dev/null; wait 2>/dev/null; rm -rf "$tmp"' EXIT
for _ in $(seq 600); do grep -q ready "$tmp/log" && break; sleep 0.1; done
http=$(sed -n 's/.*HTTP on port \([0-9]*\).*/\1/p' "$tmp/log")
bin=$(sed -n 's/.*binary protocol on port \([0-9]*\).*/\1/p' "$tmp/log")
load="$build/bench/sketchface-load"
row() { # transport port format connections [rate]
  local args=(--"$1" --port "$2" --format "$3" --connections "$4" --duration "$secs" --json)
  [ -n "${5:-}" ] && args+=(--rate "$5")
  "$load" "${args[@]}" | python3 -c '
import json, sys
r = json.load(sys.stdin)
l = r["latency_ms"]
print("| %s | %s | %d | %s | %.0f | %.2f | %.2f | %.2f | %.2f | %d | %.0f |" % (
    r["transport"], sys.argv[1], r["connections"], sys.argv[2] or "closed", r["req_per_s"],
    l["p50"], l["p90"], l["p99"], l["max"], r["errors"],
    r["bytes_received"] / max(r["requests"], 1)))' "$3" "${5:-}"
}
echo "Built-in request: two front-view lip strokes (a smile), ict-generic; $secs s per row."
echo
echo "| transport | mesh | connections | rate | req/s | p50 ms | p90 ms | p99 ms | max ms | errors | bytes/reply |"
echo "|---|---|---|---|---|---|---|---|---|---|---|"
for t in http binary; do
  port=$http; [ $t = binary ] && port=$bin
  row $t "$port" none 1
  row $t "$port" none 8
  row $t "$port" draco 1
  row $t "$port" draco 8
done
row http "$http" draco 8 100
row http "$http" none 8 1000
