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
check "animate (obj frames + glb)" sh -c "'$bin/sketchface' animate --model '$tmp/g.skm' --keyframes '$data/keyframes.json' --obj-dir '$tmp/frames' --glb '$tmp/a.glb' > '$tmp/anim' &&
  grep -q '25 frames at 24 fps' '$tmp/anim' && test \$(ls '$tmp/frames' | wc -l) -eq 25 &&
  test \$(grep -c '^v ' '$tmp/frames/frame_0024.obj') -eq 9409 && test \$(grep -c '^f ' '$tmp/frames/frame_0012.obj') -eq 9230 &&
  test \"\$(head -c 4 '$tmp/a.glb')\" = glTF && test \$(stat -c %s '$tmp/a.glb') -gt \$((9409 * 12 * 4)) &&
  grep -aq '\"targetNames\":\[\"neutral\",\"smile_open\",\"surprise\"\]' '$tmp/a.glb'"
# Whole FP poses as keyframes: the neutral's FPs (features.tsv vertices of the neutral mesh).
awk -F'\t' 'BEGIN { c = 0 } FNR == NR { if (FNR > 1) { id[++n] = $1; vx[n] = $4 } next }
  /^v / { split($0, a, " "); X[c] = a[2]; Y[c] = a[3]; Z[c++] = a[4] }
  END { printf "{\"tension\": 0.5, \"keyframes\": [{\"time\": 2, \"pose\": \"smile\", \"name\": \"grin\"}, {\"time\": 0, \"feature_points\": {";
        for (i = 1; i <= n; i++) printf "%s\"%s\": [%s, %s, %s]", (i > 1 ? ", " : ""), id[i], X[vx[i]], Y[vx[i]], Z[vx[i]];
        printf "}}, {\"time\": 1, \"pose\": \"sad\"}]}\n" }' "$chars/ict-generic/features.tsv" "$chars/ict-generic/poses/00_neutral.obj" > "$tmp/fpkeys.json"
check "animate from FP keyframes" sh -c "'$bin/sketchface' animate --model '$tmp/g.skm' --keyframes '$tmp/fpkeys.json' --fps 10 --glb '$tmp/b.glb' > '$tmp/anim' &&
  grep -q '3 keyframes from 0 to 2 s, tension 0.5: 21 frames at 10 fps' '$tmp/anim' && grep -aq '\"targetNames\":\[\"key1\",\"sad\",\"grin\"\]' '$tmp/b.glb'"
echo '{"keyframes": [{"time": 0, "pose": "smile"}, {"time": 0, "pose": "sad"}]}' > "$tmp/dup.json"
check "animate: duplicate keyframe times refused" sh -c "! '$bin/sketchface' animate --model '$tmp/g.skm' --keyframes '$tmp/dup.json' --glb '$tmp/x.glb' 2>'$tmp/err' && grep -q 'both at 0 s' '$tmp/err'"
echo '{"keyframes": [{"time": 0, "feature_points": {"8.3": [0, 0, 0]}}]}' > "$tmp/partial.json"
check "animate: partial FP keyframe refused" sh -c "! '$bin/sketchface' animate --model '$tmp/g.skm' --keyframes '$tmp/partial.json' --glb '$tmp/x.glb' 2>'$tmp/err' && grep -q 'is missing' '$tmp/err'"
check "animate: unknown pose, bad fps, no output refused" sh -c "echo '{\"keyframes\": [{\"time\": 0, \"pose\": \"yawn\"}]}' > '$tmp/yawn.json' &&
  ! '$bin/sketchface' animate --model '$tmp/g.skm' --keyframes '$tmp/yawn.json' --glb '$tmp/x.glb' 2>'$tmp/err' && grep -q 'no training pose named \"yawn\"' '$tmp/err' &&
  ! '$bin/sketchface' animate --model '$tmp/g.skm' --keyframes '$data/keyframes.json' --fps 500 --glb '$tmp/x.glb' 2>/dev/null &&
  ! '$bin/sketchface' animate --model '$tmp/g.skm' --keyframes '$data/keyframes.json' 2>/dev/null"
echo "$passed passed, $failed failed"
[ "$failed" -eq 0 ]
