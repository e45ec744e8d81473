#!/usr/bin/env bash
# Shared sessions through the C client's WebSocket mode (`sketchface-client
# session ...`) against the real server: several clients on one session see
# the same states in the same order, a late joiner gets the state, undo/redo,
# a slow consumer skipped to the latest state while the others go on, bad
# frames closed with their codes.
#   session_client_test.sh BUILD_DIR CHARACTERS_DIR DATA_DIR
set -uo pipefail
build=$1 characters=$2 data=$3
# shellcheck source=tests/shell_test_lib.sh
. "$(dirname "$0")/shell_test_lib.sh"

# One character is enough here (and halves the training at start).
mkdir "$tmp/characters" && ln -s "$(realpath "$characters/ict-generic")" "$tmp/characters/"
start_server --characters "$tmp/characters" --models "$tmp" --data "$tmp/data" --max-participants 8
C() { "$build/client_c/sketchface-client" --port "$http" --timeout 60000 "$@"; }
smile="$data/smile_lips.json" corners="$data/lip_corners.json"
states() { grep -E '^(state|pose) ' "$1"; } # without the participant notices
wait_files() { for _ in $(seq 600); do for f in "$@"; do [ -e "$f" ] || { sleep 0.1; continue 2; }; done; return 0; done; return 1; }
# Sequence numbers of the pose lines are 0 (welcome), then 1, 2, ... N with none missing.
seqs_complete() { # file, N
  [ "$(grep '^pose ' "$1" | sed 's/pose seq=\([0-9]*\).*/\1/' | tr '\n' ' ')" = "$(seq -s ' ' 0 "$2") " ]
}
pose_of() { grep "^pose seq=$2 " "$1" | cut -d' ' -f3-; } # file, seq: component, FP digest, mesh size

# Three watchers, two editors at once (JSON and binary POSE frames): 12 edits.
id=$(C session create ict-generic)
check "session created" test -n "$id"
watchers=()
for w in 1 2 3; do C session watch "$id" --until-seq 12 --ready "$tmp/ready$w" >"$tmp/w$w" & watchers+=($!); done
wait_files "$tmp/ready1" "$tmp/ready2" "$tmp/ready3"
C session edit "$id" --name a --repeat 3 "@$smile" undo >"$tmp/ea" & ea=$!
C session edit "$id" --name b --repeat 3 "bin:$smile" clear >"$tmp/eb" & eb=$!
wait $ea; rc_a=$?; wait $eb; rc_b=$?
wait "${watchers[@]}"
check "two editors: every edit acknowledged" test "$rc_a$rc_b $(cat "$tmp/ea" "$tmp/eb" | grep -c '^ack ')" = "00 12"
check "three watchers: states 0..12, none missing" bash -c "$(declare -f seqs_complete); seqs_complete '$tmp/w1' 12 && seqs_complete '$tmp/w2' 12 && seqs_complete '$tmp/w3' 12"
states "$tmp/w1" >"$tmp/s1"; states "$tmp/w2" >"$tmp/s2"; states "$tmp/w3" >"$tmp/s3"
check "three watchers: identical states in identical order" bash -c "cmp '$tmp/s1' '$tmp/s2' && cmp '$tmp/s1' '$tmp/s3'"
check "both editors' edits interleaved in one order" bash -c "grep -q 'edit=undo' '$tmp/s1' && grep -q 'edit=clear' '$tmp/s1'"

# A late joiner gets the latest state at once.
C session watch "$id" --count 2 >"$tmp/late"
check "late joiner: welcome at seq 12" grep -q '^welcome seq=12$' "$tmp/late"
check "late joiner: the same pose as the others" test "$(pose_of "$tmp/late" 12)" = "$(pose_of "$tmp/w1" 12)"

# Undo and redo give back the earlier poses exactly; refusals take no seq.
id=$(C session create ict-generic)
C session watch "$id" --until-seq 4 --ready "$tmp/ready_u" >"$tmp/wu" & wu=$!
wait_files "$tmp/ready_u"
check "undo/redo edits acknowledged" C session edit "$id" "@$smile" "@$corners" undo redo
wait $wu
check "undo: the pose before the last edit" test "$(pose_of "$tmp/wu" 3)" = "$(pose_of "$tmp/wu" 1)"
check "redo: the pose of the undone edit" test "$(pose_of "$tmp/wu" 4)" = "$(pose_of "$tmp/wu" 2)"
check "undo and redo differ" test "$(pose_of "$tmp/wu" 3)" != "$(pose_of "$tmp/wu" 4)"
C session edit "$id" redo '{"type": "bogus"}' >"$tmp/refused"; rc=$?
check "refused edits: exit 3, status 400" bash -c "[ $rc -eq 3 ] && [ \$(grep -c '^error status=400' '$tmp/refused') -eq 2 ]"
check "refused edits: nothing to redo" grep -q 'nothing to redo' "$tmp/refused"
C session watch "$id" --count 1 >"$tmp/after"
check "refused edits take no sequence number" grep -q '^welcome seq=4$' "$tmp/after"

