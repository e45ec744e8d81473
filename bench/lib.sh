# Shared by the bench/*.sh scripts (sourced): a server on free loopback
# ports, wrk and sketchface-load rows as JSON lines, free ports for peers.
# Expects $build, $tmp and $results (the JSON-lines file every row goes to).

# A free loopback TCP port (the kernel's pick; released just before use).
free_port() {
  python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}

# start_server NAME [sketchfaced options...]: sets ${NAME}_pid, ${NAME}_http, ${NAME}_bin.
start_server() {
  local name=$1; shift
  local log="$tmp/$name.log"
  mkdir -p "$tmp/models"
  "$build/server/sketchfaced" --listen 127.0.0.1:0 --listen-binary 127.0.0.1:0 \
    --models "$tmp/models" --data "$tmp/data-$name" --access-log off "$@" 2>"$log" &
  local pid=$!
  for _ in $(seq 1200); do grep -q ready "$log" && break; kill -0 $pid 2>/dev/null || break; sleep 0.1; done
  if ! grep -q ready "$log"; then
    echo "bench: sketchfaced did not start:" >&2; cat "$log" >&2; return 1
  fi
  bench_pids+=("$pid")
  printf -v "${name}_pid" %s "$pid"
  printf -v "${name}_http" %s "$(sed -n 's/.*HTTP on port \([0-9]*\).*/\1/p' "$log")"
  printf -v "${name}_bin" %s "$(sed -n 's/.*binary protocol on port \([0-9]*\).*/\1/p' "$log")"
}

stop_server() { # PID
  kill "$1" 2>/dev/null || true
  wait "$1" 2>/dev/null || true
}

# emit JSON: one result row into $results.
emit() { printf '%s\n' "$1" >>"$results"; }

# wrk_row SECTION LABEL CONNECTIONS URL [REQUESTS_FILE [ACCEPT]]: one wrk run
# (GETs, or POSTs of the file's requests through bench/wrk_pose.lua), its
# summary (bench/wrk.lua's done()) tagged and emitted; prints it too.
wrk_row() {
  local section=$1 label=$2 conns=$3 url=$4
  shift 4
  local threads=${WRK_THREADS:-1}
  [ "$conns" -lt "$threads" ] && threads=$conns
  local out
  local script=bench/wrk.lua
  [ $# -gt 0 ] && script=bench/wrk_pose.lua
  out=$(wrk -t"$threads" -c"$conns" -d"${secs}s" --timeout 10s -s "$script" "$url" -- "$@" 2>&1 |
        sed -n 's/^WRK_JSON //p')
  if [ -z "$out" ]; then
    echo "bench: wrk failed for $label" >&2; return 0
  fi
  local row
  row=$(python3 -c 'import json, sys
r = json.loads(sys.argv[4]); r.update(section=sys.argv[1], label=sys.argv[2], tool="wrk",
  transport="http", connections=int(sys.argv[3])); print(json.dumps(r))' "$section" "$label" "$conns" "$out")
  emit "$row"
  echo "$row"
}

# load_row SECTION LABEL TRANSPORT PORT CONNECTIONS FORMAT [REQUESTS_FILE]:
# one sketchface-load run (closed loop), tagged and emitted.
load_row() {
  local section=$1 label=$2 transport=$3 port=$4 conns=$5 format=$6 reqs=${7:-}
  local args=(--"$transport" --port "$port" --connections "$conns" --duration "$secs"
              --format "$format" --json)
  [ -n "$reqs" ] && args+=(--requests-file "$reqs")
  local out
  if ! out=$("$build/bench/sketchface-load" "${args[@]}" 2>"$tmp/load.err"); then
    echo "bench: sketchface-load failed for $label: $(grep -v "^try " "$tmp/load.err" | tail -1)" >&2; return 1
  fi
  local row
  row=$(python3 -c 'import json, sys
r = json.loads(sys.argv[3]); r.update(section=sys.argv[1], label=sys.argv[2], tool="sketchface-load")
r["bytes_per_reply"] = round(r["bytes_received"] / max(r["requests"], 1))
print(json.dumps(r))' "$section" "$label" "$out")
  emit "$row"
  echo "$row"
}

# bench_tmp: a temporary folder $tmp and the list bench_pids, both cleaned
# up at exit (the servers killed, the folder removed).
bench_tmp() {
  tmp=$(mktemp -d)
  bench_pids=()
  trap 'for pid in "${bench_pids[@]}"; do kill "$pid" 2>/dev/null || true; done
        wait 2>/dev/null || true; rm -rf "$tmp"' EXIT
}

# models_and_requests: every character trained into $tmp/models, and
# $requests, the 108 stroke sets (4 strokes x 50 points) as JSON lines.
models_and_requests() {
  mkdir -p "$tmp/models"
  for dir in characters/*/; do
    "$build/server/sketchface-train" -q "$dir" -o "$tmp/models/$(basename "$dir").skfm"
  done
  requests=$tmp/requests.jsonl
  "$build/bench/sketchface-bench-requests" "$tmp/models/ict-generic.skfm" 50 >"$requests"
}
