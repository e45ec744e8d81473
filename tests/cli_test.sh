#!/usr/bin/env bash
# End to end through the command-line tools: train a model file, pose from a
# strokes file and from an FPs file in every output format, and check that
# bad requests fail with a message and a non-zero status.
#   cli_test.sh BUILD_SERVER_DIR CHARACTERS_DIR TEST_DATA_DIR
set -u
bin=$1 chars=$2 data=$3
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
passed=0 failed=0
check() { # name, command...
  local name=$1; shift
  if "$@" >"$tmp/out" 2>&1; then passed=$((passed + 1)); echo "ok   $name"
  else failed=$((failed + 1)); echo "FAIL $name"; sed 's/^/     /' "$tmp/out"; fi
}

check "train" "$bin/sketchface-train" -q "$chars/ict-generic" -o "$tmp/g.skm"
check "summary" sh -c "'$bin/sketchface-train' --summary '$tmp/g.skm' | grep -q 'rank 29'"
check "pose from strokes (obj)" sh -c "'$bin/sketchface' pose --model '$tmp/g.skm' --strokes '$data/smile_lips.json' -o '$tmp/a.obj' > '$tmp/labels' &&
  test \$(grep -c '^v ' '$tmp/a.obj') -eq 9409 && test \$(grep -c '^f ' '$tmp/a.obj') -eq 9230 &&
  grep -q '8.4(lip_corner_r)' '$tmp/labels'"
check "pose from strokes, paper method" "$bin/sketchface" pose --model "$tmp/g.skm" --strokes "$data/smile_lips.json" --method paper -o "$tmp/p.obj"
check "pose from FPs (raw)" sh -c "'$bin/sketchface' pose --model '$tmp/g.skm' --fps '$data/lip_corners.json' --format raw -o '$tmp/a.raw' >/dev/null &&
  test \$(stat -c %s '$tmp/a.raw') -eq $((9409 * 12))"
check "pose from FPs (drc)" sh -c "'$bin/sketchface' pose --model '$tmp/g.skm' --fps '$data/lip_corners.json' --format drc -o '$tmp/a.drc' >/dev/null &&
  test \$(stat -c %s '$tmp/a.drc') -gt 1000"
echo '{"strokes": [[[0, 0]]]}' > "$tmp/one.json"
check "one-point stroke refused" sh -c "! '$bin/sketchface' pose --model '$tmp/g.skm' --strokes '$tmp/one.json' -o '$tmp/x.obj' 2>'$tmp/err' && grep -q 'at least 2 points' '$tmp/err'"
echo '{"feature_points": {"99.9": [0, 0, 0]}}' > "$tmp/unknown.json"
check "unknown FP refused" sh -c "! '$bin/sketchface' pose --model '$tmp/g.skm' --fps '$tmp/unknown.json' -o '$tmp/x.obj' 2>'$tmp/err' && grep -q 'unknown feature point id' '$tmp/err'"
head -c 1000 "$tmp/g.skm" > "$tmp/cut.skm"
check "truncated model refused" sh -c "! '$bin/sketchface' pose --model '$tmp/cut.skm' --fps '$data/lip_corners.json' -o '$tmp/x.obj' 2>'$tmp/err' && grep -q 'truncated' '$tmp/err'"
check "bad view refused" sh -c "! '$bin/sketchface' pose --model '$tmp/g.skm' --strokes '$data/smile_lips.json' --view under -o '$tmp/x.obj' 2>/dev/null"
echo "$passed passed, $failed failed"
[ "$failed" -eq 0 ]
