#!/usr/bin/env bash
# Issue 7's per-request targets with the benchmark's requests (108 sets of
# 4 strokes x 50 points, cycled): pose stream frames (?mesh=stream / binary
# mesh format 3) and full Draco meshes, p50 at 1 connection and req/s at 64,
# plus the server's /metrics stages per request, for each server variant
# back to back (A/B on the same build, same machine):
#   bench/stream_latency.sh [BUILD_DIR] [SECONDS] ["OPTIONS A" "OPTIONS B" ...]
# default variants: "" (templated raw frames) and "--draco-stream-entropy".
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build-bench}
secs=${2:-3}
shift $(( $# > 2 ? 2 : $# ))
variants=("$@")
[ ${#variants[@]} -gt 0 ] || variants=("" "--draco-stream-entropy")
tmp=$(mktemp -d)
results=/dev/null
bench_pids=()
trap 'for p in "${bench_pids[@]}"; do kill "$p" 2>/dev/null || true; done; wait 2>/dev/null; rm -rf "$tmp"' EXIT
. bench/lib.sh
mkdir -p "$tmp/models"
"$build/server/sketchface-train" -q characters/ict-generic -o "$tmp/models/ict-generic.skfm"
requests=$tmp/requests.jsonl
"$build/bench/sketchface-bench-requests" "$tmp/models/ict-generic.skfm" 50 >"$requests"
echo "$(nproc) CPUs, load average $(cut -d' ' -f1-3 /proc/loadavg), $secs s per row"
echo
echo "| server options | reply | transport | connections | req/s | p50 ms | p99 ms | bytes/reply |"
echo "|---|---|---|---|---|---|---|---|"
stage_lines=()
for v in "${variants[@]}"; do
  # shellcheck disable=SC2086
  start_server s --characters characters $v
  for fmt in stream draco; do
    for t in binary http; do
      for c in 1 64; do
        [ "$fmt" = draco ] && [ "$t" = http ] && continue
        port=$s_bin; [ "$t" = http ] && port=$s_http
        before=$(curl -s "http://127.0.0.1:$s_http/metrics")
        row=$("$build/bench/sketchface-load" --"$t" --port "$port" --connections "$c" --duration "$secs" \
              --format "$fmt" --requests-file "$requests" --json)
        after=$(curl -s "http://127.0.0.1:$s_http/metrics")
        python3 -c 'import json, sys
r = json.loads(sys.argv[1]); l = r["latency_ms"]
print("| %s | %s | %s | %d | %.0f | %.2f | %.2f | %.0f |" % (sys.argv[2] or "(default)", sys.argv[3],
      sys.argv[4], r["connections"], r["req_per_s"], l["p50"], l["p99"], r["bytes_received"] / max(r["requests"], 1)))' \
          "$row" "$v" "$fmt" "$t"
        if [ "$c" = 1 ] && [ "$t" = binary ]; then
          stage_lines+=("$(python3 -c 'import re, sys
def read(text):
    m = {}
    for line in text.splitlines():
        g = re.match(r"^(\w+)(\{[^}]*\})? ([0-9.eE+-]+)$", line.strip())
        if g: m[g.group(1) + (g.group(2) or "")] = float(g.group(3))
    return m
a, b = read(sys.argv[1]), read(sys.argv[2])
d = lambda k: b.get(k, 0) - a.get(k, 0)
n = d("sketchface_poses_total") or 1
st = [d("sketchface_pose_stage_seconds_total{stage=\"%s\"}" % s) / n * 1e3 for s in ("labelling", "completion", "mesh", "encoding")]
print("| %s | %s | %s |" % (sys.argv[3] or "(default)", sys.argv[4], " | ".join("%.3f" % x for x in st)))' \
            "$before" "$after" "$v" "$fmt")")
        fi
      done
    done
  done
  stop_server "$s_pid"
done
echo
echo "Server /metrics per request, binary, 1 connection (ms):"
echo
echo "| server options | reply | labelling | completion | mesh | encoding |"
echo "|---|---|---|---|---|---|"
printf '%s\n' "${stage_lines[@]}"
