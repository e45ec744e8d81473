#!/usr/bin/env bash
# Morph-weights replies (docs/morph-weights.md), the issue-21 figures in one
# run on one machine: bytes per pose reply by format, pose throughput at 64
# connections (sketchface-load, binary port, the benchmark's 108 stroke
# sets) for weights against no mesh, pose stream and Draco, the session
# fan-out to CLIENTS WebSocket clients with weights frames against stream
# frames, and what building and sending basis.glb costs. One JSON line per
# row into bench/results-weights.json, a table on stdout.
#   bench/weights.sh [BUILD_DIR] [SECONDS] [CLIENTS]
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build-bench}
secs=${2:-10}
clients=${3:-1000}
results=bench/results-weights.json
: >"$results"
source bench/lib.sh
bench_tmp
models_and_requests
start_server s --max-participants $((clients + 8))

# Bytes: one stroke set's reply in each form, HTTP bodies and binary frames.
url="http://127.0.0.1:$s_http/v1/characters/ict-generic"
one=$(head -1 "$requests")
for q in "Accept: application/x-draco|" "Accept: application/x-draco|?mesh=stream" \
         "Accept: application/octet-stream|?mesh=weights"; do
  IFS='|' read -r accept query <<<"$q"
  n=$(printf '%s' "$one" | curl -s -H 'Content-Type: application/json' -H "$accept" \
        --data-binary @- "$url/pose$query" | wc -c)
  emit "{\"section\":\"bytes\",\"label\":\"http ${query:-?mesh=full}\",\"bytes\":$n}"
  echo "HTTP body ${query:-?mesh=full}: $n bytes"
done
t0=$(date +%s.%N)
glb=$(curl -s "$url/basis.glb" | wc -c)
t1=$(date +%s.%N)
again=$(curl -s -o /dev/null -w '%{time_total}' "$url/basis.glb")
ms=$(awk -v a="$t0" -v b="$t1" 'BEGIN {printf "%.0f", (b - a) * 1000}')
emit "{\"section\":\"basis\",\"bytes\":$glb,\"first_ms\":$ms,\"cached_s\":$again}"
echo "basis.glb: $glb bytes, first request ${ms} ms (built), again ${again} s (cached)"
t0=$(date +%s.%N)
packed=$(curl -s "$url/basis.glb?compress=meshopt" | wc -c)
t1=$(date +%s.%N)
ms=$(awk -v a="$t0" -v b="$t1" 'BEGIN {printf "%.0f", (b - a) * 1000}')
emit "{\"section\":\"basis\",\"compress\":\"meshopt\",\"bytes\":$packed,\"first_ms\":$ms}"
echo "basis.glb?compress=meshopt: $packed bytes, first request ${ms} ms (built)"

# Throughput: closed loop, 64 connections, the binary port.
for format in none weights stream draco; do
  load_row pose "$format" binary "$s_bin" 64 "$format" "$requests" >/dev/null
done
python3 - "$results" <<'PY'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
pose = {r["label"]: r for r in rows if r.get("section") == "pose"}
for k in ("none", "weights", "stream", "draco"):
    r = pose[k]
    print("pose %-8s %7.0f req/s  p50 %.2f ms  p99 %.2f ms  %6d bytes/reply, %d errors" % (
        k, r["req_per_s"], r["latency_ms"]["p50"], r["latency_ms"]["p99"], r["bytes_per_reply"],
        r["errors"]["total"] if isinstance(r.get("errors"), dict) else 0))
print("weights / none = %.3f" % (pose["weights"]["req_per_s"] / pose["none"]["req_per_s"]))
PY
stop_server "$s_pid"

# Fan-out: one editor, CLIENTS participants, weights frames then stream frames.
for mode in --weights --stream; do
  row=$(bash bench/fanout.sh "$build" "$clients" 100 "$mode")
  emit "{\"section\":\"fanout\",\"mode\":\"$mode\",\"clients\":$clients,\"result\":$row}"
  echo "fan-out $mode to $clients clients: $row"
done
