#!/usr/bin/env bash
# Shared-session fan-out: 200 WebSocket clients in one session and one
# editor (sketchface-fanout); edit sent -> the last client holding the new
# pose, p50/p99 over 200 edits. Prints one line of JSON.
#   bench/fanout.sh [BUILD_DIR] [CLIENTS] [EDITS] [--stream]   (--stream: participants
#   join with ?mesh=stream, as the browser client does)
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build-bench}
clients=${2:-200}
edits=${3:-200}
mode=${4:-}
tmp=$(mktemp -d)
# The default --max-participants (64) is below the bench's clients.
"$build/server/sketchfaced" --listen 127.0.0.1:0 --models "$tmp" --data "$tmp/data" \
  --max-participants $((clients + 8)) --access-log off 2>"$tmp/log" &
pid=$!
trap 'kill $pid 2>/dev/null; wait 2>/dev/null; rm -rf "$tmp"' EXIT
for _ in $(seq 600); do grep -q ready "$tmp/log" && break; sleep 0.1; done
http=$(sed -n 's/.*HTTP on port \([0-9]*\).*/\1/p' "$tmp/log")
[ -n "$http" ] || { cat "$tmp/log" >&2; exit 1; }
${FANOUT_WRAP:-} "$build/bench/sketchface-fanout" --port "$http" --clients "$clients" --edits "$edits" $mode --json
