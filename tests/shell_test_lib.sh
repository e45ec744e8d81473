# Sourced by the shell suites (tests/client_test.sh, tests/session_client_test.sh),
# with $build set: a temporary folder $tmp (kept with KEEP_TMP=1), check NAME
# COMMAND... counting passed and failed, and start_server OPTIONS...: the real
# sketchfaced on ports the kernel picks, setting pid, http and bin (bin only
# with --listen-binary 127.0.0.1:0); stopped and $tmp removed at exit.
tmp=$(mktemp -d)
passed=0 failed=0
check() { # name, command...
  local name=$1; shift
  if "$@" >"$tmp/out" 2>&1; then passed=$((passed + 1)); echo "ok   $name"
  else failed=$((failed + 1)); echo "FAIL $name"; sed 's/^/     /' "$tmp/out" | tail -20; fi
}
cleanup() { [ -n "${pid:-}" ] && kill "$pid" 2>/dev/null; wait 2>/dev/null; [ -n "${KEEP_TMP:-}" ] || rm -rf "$tmp"; }
trap cleanup EXIT

start_server() { # sketchfaced options...
  # Its own data folder (a later --data in the options wins), never the user's.
  "$build/server/sketchfaced" --listen 127.0.0.1:0 --access-log off --data "$tmp/server-data" \
    "$@" 2>"$tmp/server.log" &
  pid=$!
  for _ in $(seq 600); do grep -q ready "$tmp/server.log" && break; sleep 0.1; done
  http=$(sed -n 's/.*HTTP on port \([0-9]*\).*/\1/p' "$tmp/server.log")
  bin=$(sed -n 's/.*binary protocol on port \([0-9]*\).*/\1/p' "$tmp/server.log")
  [ -n "$http" ] || { cat "$tmp/server.log"; echo "0 passed, 1 failed"; exit 1; }
}
