# Sourced by bench/ceilings.sh. Item 5: resident memory of sketchfaced with
# one character and with both (models from the cache, after one pose request
# each, so the Draco encoder's buffers exist), and the model files' sizes.
rss_kb() { awk '/^VmRSS/ {print $2}' "/proc/$1/status"; }

memory() {
  mkdir -p "$tmp/one-character"
  ln -sfn "$PWD/characters/ict-generic" "$tmp/one-character/ict-generic"
  local rss1 rss2
  start_server m1 --characters "$tmp/one-character"
  head -1 "$requests" | curl -s -o /dev/null -H 'Content-Type: application/json' --data-binary @- \
    "http://127.0.0.1:$m1_http/v1/characters/ict-generic/pose"
  rss1=$(rss_kb "$m1_pid")
  stop_server "$m1_pid"
  start_server m2 --characters characters
  for ch in ict-generic ict-identity-b; do
    head -1 "$requests" | curl -s -o /dev/null -H 'Content-Type: application/json' --data-binary @- \
      "http://127.0.0.1:$m2_http/v1/characters/$ch/pose"
  done
  rss2=$(rss_kb "$m2_pid")
  stop_server "$m2_pid"
  local file
  file=$(stat -c %s "$tmp/models/ict-generic.skfm")
  emit "{\"section\":\"memory\",\"rss_one_character_kb\":$rss1,\"rss_two_characters_kb\":$rss2,\"per_character_kb\":$((rss2 - rss1)),\"base_kb\":$((2 * rss1 - rss2)),\"model_file_bytes\":$file}"
  tail -1 "$results"
}
