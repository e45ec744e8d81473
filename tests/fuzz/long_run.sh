#!/usr/bin/env bash
# The longer fuzzing run of README "Fuzzing": every target for SECONDS
# (default 300), JOBS at a time (default 2), each from a copy of its seed
# corpus in OUT (default /tmp/sf-fuzz-long); prints each target's last
# libFuzzer status line (executions, cov, ft) and any crash files.
#   bash tests/fuzz/long_run.sh [SECONDS] [JOBS] [OUT]   (needs build-fuzz, see README)
set -uo pipefail
cd "$(dirname "$0")/../.."
seconds=${1:-300} jobs=${2:-2} out=${3:-/tmp/sf-fuzz-long}
build=${BUILD:-build-fuzz}
targets=(${TARGETS:-proto http pose_json websocket character model_file}) # TARGETS="a b" for some
export UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1
mkdir -p "$out"
run() {
  local t=$1
  rm -rf "$out/$t" && mkdir -p "$out/$t/corpus" "$out/$t/crashes"
  cp tests/fuzz/corpus/"$t"/* "$out/$t/corpus/"
  "$build/tests/fuzz/fuzz_$t" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
    -print_final_stats=1 -artifact_prefix="$out/$t/crashes/" "$out/$t/corpus" \
    > "$out/$t/log" 2>&1
  echo "$t: exit $? $(grep -a 'DONE\|#[0-9].*cov:' "$out/$t/log" | tail -1)"
}
for ((i = 0; i < ${#targets[@]}; i += jobs)); do
  for t in "${targets[@]:i:jobs}"; do run "$t" & done
  wait
done
ls -l "$out"/*/crashes/ 2>/dev/null | grep -v '^total' || true
