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
# Local control ("rest", "base", "pins": version-2 POSE frames) on both transports.
brow='"feature_points": {"4.6": [-5.4, 4.9, 8.9]}'
echo "{\"base\": \"smile\", \"pins\": [\"4.4\", \"mouth\"], $brow}" >"$tmp/keep.json"
echo "{\"rest\": \"infer\", $brow}" >"$tmp/infer.json"
echo "{\"base\": \"grin\", $brow}" >"$tmp/grin.json"
echo "{\"pins\": [\"4.4\"], $brow}" >"$tmp/pins.json"
for t in http binary; do
  port=$http; [ $t = binary ] && port=$bin
  "$client" --port "$port" --$t pose ict-generic --fps "$tmp/keep.json" --format raw -o "$tmp/keep_$t.raw" >/dev/null
done
"$client" --port "$http" pose ict-generic --fps "$tmp/infer.json" --format raw -o "$tmp/infer.raw" >/dev/null
check "pose: keep with a base, the same on both transports" cmp "$tmp/keep_http.raw" "$tmp/keep_binary.raw"
check "pose: keep with a base is not the inferred pose" bash -c "test -s '$tmp/keep_http.raw' && ! cmp -s '$tmp/keep_http.raw' '$tmp/infer.raw'"
check "pose: an unknown base, the server's message" bash -c "'$client' --port $bin --binary pose ict-generic --fps '$tmp/grin.json' -o '$tmp/x' 2>&1 | grep -q 'no pose named \"grin\"'"
check "pose: pins without keep refused" bash -c "'$client' --port $http pose ict-generic --fps '$tmp/pins.json' -o '$tmp/x' 2>&1 | grep -q 'they need \"rest\": \"keep\"'"
# A dragged FP (version-3 POSE frames) on both transports: the same mesh, not the neutral.
echo '{"rest": "keep", "drag": {"8.3": [3.1, -3.6]}}' >"$tmp/drag.json"
for t in http binary; do
  port=$http; [ $t = binary ] && port=$bin
  "$client" --port "$port" --$t pose ict-generic --fps "$tmp/drag.json" --format raw -o "$tmp/drag_$t.raw" >/dev/null
done
"$client" --port "$http" mesh ict-generic --format raw -o "$tmp/neutral.raw" >/dev/null
check "pose: a drag, the same on both transports" cmp "$tmp/drag_http.raw" "$tmp/drag_binary.raw"
check "pose: a drag moves the face" bash -c "test -s '$tmp/drag_http.raw' && ! cmp -s '$tmp/drag_http.raw' '$tmp/neutral.raw'"
check "pose: a drag of an unknown FP refused by the client" bash -c "echo '{\"drag\": {\"99.9\": [0, 0]}}' > '$tmp/baddrag.json'; '$client' --port $bin --binary pose ict-generic --fps '$tmp/baddrag.json' -o '$tmp/x' 2>&1 | grep -q 'unknown feature point'"
check "selfcheck (scripted server)" "$build/tests/sfc-selfcheck"
check "selfcheck --live" "$build/tests/sfc-selfcheck" --live "$http" "$bin"
load="$build/bench/sketchface-load"
for t in http binary; do
  port=$http; [ $t = binary ] && port=$bin
  check "load: 2 s, 4 connections ($t)" bash -c "'$load' --$t --port $port --connections 4 --duration 2 --json > '$tmp/load_$t.json' && python3 -c 'import json,sys; r=json.load(open(sys.argv[1])); sys.exit(0 if r[\"requests\"] > 0 and r[\"errors\"] == 0 else 1)' '$tmp/load_$t.json' || { cat '$tmp/load_$t.json'; false; }"
done
check "load: open loop at 100 req/s" "$load" --port "$http" --connections 2 --duration 1 --rate 100
check "load: --addr localhost" bash -c "'$load' --addr localhost --port $http --connections 2 --duration 1 --json > '$tmp/load_host.json' && python3 -c 'import json,sys; r=json.load(open(sys.argv[1])); sys.exit(0 if r[\"requests\"] > 0 and r[\"errors\"] == 0 else 1)' '$tmp/load_host.json' || { cat '$tmp/load_host.json'; false; }"
check "load: a name that does not resolve fails (1)" bash -c "'$load' --addr no-such-host.invalid --port $http --duration 1; [ \$? -eq 1 ]"

