# Sourced by bench/ceilings.sh. Item 1: POST .../pose with the 108 stroke
# sets (4 strokes x 50 points, cycled so no cache can answer), wrk (JSON
# bodies) and sketchface-load (binary frames over HTTP, and the binary port)
# at 1, 16 and 64 connections, for every reply configuration below.
#
# A configuration per line: name | Accept for wrk's JSON POSTs | sketchface-load
# --format | query string for wrk. A new format or option is one more line;
# one the server does not offer is reported "not available".
pose_configs=(
  "draco|application/x-draco|draco|"
  "none|application/json|none|"
  "stream|application/x-draco|stream|?mesh=stream"
  "weights|application/octet-stream|weights|?mesh=weights"
)
pose_connections=(1 16 64)

pose_load() {
  local base="http://127.0.0.1:$s_http/v1/characters/ict-generic/pose" line name accept format query
  for line in "${pose_configs[@]}"; do
    IFS='|' read -r name accept format query <<<"$line"
    local url=$base$query
    local status
    status=$(head -1 "$requests" | curl -s -o /dev/null -w '%{http_code}' -H 'Content-Type: application/json' \
             -H "Accept: $accept" --data-binary @- "$url" || true)
    if [ "$status" != 200 ]; then
      echo "pose $name: not available (HTTP $status for Accept: $accept)"
      emit "{\"section\":\"pose\",\"label\":\"$name\",\"available\":false,\"accept\":\"$accept\",\"http_status\":\"$status\"}"
      continue
    fi
    for c in "${pose_connections[@]}"; do
      wrk_row pose "$name" "$c" "$url" "$requests" "$accept"
      if [ "$format" != "-" ]; then
        load_row pose "$name" http "$s_http" "$c" "$format" "$requests" ||
          emit "{\"section\":\"pose\",\"label\":\"$name\",\"tool\":\"sketchface-load\",\"transport\":\"http\",\"available\":false}"
        load_row pose "$name" binary "$s_bin" "$c" "$format" "$requests" ||
          emit "{\"section\":\"pose\",\"label\":\"$name\",\"tool\":\"sketchface-load\",\"transport\":\"binary\",\"available\":false}"
      fi
    done
  done
}
