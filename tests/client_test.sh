#!/usr/bin/env bash
# The C client against the real server: sketchface-client's commands over
# both transports, sfc-selfcheck --live, and short sketchface-load runs.
#   client_test.sh BUILD_DIR CHARACTERS_DIR DATA_DIR
set -uo pipefail
build=$1 characters=$2 data=$3
# shellcheck source=tests/shell_test_lib.sh
. "$(dirname "$0")/shell_test_lib.sh"

start_server --listen-binary 127.0.0.1:0 --characters "$characters" --models "$tmp"
[ -n "$bin" ] || { cat "$tmp/server.log"; echo "0 passed, 1 failed"; exit 1; }
client="$build/client_c/sketchface-client"
both() { # name, args...: the same command over HTTP and binary
  local name=$1; shift
  check "$name (http)" "$client" --port "$http" --http "$@"
  check "$name (binary)" "$client" --port "$bin" --binary "$@"
}

both "characters" characters
"$client" --port "$http" characters >"$tmp/c_http" && "$client" --port "$bin" --binary characters >"$tmp/c_bin"
check "characters: the same on both transports" cmp "$tmp/c_http" "$tmp/c_bin"
for t in http binary; do
  port=$http; [ $t = binary ] && port=$bin
  "$client" --port "$port" --$t mesh ict-generic --pose smile --format raw -o "$tmp/smile_$t.raw" >/dev/null
  "$client" --port "$port" --$t pose ict-generic --strokes "$data/smile_lips.json" --format raw \
    -o "$tmp/pose_$t.raw" >"$tmp/labels_$t"
  "$client" --port "$port" --$t pose ict-generic --fps "$data/lip_corners.json" --format obj \
    -o "$tmp/corners_$t.obj" >/dev/null
done
check "mesh: raw smile, 9409 vertices" test "$(stat -c %s "$tmp/smile_http.raw")" -eq $((9409 * 12))
check "mesh: the same on both transports" cmp "$tmp/smile_http.raw" "$tmp/smile_binary.raw"
check "pose: the same mesh on both transports" cmp "$tmp/pose_http.raw" "$tmp/pose_binary.raw"
check "pose: the same labels on both transports" cmp "$tmp/labels_http" "$tmp/labels_binary"
check "pose: labels printed" grep -q "component" "$tmp/labels_http"
check "pose: OBJ from Draco" test "$(grep -c '^v ' "$tmp/corners_http.obj")" -eq 9409
both "pose: draco to stdout" pose ict-generic --strokes "$data/smile_lips.json" -o -
check "unknown character refused" bash -c "! '$client' --port $http pose nobody --strokes '$data/smile_lips.json' -o '$tmp/x'"
check "unknown character: a clear message" bash -c "'$client' --port $bin --binary pose nobody --strokes '$data/smile_lips.json' -o '$tmp/x' 2>&1 | grep -q 'no such character'"
check "unknown pose: the server's message" bash -c "'$client' --port $bin --binary mesh ict-generic --pose nope -o '$tmp/x' 2>&1 | grep -qi 'unknown pose'"
check "selfcheck (scripted server)" "$build/tests/sfc-selfcheck"
check "selfcheck --live" "$build/tests/sfc-selfcheck" --live "$http" "$bin"
load="$build/bench/sketchface-load"
for t in http binary; do
  port=$http; [ $t = binary ] && port=$bin
  check "load: 2 s, 4 connections ($t)" bash -c "'$load' --$t --port $port --connections 4 --duration 2 --json > '$tmp/load_$t.json' && python3 -c 'import json,sys; r=json.load(open(sys.argv[1])); sys.exit(0 if r[\"requests\"] > 0 and r[\"errors\"] == 0 else 1)' '$tmp/load_$t.json' || { cat '$tmp/load_$t.json'; false; }"
done
check "load: open loop at 100 req/s" "$load" --port "$http" --connections 2 --duration 1 --rate 100
check "load: refuses a host name" bash -c "! '$load' --addr localhost --port $http --duration 1"
kill -TERM "$pid"; wait "$pid"; rc=$?; pid=
check "server exits 0 on SIGTERM" test "$rc" -eq 0
echo "$passed passed, $failed failed"
[ "$failed" -eq 0 ]
