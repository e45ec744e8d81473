#!/usr/bin/env bash
# Benchmarks: every figure in README.md comes from this script.
#   bench/run.sh [BUILD_DIR]    (default: build-bench, a release build)
# Bounded (18-25 minutes on the shared 2-core machine, bench/loops_vs_pool.sh ~6 of them; less when quiet): a
# few training runs per character, the leave-one-out study, then the performance suite (bench/ceilings.sh:
# our figures against Draco's own encoder, nginx and each other), whose rows
# go to bench/results.json. BENCH_NOTE="..." marks results.json provisional
# (e.g. BENCH_NOTE="shared machine" on a busy machine). Needs wrk, nginx and
# curl (deploy/install-deps.sh); without them their rows are skipped.
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build-bench}
started=$(date +%s)
jsonl=$(mktemp)
[ -d "$build" ] || meson setup "$build" --buildtype=release >/dev/null
meson compile -C "$build" >/dev/null

runs=5
echo "## Training (median of $runs runs; machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ //'))"
echo
echo "| character | load + train (wall) | train only | model file |"
echo "|---|---|---|---|"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp" "$jsonl"' EXIT
for dir in characters/*/; do
  name=$(basename "$dir")
  walls=() trains=()
  for _ in $(seq $runs); do
    t0=$(date +%s.%N)
    "$build/server/sketchface-train" -q "$dir" -o "$tmp/$name.skm"
    t1=$(date +%s.%N)
    walls+=("$(awk -v a="$t0" -v b="$t1" 'BEGIN {print b - a}')")
    trains+=("$("$build/server/sketchface-train" --summary "$tmp/$name.skm" | awk '/training time/ {print $3}')")
  done
  median() { printf '%s\n' "$@" | sort -g | sed -n "$(( ($# + 1) / 2 ))p"; }
  bytes=$(stat -c %s "$tmp/$name.skm")
  printf '| %s | %.2f s | %.2f s | %.2f MB |\n' "$name" "$(median "${walls[@]}")" \
    "$(median "${trains[@]}")" "$(awk -v b="$bytes" 'BEGIN {print b / 1e6}')"
done
echo
echo "## Leave-one-out: K and q of the FP pose model"
echo
for dir in characters/*/; do
  "$build/bench/sketchface-loo" "$dir"
  echo
done

echo "## Posing from synthetic strokes (leave-one-out)"
echo
"$build/bench/sketchface-strokes" characters/ict-generic
echo

echo "## Local control: one stroke's reach, one-sided poses (leave-one-out; docs/local-control.md)"
echo
for dir in characters/*/; do
  "$build/bench/sketchface-locality" "$dir"
  SF_EXACT=1 "$build/bench/sketchface-locality" "$dir" | sed 's/^/exact FPs: /'
  "$build/bench/sketchface-combinations" "$dir"
done
echo

echo "## Posing cost per request (one core)"
echo
"$build/server/sketchface-train" -q characters/ict-generic -o "$tmp/ict-generic.skm"
OPENBLAS_NUM_THREADS=1 "$build/bench/sketchface-pose-bench" "$tmp/ict-generic.skm" 20

echo
echo "## Instructions per posing request (callgrind: repeatable where wall time is not)"
echo
if command -v valgrind >/dev/null && command -v callgrind_annotate >/dev/null; then
  OPENBLAS_NUM_THREADS=1 valgrind --tool=callgrind --callgrind-out-file="$tmp/cg.out" \
    "$build/bench/sketchface-pose-bench" "$tmp/ict-generic.skm" 1 >/dev/null 2>&1
  requests=$(( $(ls characters/ict-generic/poses | wc -l) * 3 )) # the bench's stroke sets, once each
  echo "| function (inclusive) | instructions per request |"
  echo "|---|---|"
  callgrind_annotate --inclusive=yes "$tmp/cg.out" 2>/dev/null |
    grep -E ':(sf_pose|sf_label_strokes|sf_complete_pose|sf_dual_ppca_map) ' |
    awk -v n="$requests" '{ gsub(",", "", $1); name = $0; sub(/^[^:]*:/, "", name); sub(/ .*/, "", name);
                            printf "| %s | %.2f M |\n", name, $1 / n / 1e6 }'
else
  echo "(valgrind not installed)"
fi

echo
echo "## Draco: size, time and error (sketchface-draco; the table is printed with the results below)"
echo
"$build/bench/sketchface-draco" characters/ict-generic --json |
  python3 -c 'import json, sys
for l in sys.stdin: r = json.loads(l); r["section"] = "draco_settings"; print(json.dumps(r))' >>"$jsonl"

echo
echo "## The server over loopback (sketchface-load; server and load generator share the machine)"
echo
bash bench/server_load.sh "$build"

echo
echo "## The browser client: stroke to posed face (headless Chromium, SwiftShader WebGL)"
echo
if command -v node >/dev/null && [ -x /usr/bin/chromium ] && bash web/build.sh >/dev/null; then
  node bench/browser_stroke.mjs "$build" 30
else
  echo "(skipped: needs node, /usr/bin/chromium and web/build.sh)"
fi
echo
echo "## Against the ceilings (bench/ceilings.sh; it also runs bench/fanout.sh, the shared-session fan-out)"
echo
bash bench/ceilings.sh "$build" "$jsonl"
echo; echo "## Loop per core vs compute pool"; echo; bash bench/loops_vs_pool.sh "$build" "$jsonl"
echo
echo "## Results"
echo
python3 bench/results.py "$jsonl" bench/results.json "${BENCH_NOTE:-}"
echo
echo "bench/run.sh took $(( $(date +%s) - started )) s; results in bench/results.json"
