#!/usr/bin/env bash
# The test command (README, .ci/run): install packages, then build and test
# twice - a -Werror build and an ASan/UBSan build - with meson test; then
# the fuzz targets in a clang libFuzzer build.
set -uo pipefail
cd "$(dirname "$0")/.."

bash deploy/install-deps.sh || exit 1
bash web/build.sh || exit 1 # npm ci: three.js for the page, playwright-core for its tests

passed=0 failed=0
run_suite() { # name, meson setup options...
  local dir=$1; shift
  echo "== $dir: $*"
  if [ ! -d "$dir" ]; then
    meson setup "$dir" --werror "$@" || { failed=$((failed + 1)); return; }
  fi
  meson compile -C "$dir" || { failed=$((failed + 1)); return; }
  meson test -C "$dir" --print-errorlogs --num-processes 2
  local log="$dir/meson-logs/testlog.json"
  local ok bad
  ok=$(grep -c '"result": "OK"' "$log" || true)
  bad=$(grep -vc '"result": "OK"' "$log" || true)
  passed=$((passed + ok)) failed=$((failed + bad))
}

run_suite build-test
# halt_on_error so UBSan findings fail the test, not only print.
export UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1
export ASAN_OPTIONS=detect_leaks=1
run_suite build-asan -Db_sanitize=address,undefined -Db_lundef=false -Dbuildtype=debug
# libFuzzer targets (tests/fuzz), each for a few seconds on the seed corpus.
CC=clang-14 CXX=clang++-14 run_suite build-fuzz -Dfuzz=true -Db_sanitize=address,undefined -Db_lundef=false

echo "$passed passed, $failed failed"
[ "$failed" -eq 0 ]
