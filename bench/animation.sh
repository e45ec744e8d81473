# Sourced by bench/ceilings.sh. Item 6: a 12-frame in-between sequence (paper
# Fig. 10: neutral to smile, 12 frames at 22 fps over 0.5 s) end to end,
# POST .../animate as glTF (morph targets) and as JSON frames; one connection,
# sequential requests, p50/p99 of the wall time.
animation() {
  python3 - "$s_http" "$secs" <<'PY' | tee -a "$results"
import http.client, json, sys, time
port, secs = int(sys.argv[1]), float(sys.argv[2])
body = json.dumps({"tension": 0, "keyframes": [{"time": 0.0, "pose": "neutral"},
                                                {"time": 0.5, "pose": "smile"}]})
out = {"section": "animation", "frames": 12, "fps": 22}
conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
for accept, key in (("model/gltf-binary", "glb"), ("application/json", "json")):
    times, size, end = [], 0, time.monotonic() + secs
    while time.monotonic() < end or len(times) < 5:
        t0 = time.monotonic()
        conn.request("POST", "/v1/characters/ict-generic/animate?fps=22", body,
                     {"Content-Type": "application/json", "Accept": accept})
        r = conn.getresponse()
        data = r.read()
        times.append((time.monotonic() - t0) * 1e3)
        if r.status != 200:
            sys.exit("animate: HTTP %d: %s" % (r.status, data[:200]))
        size = len(data)
        if key == "json":
            out["frames"] = len(json.loads(data)["frames"])
    times.sort()
    out[key] = {"requests": len(times), "p50_ms": round(times[len(times) // 2], 3),
                "p99_ms": round(times[int(0.99 * len(times))], 3), "bytes": size}
print(json.dumps(out))
PY
}