# A slow consumer (stops reading, small receive buffer) is skipped to the
# latest state; the others get every state meanwhile.
id=$(C session create ict-generic)
n=101
C session watch "$id" --rcvbuf 65536 --stall-until "$tmp/go" --until-seq $n --ready "$tmp/ready_s" >"$tmp/slow" & slow=$!
C session watch "$id" --until-seq $n --ready "$tmp/ready_f" >"$tmp/fast" & fast=$!
wait_files "$tmp/ready_s" "$tmp/ready_f"
C session edit "$id" '{"type": "keyframe_add", "time": 0}' >/dev/null
check "slow consumer: 100 more edits acknowledged" C session edit "$id" --repeat 50 \
  '{"type": "keyframe_move", "id": 1, "time": 1}' '{"type": "keyframe_move", "id": 1, "time": 2}'
wait $fast
check "slow consumer: the others get every state meanwhile" bash -c "$(declare -f seqs_complete); seqs_complete '$tmp/fast' $n"
touch "$tmp/go"
wait $slow
got=$(grep -c '^pose ' "$tmp/slow")
check "slow consumer: skipped to the latest state or closed 1008 ($got of $((n + 1)) states)" \
  bash -c "grep -q '^pose seq=$n ' '$tmp/slow' && [ $got -lt $((n / 2)) ] || grep -q '^closed code=1008' '$tmp/slow'"

# Bad frames close with the right code; the server carries on.
check "unmasked frame: closed 1002" bash -c "$(declare -f C); http=$http build=$build; C session bad $id unmasked | grep -qx 'closed code=1002'"
check "invalid UTF-8 text: closed 1007" bash -c "$(declare -f C); http=$http build=$build; C session bad $id utf8 | grep -qx 'closed code=1007'"
check "message over --max-frame-bytes: closed 1009" bash -c "$(declare -f C); http=$http build=$build; C session bad $id oversize | grep -qx 'closed code=1009'"
check "the session still serves after bad frames" bash -c "$(declare -f C); http=$http build=$build; C session watch $id --count 1 | grep -q '^welcome seq=$n$'"
C session watch nosuch --count 1 >"$tmp/nosuch" 2>&1; rc=$?
check "unknown session: exit 1 with the server's 404" bash -c "[ $rc -eq 1 ] && grep -q '404 unknown session' '$tmp/nosuch'"

# The editing tools through the C client's JSON messages: a pin, a drag, a
# saved pose; a drag of an unknown FP refused (exit 3).
id=$(C session create ict-generic)
check "editing tools acknowledged" C session edit "$id" '{"type": "pin", "ids": ["brow_l"]}' \
  '{"type": "drag_fp", "id": "8.3", "to": [2.6, -4.2]}' '{"type": "save_pose", "name": "corner"}'
C session edit "$id" '{"type": "drag_fp", "id": "99.9", "to": [0, 0]}' >"$tmp/baddrag"; rc=$?
check "a drag of an unknown FP: exit 3, status 400" bash -c "[ $rc -eq 3 ] && grep -q '^error status=400' '$tmp/baddrag'"
check "the library holds the saved pose" python3 -c "
import json, sys, urllib.request
poses = json.load(urllib.request.urlopen('http://127.0.0.1:$http/v1/sessions/$id/poses'))['poses']
sys.exit(0 if [p['name'] for p in poses] == ['corner'] else 1)"

# A full session (--max-participants 8) refuses the next join with 503;
# participants that vanish without a close free their places.
id=$(C session create ict-generic)
full=()
for w in $(seq 8); do # not through C(): $! must be the client itself, to kill it
  "$build/client_c/sketchface-client" --port "$http" session watch "$id" --ready "$tmp/full$w" >/dev/null 2>&1 & full+=($!)
done
wait_files $(for w in $(seq 8); do echo "$tmp/full$w"; done)
C session watch "$id" --count 1 >"$tmp/ninth" 2>&1; rc=$?
check "a full session: the 9th join refused with 503" bash -c "[ $rc -eq 1 ] && grep -q '503 session full' '$tmp/ninth'"
kill "${full[@]}"; wait "${full[@]}" 2>/dev/null
for _ in $(seq 100); do C session watch "$id" --count 1 >"$tmp/again" 2>&1 && break; sleep 0.1; done
check "places freed by vanished participants" grep -q '^welcome seq=0$' "$tmp/again"

kill -TERM "$pid"; wait "$pid"; rc=$?; pid=
check "server exits 0 on SIGTERM" test "$rc" -eq 0
echo "$passed passed, $failed failed"
[ "$failed" -eq 0 ]
