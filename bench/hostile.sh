#!/usr/bin/env bash
# The longer hostile run (README "Reliability"): tests/deploy/test_hostile.py
# for 60 s with 1000 slowloris and 5000 idle connections, release build.
#   bash bench/hostile.sh [SECONDS] [SLOW] [IDLE]
set -euo pipefail
cd "$(dirname "$0")/.."
[ -d build-bench ] || meson setup build-bench --buildtype=release >/dev/null
meson compile -C build-bench sketchfaced sketchface-load >/dev/null
HOSTILE_LATENCY=strict HOSTILE_SECONDS=${1:-60} HOSTILE_SLOW=${2:-1000} HOSTILE_IDLE=${3:-5000} \
  python3 -W ignore tests/deploy/test_hostile.py build-bench characters 2>&1
