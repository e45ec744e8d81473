#!/usr/bin/env bash
# Loop per core vs compute pool (issue 7: "a worker thread per core with its
# own epoll, or an event loop plus a compute pool - measure which is
# better"). Three sketchfaced processes, up side by side, each measured in
# turn per row so that drift on a shared machine hits them alike:
#   pool-2  one event loop + 2 compute threads (--threads 2, the default here)
#   loops-2 two event loops on two threads, SO_REUSEPORT (--loops 2)
#   loops-2-rr  the same, loop 0 dealing connections round-robin
#           (--loops 2 --loops-handoff) instead of the kernel's hash
#   loop-1  one event loop posing itself (--threads 0): the one-core reference
# Replies draco, stream (?mesh=stream / --format stream) and none, at 1, 16
# and 64 connections, with wrk (JSON POSTs of the 108 stroke sets,
# bench/wrk_pose.lua) and sketchface-load (binary frames over HTTP, the
# same requests): req/s, p50/p99; then each server's RSS.
#   bench/loops_vs_pool.sh [BUILD_DIR] [RESULTS.jsonl]   (bench/run.sh runs it)
# BENCH_SECONDS (default 3) per row; LOOPS_TOOLS (default "wrk load").
# Rows are JSON lines (section "loops"), printed and appended to RESULTS.
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build-bench}
out=${2:-/dev/null}
secs=${BENCH_SECONDS:-3}
tools=${LOOPS_TOOLS:-wrk load}
# shellcheck source=/dev/null
. bench/lib.sh
bench_tmp
results=$tmp/loops.jsonl # lib.sh's emit writes here; copied to OUT at the end
: >"$results"
[ -d "$build" ] || meson setup "$build" --buildtype=release >/dev/null
meson compile -C "$build" >/dev/null
command -v wrk >/dev/null || { echo "bench: wrk not installed: its rows are skipped" >&2; tools=${tools//wrk/}; }

models_and_requests

designs=(pool-2 loops-2 loops-2-rr loop-1)
start_server pool2 --threads 2 --data "$tmp"
start_server loops2 --loops 2 --data "$tmp"
start_server loops2rr --loops 2 --loops-handoff --data "$tmp"
start_server loop1 --threads 0 --data "$tmp"
port_of() {
  case $1 in pool-2) echo "$pool2_http" ;; loops-2) echo "$loops2_http" ;;
             loops-2-rr) echo "$loops2rr_http" ;; *) echo "$loop1_http" ;; esac
}
pid_of() {
  case $1 in pool-2) echo "$pool2_pid" ;; loops-2) echo "$loops2_pid" ;;
             loops-2-rr) echo "$loops2rr_pid" ;; *) echo "$loop1_pid" ;; esac
}

# The server's CPU time so far (user + system, all threads), in ms: per
# request, it is the cost of each design with less of the shared machine's
# noise than req/s.
cpu_ms() { awk -v hz="$(getconf CLK_TCK)" '{print ($14 + $15) * 1000 / hz}' "/proc/$1/stat"; }
add_cpu() { # CPU_BEFORE CPU_AFTER [SPLIT_BEFORE SPLIT_AFTER]: into the last row
  python3 - "$results" "$@" <<'PY'
import json, sys
lines = open(sys.argv[1]).read().splitlines()
r = json.loads(lines[-1])
r["server_cpu_ms_per_request"] = round((float(sys.argv[3]) - float(sys.argv[2])) / max(r["requests"], 1), 3)
if len(sys.argv) > 5 and sys.argv[4] and sys.argv[5]:
    r["pose_replies_per_loop"] = [b - a for a, b in zip(json.loads(sys.argv[4]), json.loads(sys.argv[5]))]
lines[-1] = json.dumps(r)
open(sys.argv[1], "w").write("\n".join(lines) + "\n")
PY
}

# Each loop's pose replies so far, "[n0, n1]" (its own /metrics, asked on a
# connection its /healthz names): how the work was spread.
spread_of() { # PORT
  python3 - "$1" <<'PY'
import http.client, json, re, sys
seen = {}
for _ in range(200):
    c = http.client.HTTPConnection("127.0.0.1", int(sys.argv[1]), timeout=10)
    c.request("GET", "/healthz")
    loop = json.loads(c.getresponse().read())["loop"]
    if loop not in seen:
        c.request("GET", "/metrics")
        text = c.getresponse().read().decode()
        seen[loop] = sum(int(n) for n in re.findall(r'requests_total\{route="pose",status="200"\} (\d+)', text))
    c.close()
    if len(seen) == 2:
        break
print(json.dumps([seen.get(i) for i in range(2)]))
PY
}
echo "### loop per core vs compute pool ($(nproc) cores, $secs s per row; load generator on the same cores)"
# reply | Accept for wrk | sketchface-load --format | query for wrk
replies=("draco|application/x-draco|draco|" "stream|application/x-draco|stream|?mesh=stream"
         "none|application/json|none|")
for line in "${replies[@]}"; do
  IFS='|' read -r reply accept format query <<<"$line"
  for c in 1 16 64; do
    for tool in $tools; do
      for d in "${designs[@]}"; do
        port=$(port_of "$d")
        split0=
        [ "${d#loops}" != "$d" ] && split0=$(spread_of "$port")
        cpu0=$(cpu_ms "$(pid_of "$d")") n0=$(wc -l <"$results")
        if [ "$tool" = wrk ]; then
          wrk_row loops "$d $reply" "$c" "http://127.0.0.1:$port/v1/characters/ict-generic/pose$query" \
            "$requests" "$accept" >/dev/null
        else
          load_row loops "$d $reply" http "$port" "$c" "$format" "$requests" >/dev/null || true
        fi
        if [ "$(wc -l <"$results")" -gt "$n0" ]; then
          add_cpu "$cpu0" "$(cpu_ms "$(pid_of "$d")")" "$split0" "$([ -n "$split0" ] && spread_of "$port")"
        fi
        echo "$reply $c connections $tool $d: $(tail -1 "$results" | python3 -c 'import json, sys
r = json.loads(sys.stdin.read()); l = r["latency_ms"]
print("%.0f req/s, p50 %.2f ms, p99 %.2f ms, server CPU %.2f ms/request%s" % (r["req_per_s"],
      l["p50"], l["p99"], r["server_cpu_ms_per_request"],
      ", replies per loop %s" % r["pose_replies_per_loop"] if "pose_replies_per_loop" in r else ""))' \
          2>/dev/null || echo failed)"
      done
    done
  done
done
spread=$(spread_of "$loops2_http") spread_rr=$(spread_of "$loops2rr_http")
echo "pose replies per loop: loops-2 $spread, loops-2-rr $spread_rr"
for d in "${designs[@]}"; do
  pid=$(pid_of "$d")
  extra=
  [ "$d" = loops-2 ] && extra=",\"pose_replies_per_loop\":$spread"
  [ "$d" = loops-2-rr ] && extra=",\"pose_replies_per_loop\":$spread_rr"
  emit "$(awk -v d="$d" -v extra="$extra" '/^VmRSS/ {r = $2} /^VmHWM/ {h = $2} /^Threads/ {t = $2}
    END {printf "{\"section\":\"loops\",\"label\":\"%s memory\",\"rss_kb\":%d,\"hwm_kb\":%d,\"threads\":%d%s}", d, r, h, t, extra}' \
    "/proc/$pid/status")"
done
cat "$results" >>"$out"
echo
python3 bench/loops_table.py "$results"
