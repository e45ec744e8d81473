# Sourced by bench/ceilings.sh. Item 3: the cost of one request by stage, from
# the server's /metrics around a one-connection run (labelling, completion,
# mesh, Draco encoding; the rest of the server's time per request is HTTP and
# frame parsing and building the reply), and in process (sketchface-pose-bench;
# sketchface-serial-bound: posing + stream frame or full mesh, the serial bound).
metrics_snapshot() { curl -s "http://127.0.0.1:$s_http/metrics"; }

stages() {
  metrics_snapshot >"$tmp/metrics.before"
  load_row stages draco http "$s_http" 1 draco "$requests" >/dev/null
  metrics_snapshot >"$tmp/metrics.after"
  python3 - "$tmp/metrics.before" "$tmp/metrics.after" <<'PY' | tee -a "$results"
import json, re, sys
def read(path):
    m = {}
    for line in open(path):
        g = re.match(r'^(\w+)(\{[^}]*\})? ([0-9.eE+-]+)$', line.strip())
        if g:
            m[g.group(1) + (g.group(2) or "")] = float(g.group(3))
    return m
a, b = read(sys.argv[1]), read(sys.argv[2])
d = lambda k: b.get(k, 0) - a.get(k, 0)
poses = d("sketchface_poses_total") or 1
out = {"section": "stages", "source": "/metrics", "poses": int(poses)}
for s in ("labelling", "completion", "mesh", "encoding"):
    out[s + "_ms"] = round(d('sketchface_pose_stage_seconds_total{stage="%s"}' % s) / poses * 1e3, 4)
n = d('sketchface_request_duration_seconds_count{route="pose"}') or 1
out["server_total_ms"] = round(d('sketchface_request_duration_seconds_sum{route="pose"}') / n * 1e3, 4)
out["parse_and_reply_ms"] = round(out["server_total_ms"] - sum(out[s + "_ms"] for s in
                                  ("labelling", "completion", "mesh", "encoding")), 4)
print(json.dumps(out))
PY
  OPENBLAS_NUM_THREADS=1 "$build/bench/sketchface-pose-bench" "$tmp/models/ict-generic.skfm" 5 50 --json |
    python3 -c 'import json, sys; r = json.load(sys.stdin); r.update(section="stages", source="in-process"); print(json.dumps(r))' |
    tee -a "$results"
  # The serial lower bound of a request with a mesh: posing, then the
  # stream frame or the full Draco mesh, in process on one core.
  OPENBLAS_NUM_THREADS=1 "$build/bench/sketchface-serial-bound" "$tmp/models/ict-generic.skfm" \
    characters/ict-generic 3 --json |
    python3 -c 'import json, sys; r = json.load(sys.stdin); r.update(section="stages", source="serial-bound"); print(json.dumps(r))' |
    tee -a "$results"
}
