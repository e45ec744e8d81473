# Sourced by bench/ceilings.sh. Item 8: cost against stroke points (10 to
# 10 000 per stroke, 4 strokes; in process and through the server without a
# mesh) and against mesh size (the bundled 9409-vertex face and a midpoint
# subdivision of it, 37 280 vertices, from sketchface-subdivide: FPs -> mesh
# in process, Draco's own encode time, and a pose with a Draco reply through
# a server holding it).
scaling_points=(10 50 100 1000 10000)

scaling() {
  local p
  for p in "${scaling_points[@]}"; do
    "$build/bench/sketchface-bench-requests" "$tmp/models/ict-generic.skfm" "$p" >"$tmp/req$p.jsonl" 2>/dev/null
    OPENBLAS_NUM_THREADS=1 "$build/bench/sketchface-pose-bench" "$tmp/models/ict-generic.skfm" 1 "$p" --json |
      python3 -c 'import json, sys; r = json.load(sys.stdin); r.update(section="scaling_points", source="in-process"); print(json.dumps(r))' |
      tee -a "$results"
    load_row scaling_points "points=$p" http "$s_http" 1 none "$tmp/req$p.jsonl"
  done
  local big=$tmp/big-character
  mkdir -p "$big"
  "$build/bench/sketchface-subdivide" characters/ict-generic "$big/ict-generic-x4"
  "$build/server/sketchface-train" -q "$big/ict-generic-x4" -o "$tmp/models/ict-generic-x4.skfm"
  local ch
  for ch in ict-generic ict-generic-x4; do
    local dir=characters/$ch
    [ "$ch" = ict-generic-x4 ] && dir=$big/$ch
    OPENBLAS_NUM_THREADS=1 "$build/bench/sketchface-pose-bench" "$tmp/models/$ch.skfm" 2 50 --json |
      python3 -c 'import json, sys; r = json.load(sys.stdin); r.update(section="scaling_mesh", source="in-process", character=sys.argv[1]); print(json.dumps(r))' "$ch" |
      tee -a "$results"
    "$build/bench/sketchface-draco-ceiling" "$dir" "" 20 |
      python3 -c 'import json, sys; r = json.load(sys.stdin); r.update(section="scaling_mesh", source="draco-ceiling"); print(json.dumps(r))' |
      tee -a "$results"
  done
  start_server x4 --characters "$big"
  local x4_url="http://127.0.0.1:$x4_http/v1/characters/ict-generic-x4/pose"
  wrk_row scaling_mesh "ict-generic-x4 draco" 1 "$x4_url" "$requests" application/x-draco
  wrk_row scaling_mesh "ict-generic-x4 none" 1 "$x4_url" "$requests" application/json
  stop_server "$x4_pid"
  wrk_row scaling_mesh "ict-generic draco" 1 "http://127.0.0.1:$s_http/v1/characters/ict-generic/pose" "$requests" application/x-draco
  wrk_row scaling_mesh "ict-generic none" 1 "http://127.0.0.1:$s_http/v1/characters/ict-generic/pose" "$requests" application/json
}
