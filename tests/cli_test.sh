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
check "pose from FPs (glb: plain glTF in metres, assimp reads it)" sh -c "'$bin/sketchface' pose --model '$tmp/g.skm' --fps '$data/lip_corners.json' --format glb -o '$tmp/a.glb' >/dev/null &&
  test \"\$(head -c 4 '$tmp/a.glb')\" = glTF && ! grep -aq KHR_draco '$tmp/a.glb' && grep -aq '\"scale\":\[0.01' '$tmp/a.glb' &&
  { ! command -v assimp >/dev/null || assimp info '$tmp/a.glb' | grep -Eq 'Vertices:[[:space:]]+9409'; }"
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
# Your own character as glTF shape keys (sketchface animate writes one morph
# target per keyframe, the neutral the base): trained from the file, its FPs
# found by its topology, or given.
keys=$(awk -F'\t' 'NR > 2 { printf "%s{\"time\": %d, \"pose\": \"%s\"}", (n++ ? ", " : ""), n, $2 }' "$chars/ict-generic/poses.tsv")
echo "{\"keyframes\": [$keys]}" > "$tmp/all.json"
check "train --from-glb (shape keys, topology of a bundled face)" sh -c "'$bin/sketchface' animate --model '$tmp/g.skm' --keyframes '$tmp/all.json' --glb '$tmp/face.glb' >/dev/null &&
  '$bin/sketchface-train' --from-glb '$tmp/face.glb' -o '$tmp/face.skm' > '$tmp/sum' 2>'$tmp/err' &&
  grep -q 'ict-generic.s topology' '$tmp/err' && grep -q '36 poses' '$tmp/sum'"
check "train --from-glb --features" "$bin/sketchface-train" -q --from-glb "$tmp/face.glb" --features "$chars/ict-generic/features.tsv" -o "$tmp/face2.skm"
head -c 5000 "$tmp/face.glb" > "$tmp/cut.glb"
# A new topology: FPs proposed from the bundled faces, then trained with them
# (contours derived on its own edges); stdout stays the table with "-".
python3 "$(dirname "$0")/support/shuffled_face.py" "$chars" "$tmp/own.glb"
check "train --from-glb --propose-features (a new topology)" sh -c "'$bin/sketchface-train' --from-glb '$tmp/own.glb' --characters '$chars' --propose-features - > '$tmp/own.tsv' 2>'$tmp/err' &&
  test \$(wc -l < '$tmp/own.tsv') -eq 47 && grep -q 'confidence' '$tmp/err' &&
  '$bin/sketchface-train' -q --from-glb '$tmp/own.glb' --features '$tmp/own.tsv' -o '$tmp/own.skm'"
check "train --propose-features needs --from-glb and no -o" sh -c "'$bin/sketchface-train' --propose-features x -o y '$chars/ict-generic' 2>/dev/null; test \$? -eq 2"
check "train --from-glb: a truncated file refused" sh -c "! '$bin/sketchface-train' -q --from-glb '$tmp/cut.glb' -o '$tmp/x.skm' 2>'$tmp/err' && grep -q 'not a readable glTF' '$tmp/err'"
check "train --from-glb: --features without it is a usage error" sh -c "'$bin/sketchface-train' --features x -o y '$chars/ict-generic' 2>/dev/null; test \$? -eq 2"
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

# The command-line conventions (docs/cli.md): --version, -h, usage errors
# (exit 2, one line naming the problem), stdout only for the requested output.
version=$(sed -n "s/^ *version *: *'\([^']*\)'.*/\1/p" "$data/../../meson.build" | head -1)
prints_version() { # tool, command...: "tool VERSION" on stdout, exit 0
  local tool=$1; shift
  "$@" >"$tmp/v.out" 2>"$tmp/v.err" && cat "$tmp/v.out" "$tmp/v.err" &&
    [ "$(cat "$tmp/v.out")" = "$tool $version" ] && [ -n "$version" ] && [ ! -s "$tmp/v.err" ]
}
prints_help() { # command...: a usage on stdout, nothing on stderr, exit 0
  "$@" >"$tmp/h.out" 2>"$tmp/h.err" && cat "$tmp/h.err" && grep -q '^usage: ' "$tmp/h.out" && [ ! -s "$tmp/h.err" ]
}
usage_error() { # pattern, command...: exit 2, stdout empty, one stderr line naming pattern (+ a "try --help")
  local pat=$1; shift
  "$@" >"$tmp/u.out" 2>"$tmp/u.err"; local rc=$?
  echo "exit $rc"; cat "$tmp/u.err"
  [ "$rc" -eq 2 ] && [ ! -s "$tmp/u.out" ] && head -1 "$tmp/u.err" | grep -qF -- "$pat" &&
    { [ "$(wc -l <"$tmp/u.err")" -eq 1 ] ||
      { [ "$(wc -l <"$tmp/u.err")" -eq 2 ] && sed -n 2p "$tmp/u.err" | grep -q -- '--help'; }; }
}
for t in sketchface sketchface-train sketchfaced; do
  check "$t --version" prints_version "$t" "$bin/$t" --version
  check "$t -h" prints_help "$bin/$t" -h
  check "$t --help" prints_help "$bin/$t" --help