# The command-line conventions (docs/cli.md): --version, -h, usage errors
# (exit 2, one line naming the problem), stdout only for the requested output.
version=$(sed -n "s/^ *version *: *'\([^']*\)'.*/\1/p" "$data/../../meson.build" | head -1)
prints_version() { # tool, command...: "tool VERSION" on stdout, exit 0
  local tool=$1; shift
  "$@" >"$tmp/v.out" 2>"$tmp/v.err" && cat "$tmp/v.out" "$tmp/v.err" &&
    [ "$(cat "$tmp/v.out")" = "$tool $version" ] && [ -n "$version" ] && [ ! -s "$tmp/v.err" ]
}
prints_help() { # command...: a usage on stdout, nothing on stderr, exit 0
  "$@" >"$tmp/h.out" 2>"$tmp/h.err" && cat "$tmp/h.err" && grep -q '^usage: ' "$tmp/h.out" && [ ! -s "$tmp/h.err" ]
}
usage_error() { # pattern, command...: exit 2, stdout empty, one stderr line naming pattern (+ a "try --help")
  local pat=$1; shift
  "$@" >"$tmp/u.out" 2>"$tmp/u.err"; local rc=$?
  echo "exit $rc"; cat "$tmp/u.err"
  [ "$rc" -eq 2 ] && [ ! -s "$tmp/u.out" ] && head -1 "$tmp/u.err" | grep -qF -- "$pat" &&
    { [ "$(wc -l <"$tmp/u.err")" -eq 1 ] ||
      { [ "$(wc -l <"$tmp/u.err")" -eq 2 ] && sed -n 2p "$tmp/u.err" | grep -q -- '--help'; }; }
}
check "sketchface-client --version" prints_version sketchface-client "$client" --version
check "sketchface-client -h" prints_help "$client" -h
check "sketchface-load --version" prints_version sketchface-load "$load" --version
check "sketchface-load -h" prints_help "$load" -h
check "client: help lists every command" bash -c "'$client' --help > '$tmp/help' && for c in characters 'mesh CHARACTER' 'pose CHARACTER' 'session create' 'session watch' 'session edit'; do grep -qF \"  \$c\" '$tmp/help' || { echo \"no \$c\"; exit 1; }; done"
check "client: help hides the test hooks" bash -c "'$client' --help > '$tmp/help' && ! grep -E 'session bad|--stall-until|--ready|--rcvbuf' '$tmp/help'"
check "client: unknown command" usage_error "unknown command 'frobnicate'" "$client" --port "$http" frobnicate
check "client: no command" usage_error "missing command" "$client" --port "$http"
check "client: unknown option" usage_error "'--frobnicate'" "$client" --frobnicate characters
check "client: a value missing" usage_error "'--port' needs a value" "$client" characters --port
check "client: a bad port" usage_error "--port" "$client" --port 70000 characters
check "client: mesh without -o" usage_error "missing -o OUT" "$client" --port "$http" mesh ict-generic
check "client: unknown format" usage_error "--format" "$client" --port "$http" mesh ict-generic --format png -o "$tmp/x"
check "client: unknown session command" usage_error "unknown session command 'frob'" "$client" --port "$http" session frob
check "client: session watch, bad --count" usage_error "--count" "$client" --port "$http" session watch someid --count many
check "load: unknown option" usage_error "'--frobnicate'" "$load" --frobnicate
check "load: a value missing" usage_error "'--rate' needs a value" "$load" --port "$http" --rate
check "load: unknown format" usage_error "--format" "$load" --port "$http" --format png
# Host names where addresses go, on both transports.
check "client: --addr localhost (http)" bash -c "'$client' --addr localhost --port $http characters | cmp - '$tmp/c_http'"
check "client: --addr localhost (binary)" bash -c "'$client' --addr localhost --port $bin --binary characters | cmp - '$tmp/c_http'"
check "client: session create at --addr localhost" bash -c "'$client' --addr localhost --port $http session create ict-generic | grep -qE '^[0-9a-f]+\$'"
check "client: a name that does not resolve fails (1)" bash -c "'$client' --addr no-such-host.invalid --port $http characters; [ \$? -eq 1 ]"
# -o -: the mesh alone on stdout, the labels on stderr.
for t in http binary; do
  port=$http; [ $t = binary ] && port=$bin
  check "pose -o -: stdout is exactly the mesh ($t)" bash -c "'$client' --port $port --$t pose ict-generic --strokes '$data/smile_lips.json' --format raw -o - >'$tmp/out_$t.raw' 2>'$tmp/err_$t' &&
    cmp '$tmp/pose_$t.raw' '$tmp/out_$t.raw' && test \$(stat -c %s '$tmp/out_$t.raw') -eq $((9409 * 12)) && cmp '$tmp/labels_$t' '$tmp/err_$t'"
done
kill -TERM "$pid"; wait "$pid"; rc=$?; pid=
check "server exits 0 on SIGTERM" test "$rc" -eq 0
echo "$passed passed, $failed failed"
[ "$failed" -eq 0 ]
