#!/usr/bin/env bash
# Shared-session fan-out: 200 WebSocket clients in one session and one
# editor (sketchface-fanout); edit sent -> the last client holding the new
# pose, p50/p99 over 200 edits. Prints one line of JSON (with the server's
# CPU ms per edit, joins included).
#   bench/fanout.sh [BUILD_DIR] [CLIENTS] [EDITS] [--stream|--weights]   (participants
#   join with ?mesh=stream or ?mesh=weights, as the browser client does)
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build-bench}
clients=${2:-200}
edits=${3:-200}
mode=${4:-}
tmp=$(mktemp -d)
# The default --max-participants (64) is below the bench's clients.
"$build/server/sketchfaced" --listen 127.0.0.1:0 --models "$tmp" --data "$tmp/data" \
  --max-participants $((clients + 8)) --max-connections $((clients + 64)) \
  --max-connections-per-ip $((clients + 64)) --access-log off 2>"$tmp/log" &
pid=$!
trap 'kill $pid 2>/dev/null; wait 2>/dev/null; rm -rf "$tmp"' EXIT
for _ in $(seq 600); do grep -q ready "$tmp/log" && break; sleep 0.1; done
http=$(sed -n 's/.*HTTP on port \([0-9]*\).*/\1/p' "$tmp/log")
[ -n "$http" ] || { cat "$tmp/log" >&2; exit 1; }
# The server's CPU time (user + system, all its threads) over the joins and
# edits, per edit: a figure the shared machine's noise hardly moves.
cpu() { awk '{print $14 + $15}' "/proc/$pid/stat"; }
c0=$(cpu)
out=$(${FANOUT_WRAP:-} "$build/bench/sketchface-fanout" --port "$http" --clients "$clients" --edits "$edits" $mode --json)
c1=$(cpu)
ms=$(awk -v t=$((c1 - c0)) -v hz="$(getconf CLK_TCK)" -v n="$edits" 'BEGIN {printf "%.2f", t * 1000 / hz / (n + 10)}')
echo "${out%\}}, \"server_cpu_ms_per_edit\": $ms}"
