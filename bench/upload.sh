#!/usr/bin/env bash
# Characters uploaded to a running server (docs/own-character.md), the
# issue-19 figures on one machine: how long POST /v1/characters?wait=1 takes
# for the bundled face as a 36-pose GLB (9409 vertices; import + FP transfer
# + train + store + encoders), ROUNDS times, and the posing latency an open
# loop of RATE requests/s sees while characters train back to back against
# the same load with nothing training. JSON lines into
# bench/results-upload.json, a summary on stdout.
#   bench/upload.sh [BUILD_DIR] [ROUNDS] [RATE]
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build-bench}
rounds=${2:-5}
rate=${3:-200}
results=bench/results-upload.json
: >"$results"
source bench/lib.sh
bench_tmp
models_and_requests
start_server s
url="http://127.0.0.1:$s_http/v1/characters"

# The face as shape keys: one keyframe per example pose but the neutral.
keys=$(awk -F'\t' 'NR > 2 { printf "%s{\"time\": %d, \"pose\": \"%s\"}", (n++ ? ", " : ""), n, $2 }' \
       characters/ict-generic/poses.tsv)
curl -sf -H 'Content-Type: application/json' --data "{\"keyframes\": [$keys]}" \
  "$url/ict-generic/animate?fps=1" -o "$tmp/face.glb"
echo "face.glb: $(stat -c %s "$tmp/face.glb") bytes"

# Ready in: the whole request, as a client sees it (loopback).
for i in $(seq "$rounds"); do
  out=$(curl -s -o "$tmp/reply" -w '%{http_code} %{time_total}' -H 'Content-Type: model/gltf-binary' \
          --data-binary @"$tmp/face.glb" "$url?id=face-$i&wait=1")
  read -r code secs <<<"$out"
  [ "$code" = 201 ] || { echo "bench: upload $i answered $code: $(cat "$tmp/reply")" >&2; exit 1; }
  emit "{\"section\":\"ready\",\"round\":$i,\"seconds\":$secs}"
  echo "upload $i: ready in $secs s"
  curl -sf -X DELETE "$url/face-$i" >/dev/null
done

# Posing latency: the same open loop, idle and while uploads train.
load() { # LABEL
  "$build/bench/sketchface-load" --http --port "$s_http" --rate "$rate" --connections 16 \
    --duration "$secs" --format draco --requests-file "$requests" --json 2>/dev/null |
    python3 -c 'import json, sys; r = json.loads(sys.stdin.read()); r["label"] = sys.argv[1]
r["section"] = "latency"; print(json.dumps(r))' "$1"
}
secs=10
row=$(load idle); emit "$row"; echo "$row"
# Uploads back to back for the whole run: the background thread always training.
load training >"$tmp/row" &
lp=$!
n=0
while kill -0 $lp 2>/dev/null; do
  n=$((n + 1))
  curl -sf -o /dev/null -H 'Content-Type: model/gltf-binary' --data-binary @"$tmp/face.glb" \
    "$url?id=busy-$n&wait=1"
  curl -sf -X DELETE "$url/busy-$n" >/dev/null
done
wait $lp
row=$(python3 -c 'import json, sys; r = json.loads(sys.argv[1]); r["uploads"] = int(sys.argv[2])
print(json.dumps(r))' "$(cat "$tmp/row")" "$n")
emit "$row"; echo "$row"