done
check "sketchface: unknown command" usage_error "unknown command 'frobnicate'" "$bin/sketchface" frobnicate
check "sketchface: no command" usage_error "missing command" "$bin/sketchface"
check "sketchface pose: unknown option" usage_error "'--frobnicate'" "$bin/sketchface" pose --frobnicate
check "sketchface pose: a value missing" usage_error "'--model' needs a value" "$bin/sketchface" pose --fps "$data/lip_corners.json" --model
check "sketchface pose: no -o" usage_error "missing -o OUT" "$bin/sketchface" pose --model "$tmp/g.skm" --fps "$data/lip_corners.json"
check "sketchface pose: unknown format, before the model loads" usage_error "--format" "$bin/sketchface" pose --model /nonexistent.skm --fps "$data/lip_corners.json" --format png -o "$tmp/x"
check "sketchface pose: unknown view, before the model loads" usage_error "unknown view 'under'" "$bin/sketchface" pose --model /nonexistent.skm --fps "$data/lip_corners.json" --view under -o "$tmp/x"
check "sketchface animate: bad --fps" usage_error "--fps" "$bin/sketchface" animate --model "$tmp/g.skm" --keyframes "$data/keyframes.json" --fps 0 --glb "$tmp/x.glb"
check "sketchface animate: no output" usage_error "--obj-dir" "$bin/sketchface" animate --model "$tmp/g.skm" --keyframes "$data/keyframes.json"
check "sketchface-train: unknown option" usage_error "'--frobnicate'" "$bin/sketchface-train" --frobnicate
check "sketchface-train: a value missing" usage_error "'-o' needs a value" "$bin/sketchface-train" "$chars/ict-generic" -o
check "sketchface-train: no -o" usage_error "missing -o" "$bin/sketchface-train" "$chars/ict-generic"
check "sketchface-train: a bad count, before training" usage_error "--fp-k" "$bin/sketchface-train" "$chars/ict-generic" -o "$tmp/x.skm" --fp-k zero
check "sketchfaced: unknown option" usage_error "'--frobnicate'" "$bin/sketchfaced" --frobnicate
check "sketchfaced: a value missing" usage_error "'--listen' needs a value" "$bin/sketchfaced" --listen
check "sketchfaced: a stray argument" usage_error "unexpected argument 'serve'" "$bin/sketchfaced" serve
# A bad listen address is refused at once: no character is loaded or trained.
for spec in 127.0.0.1 127.0.0.1:99999 127.0.0.1: '[::1:80' '[127.0.0.1]:80' no-such-host.invalid:80; do
  check "sketchfaced: --listen '$spec' refused before training" bash -c "
    $(declare -f usage_error); tmp='$tmp'
    usage_error \"--listen '\$1'\" timeout 10 '$bin/sketchfaced' --listen \"\$1\" --characters '$chars' --data '$tmp/data' &&
    ! grep -q 'trained\|loaded' '$tmp/u.err'" _ "$spec"
done
check "sketchfaced: --listen-binary checked too" usage_error "--listen-binary" "$bin/sketchfaced" --listen-binary 127.0.0.1:x --characters "$chars" --data "$tmp/data"

# -o -: the mesh alone on stdout (112 908 bytes for the bundled character,
# as the file -o writes), the report on stderr.
"$bin/sketchface" pose --model "$tmp/g.skm" --strokes "$data/smile_lips.json" --format raw -o "$tmp/s.raw" >/dev/null
"$bin/sketchface" pose --model "$tmp/g.skm" --strokes "$data/smile_lips.json" --format raw -o - >"$tmp/s.stdout" 2>"$tmp/s.stderr"
check "pose -o -: stdout is exactly the mesh" bash -c "stat -c %s '$tmp/s.raw' '$tmp/s.stdout'; cmp '$tmp/s.raw' '$tmp/s.stdout' && test \$(stat -c %s '$tmp/s.stdout') -eq $((9409 * 12))"
check "pose -o -: the report on stderr" grep -q '8.4(lip_corner_r)' "$tmp/s.stderr"
check "animate --glb -: stdout is exactly the GLB" bash -c "'$bin/sketchface' animate --model '$tmp/g.skm' --keyframes '$data/keyframes.json' --glb - >'$tmp/a.stdout' 2>'$tmp/a.stderr' &&
  cmp '$tmp/a.glb' '$tmp/a.stdout' && grep -q '25 frames at 24 fps' '$tmp/a.stderr'"

# A host name where an address goes: --listen localhost:0 serves.
"$bin/sketchfaced" --listen localhost:0 --access-log off --characters "$chars" --models "$tmp/models" \
  --data "$tmp/data" 2>"$tmp/server.log" &
server=$!
for _ in $(seq 600); do grep -q 'ready\|stopped' "$tmp/server.log" && break; sleep 0.1; done
port=$(sed -n 's/.*HTTP on port \([0-9]*\).*/\1/p' "$tmp/server.log")
check "sketchfaced --listen localhost:0 serves" python3 -c '
import sys, urllib.request
with urllib.request.urlopen("http://localhost:%s/healthz" % sys.argv[1], timeout=10) as r:
    sys.exit(0 if r.status == 200 else 1)' "${port:-0}"
kill -TERM "$server" 2>/dev/null; wait "$server"; rc=$?
check "sketchfaced (localhost) exits 0 on SIGTERM" bash -c "[ $rc -eq 0 ] || { cat '$tmp/server.log'; false; }"
echo "$passed passed, $failed failed"
[ "$failed" -eq 0 ]
