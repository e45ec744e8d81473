#!/usr/bin/env bash
# The long soak (README "Reliability"): tests/deploy/test_soak.py for 10
# minutes at full load on a release build. Prints its figures line.
#   bash bench/soak.sh [SECONDS] [CONNECTIONS]
set -euo pipefail
cd "$(dirname "$0")/.."
[ -d build-bench ] || meson setup build-bench --buildtype=release >/dev/null
meson compile -C build-bench sketchfaced sketchface-load >/dev/null
SOAK_SECONDS=${1:-600} SOAK_CONNECTIONS=${2:-8} \
  python3 tests/deploy/test_soak.py build-bench characters 2>&1 | grep -E "soak figures|OK|FAIL|Error"
