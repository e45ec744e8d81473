#!/usr/bin/env bash
# The test command (README, .ci/run): install packages, then build and test
# twice - a -Werror build and an ASan/UBSan build - with meson test; then
# the fuzz targets in a clang libFuzzer build.
set -uo pipefail
cd "$(dirname "$0")/.."

bash deploy/install-deps.sh || exit 1
bash web/build.sh || exit 1 # npm ci: three.js for the page, playwright-core for its tests

passed=0 failed=0

# The user's own sessions database (the server's default --data, resolved as
# sf_store_default_dir does) must come out of the run exactly as it went in.
user_data() {
  if [ -n "${SKETCHFACE_DATA:-}" ]; then echo "$SKETCHFACE_DATA"
  elif [[ "${XDG_DATA_HOME:-}" == /* ]]; then echo "$XDG_DATA_HOME/sketchface"
  else echo "${HOME:-/nonexistent}/.local/share/sketchface"; fi
}
fingerprint() { # every file's name, size, mode and contents; "absent" if none
  local dir; dir=$(user_data)
  [ -e "$dir" ] || { echo absent; return; }
  (cd "$dir" && find . -printf '%p %s %m\n' -type f -exec sha256sum {} + | LC_ALL=C sort) | sha256sum
}
user_data_before=$(fingerprint)
check_user_data() {
  if [ "$(fingerprint)" = "$user_data_before" ]; then
    echo "ok   the user's data folder $(user_data) is untouched"; passed=$((passed + 1))
  else
    echo "FAIL the tests changed the user's data folder $(user_data)"; failed=$((failed + 1))
  fi
}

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
# Optimised (-O2 -g), as sanitizer builds are usually run: the same checks,
# a quarter less time than -O0 (measured: the suites 3 min 56 s).
run_suite build-asan -Db_sanitize=address,undefined -Db_lundef=false -Dbuildtype=debugoptimized
# libFuzzer targets (tests/fuzz), each for a few seconds on the seed corpus.
CC=clang-14 CXX=clang++-14 run_suite build-fuzz -Dfuzz=true -Db_sanitize=address,undefined -Db_lundef=false

check_user_data
echo "$passed passed, $failed failed"
[ "$failed" -eq 0 ]
