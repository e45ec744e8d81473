#!/usr/bin/env bash
# One bounded libFuzzer run (meson test fuzz-*): TARGET SECONDS SEED_DIR [REGRESSION_DIR].
# The regression inputs are replayed first; new corpus entries go to a
# temporary folder (listed first, so libFuzzer writes there), never into the
# committed corpus.
set -euo pipefail
target=$1 seconds=$2 seeds=$3 regressions=${4:-}
work=$(mktemp -d /tmp/sf-fuzz-run-XXXXXX)
trap 'rm -rf "$work"' EXIT
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1}:abort_on_error=0
export UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1
if [ -n "$regressions" ]; then
  "$target" "$regressions"/* # file arguments: each is run once
fi
mkdir "$work/corpus"
if ! "$target" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
     -print_final_stats=1 -artifact_prefix="$work/" "$work/corpus" "$seeds"; then
  for f in "$work"/crash-* "$work"/leak-* "$work"/timeout-* "$work"/oom-*; do
    [ -e "$f" ] && { echo "== $f (base64):"; base64 "$f"; }
  done
  exit 1
fi
