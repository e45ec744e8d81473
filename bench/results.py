#!/usr/bin/env python3
"""Turns the JSON lines of bench/ceilings.sh (and sketchface-draco --json)
into bench/results.json and prints the README's tables (markdown).
  bench/results.py RESULTS.jsonl OUT.json [NOTE]"""
import datetime
import json
import os
import platform
import sys

rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip().startswith("{")]
note = sys.argv[3] if len(sys.argv) > 3 else ""


def find(section, **kw):
    for r in rows:
        if r.get("section") == section and all(r.get(k) == v for k, v in kw.items()):
            return r
    return None


def get(r, *path):
    for p in path:
        if r is None or p not in r:
            return None
        r = r[p]
    return r


def fmt(v, unit=""):
    if v is None:
        return "not available"
    if isinstance(v, str):
        return v
    digits = 0 if abs(v) >= 100 else 2 if abs(v) >= 1 else 3
    return f"{v:,.{digits}f}{unit}".replace(",", " ")


summary = []


def row(what, ours, peer, limit, unit="", peer_unit=None, higher_is_better=False):
    ratio = None
    if isinstance(ours, (int, float)) and isinstance(peer, (int, float)) and peer:
        ratio = ours / peer
    summary.append({"what": what, "ours": ours, "ceiling_or_peer": peer, "unit": unit,
                    "ratio": None if ratio is None else round(ratio, 3), "limit": limit})


ceil = find("draco_ceiling")
ceil_mesh = get(ceil, "mesh_edgebreaker", "encode_ms")
ceil_cloud = get(ceil, "point_cloud_sequential", "encode_ms")
met = find("stages", source="/metrics")
inproc = find("stages", source="in-process")
pose_total = get(inproc, "total", "p50_ms")


def pose(label, tool, transport, conns):
    return find("pose", label=label, tool=tool, transport=transport, connections=conns)


row("Draco mesh encode of the posed 9409-vertex face, 14 bits, speed 5 (ms, server /metrics: our "
    "templated writer, Draco's bytes; vs Draco's own encoder through its C++ API, reused)",
    get(met, "encoding_ms"), ceil_mesh,
    "ours: Draco's entropy coder (EncodeSymbols) on the corrections, the rest learnt once; Draco's "
    "encoder rebuilds its corner table and traversal on every encode", "ms")
same = get(ceil, "mesh_templated", "identical")
row("templated mesh writer vs Draco's own encoder on the same posed mesh, in process (ms, "
    "sketchface-draco-ceiling; bytes identical: %s)" % ("yes" if same else "NO" if same is not None else "?"),
    get(ceil, "mesh_templated", "encode_ms"), ceil_mesh,
    "Draco's entropy coder (EncodeSymbols), three quarters of the writer's instructions", "ms")
r1 = pose("draco", "wrk", "http", 1)
row("pose + Draco reply, HTTP JSON, 1 connection, p50 (ms; ceiling: in-process posing p50 + "
    "Draco's encode)", get(r1, "latency_ms", "p50"),
    (pose_total + ceil_mesh) if pose_total and ceil_mesh else None,
    "posing (labelling first), then the templated writer (~0.6 ms, most of it Draco's entropy coder)",
    "ms")
for tool, transport in (("wrk", "http"), ("sketchface-load", "binary")):
    r = pose("draco", tool, transport, 64)
    row(f"pose + Draco reply, {transport}{' JSON' if tool == 'wrk' else ''}, 64 connections "
        f"({tool}, req/s; ceiling: one core doing only posing + Draco encode)",
        get(r, "req_per_s"), 1000 / (pose_total + ceil_mesh) if pose_total and ceil_mesh else None,
        "posing + the templated writer per request, on the cores the load generator leaves to the "
        "server's compute threads (--threads); the ceiling is Draco's encoder's", "req/s")
r = pose("none", "sketchface-load", "http", 64)
row("pose without mesh, HTTP binary frame, 64 connections (req/s; ceiling: one core doing "
    "only posing)", get(r, "req_per_s"), 1000 / pose_total if pose_total else None,
    "labelling's joint search, on the cores the load generator leaves", "req/s")
s = find("pose", label="stream", tool="wrk", transport="http", connections=64)
row("pose stream (positions as a Draco point cloud), HTTP, 64 connections (req/s; ceiling: "
    "posing + point-cloud encode on one core)",
    get(s, "req_per_s") if s and s.get("available", True) else None,
    1000 / (pose_total + ceil_cloud) if pose_total and ceil_cloud else None,
    "the stream branch's format: not in this tree" if not s or not s.get("available", True)
    else "posing on the cores the load generator leaves (the frame itself is written from a "
    "template in ~0.05 ms)", "req/s")
bound = find("stages", source="serial-bound")
s1 = pose("stream", "sketchface-load", "binary", 1)
row("pose stream, binary, 1 connection, p50 (ms; ceiling: the serial bound in process, posing + "
    "frame, sketchface-serial-bound)", get(s1, "latency_ms", "p50"),
    get(bound, "pose_stream", "p50_ms"),
    "posing (labelling first), then two thread hand-offs and 57 KB over loopback", "ms")
for c in (1, 64):
    ours = find("peers", label="sketchfaced-healthz", connections=c)
    ng = find("peers", label="nginx-return-200", connections=c)
    row(f"GET /healthz vs nginx `return 200` (1 worker), {c} connection{'s' if c > 1 else ''} "
        "(wrk, req/s)", get(ours, "req_per_s"), get(ng, "req_per_s"),
        "HTTP parsing + reply building per request; wrk shares the cores", "req/s")
size = get(find("peers", label="static-file"), "bytes")
ours = pose("draco", "wrk", "http", 64)
ng = find("peers", label="nginx-static-reply", connections=64)
row(f"pose + Draco reply vs nginx serving a static file of its size ({size} bytes), 64 "
    "connections (wrk, req/s)", get(ours, "req_per_s"), get(ng, "req_per_s"),
    "posing + encoding (~1.3 ms) against a cached file: the gap is compute, not I/O", "req/s")
mem = find("memory")
if mem:
    row("resident memory per loaded character (MB; peer: its model file)",
        mem["per_character_kb"] / 1024, mem["model_file_bytes"] / 1e6,
        "the model and posing state (about 13 MB in process, sketchface-pose-bench) plus the "
        "character's 36 poses and its Draco encoder's mesh", "MB")
anim = find("animation")
one = get(pose("draco", "wrk", "http", 1), "latency_ms", "p50")
row("12-frame in-between (paper Fig. 10) as glTF, end to end, p50 (ms; peer: 12 separate "
    "pose requests with Draco replies)", get(anim, "glb", "p50_ms"), 12 * one if one else None,
    "one GLB of plain float32 accessors (neutral + a morph target per keyframe): bytes, "
    "not compute; 12 pose requests pay 12 Draco encodes", "ms")
fan = find("fanout")
fan_ok = fan and fan.get("available", True)
last50 = get(fan, "last_ms", "p50") or get(fan, "p50_ms")
last99 = get(fan, "last_ms", "p99") or get(fan, "p99_ms")
row(f"fan-out: edit to the last of {get(fan, 'clients') or 200} WebSocket clients, p50 (ms; "
    f"peer: edit to the first client; p99 last {fmt(last99)} ms; bench/fanout.sh)",
    last50 if fan_ok else None, get(fan, "first_ms", "p50") if fan_ok else None,
    "one Draco encode per state, then one write per client on the event-loop thread"
    if fan_ok else "bench/fanout.sh (branch fanout) not in this tree", "ms")
p10k = find("scaling_points", source="in-process", points_per_stroke=10000)
p50 = find("scaling_points", source="in-process", points_per_stroke=50)
row("posing 4 strokes x 10 000 points vs x 50 points, in process, p50 (ms)",
    get(p10k, "total", "p50_ms"), get(p50, "total", "p50_ms"),
    "labelling: resampling and smoothing are linear in points; up to ~1000 points the "
    "fixed-size joint search dominates", "ms")
x1 = find("scaling_mesh", source="in-process", character="ict-generic")
x4 = find("scaling_mesh", source="in-process", character="ict-generic-x4")
row("FPs to mesh, 37 280 vs 9409 vertices, in process, p50 (ms)", get(x4, "mesh", "p50_ms"),
    get(x1, "mesh", "p50_ms"), "memory bandwidth of the 29-column basis (linear in vertices)", "ms")
c1 = find("scaling_mesh", source="draco-ceiling", character="ict-generic")
c4 = find("scaling_mesh", source="draco-ceiling", character="ict-generic-x4")
row("Draco encode, 37 280 vs 9409 vertices (ms, Draco's C++ API)",
    get(c4, "mesh_edgebreaker", "encode_ms"), get(c1, "mesh_edgebreaker", "encode_ms"),
    "edgebreaker is linear in triangles", "ms")

out = {
    "provisional": bool(note),
    "note": note,
    "command": "bench/run.sh",
    "date_utc": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M"),
    "machine": {"cores": os.cpu_count(), "cpu": next((l.split(":", 1)[1].strip() for l in
                open("/proc/cpuinfo") if l.startswith("model name")), platform.machine()),
                "load_average_at_end": os.getloadavg()},
    "summary": summary,
    "rows": rows,
}
with open(sys.argv[2], "w") as f:
    json.dump(out, f, indent=1)
    f.write("\n")

P = print
P(f"Benchmarks{' (PROVISIONAL: ' + note + ')' if note else ''}; machine: {out['machine']['cores']} "
  f"cores, {out['machine']['cpu']}; load average at the end {out['machine']['load_average_at_end'][0]:.1f}.")
P()
P("| what | ours | ceiling / peer | ratio | what limits it |")
P("|---|---|---|---|---|")
for s in summary:
    P(f"| {s['what']} | {fmt(s['ours'])} | {fmt(s['ceiling_or_peer'])} | "
      f"{'–' if s['ratio'] is None else fmt(s['ratio'])} | {s['limit']} |")
P()
P("Pose requests (108 stroke sets of 4 x 50 points, cycled; no cache):")
P()
P("| reply | tool | transport | connections | req/s | p50 ms | p99 ms | max ms | errors | bytes/reply |")
P("|---|---|---|---|---|---|---|---|---|---|")
for r in rows:
    if r.get("section") != "pose":
        continue
    if not r.get("available", True):
        P(f"| {r['label']} | {r.get('tool', 'all')} | {r.get('transport', 'all')} | – | not available | | | | | |")
        continue
    l = r["latency_ms"]
    P(f"| {r['label']} | {r['tool']} | {r['transport']} | {r['connections']} | {r['req_per_s']:.0f} | "
      f"{l['p50']:.2f} | {l['p99']:.2f} | {l['max']:.2f} | {r['errors']} | {r['bytes_per_reply']} |")
P()
P("HTTP peers (wrk, same settings):")
P()
P("| what | connections | req/s | p50 ms | p99 ms | max ms |")
P("|---|---|---|---|---|---|")
for r in rows:
    if r.get("section") == "peers" and "req_per_s" in r:
        l = r["latency_ms"]
        P(f"| {r['label']} | {r['connections']} | {r['req_per_s']:.0f} | {l['p50']:.3f} | "
          f"{l['p99']:.3f} | {l['max']:.3f} |")
P()
if met and inproc:
    P("Per stage, one request (ms): server /metrics over a one-connection run, and in process:")
    P()
    P("| stage | server (mean) | in process p50 | in process mean |")
    P("|---|---|---|---|")
    for k in ("labelling", "completion", "mesh"):
        P(f"| {k} | {met[k + '_ms']:.3f} | {inproc[k]['p50_ms']:.3f} | {inproc[k]['mean_ms']:.3f} |")
    P(f"| Draco encoding | {met['encoding_ms']:.3f} | – | – |")
    P(f"| HTTP + frame parsing, reply building (server total − stages) | {met['parse_and_reply_ms']:.3f} | – | – |")
    P(f"| server total (request parsed → reply queued) | {met['server_total_ms']:.3f} | – | – |")
    P()
P("Scaling with stroke points (4 strokes, front view):")
P()
P("| points per stroke | in process p50 ms | labelling p50 ms | server, no mesh, p50 ms | server req/s |")
P("|---|---|---|---|---|")
for r in rows:
    if r.get("section") == "scaling_points" and r.get("source") == "in-process":
        p = r["points_per_stroke"]
        s = find("scaling_points", label=f"points={p}")
        P(f"| {p} | {r['total']['p50_ms']:.3f} | {r['labelling']['p50_ms']:.3f} | "
          f"{fmt(get(s, 'latency_ms', 'p50'))} | {fmt(get(s, 'req_per_s'))} |")
P()
P("Scaling with mesh size:")
P()
P("| character | vertices | FPs → mesh p50 ms | Draco encode ms (C++ API) | Draco bytes | pose + Draco via server p50 ms | pose, no mesh, via server p50 ms |")
P("|---|---|---|---|---|---|---|")
for ch in ("ict-generic", "ict-generic-x4"):
    ip = find("scaling_mesh", source="in-process", character=ch)
    dc = find("scaling_mesh", source="draco-ceiling", character=ch)
    sd = find("scaling_mesh", label=f"{ch} draco")
    sn = find("scaling_mesh", label=f"{ch} none")
    P(f"| {ch} | {get(ip, 'vertices')} | {fmt(get(ip, 'mesh', 'p50_ms'))} | "
      f"{fmt(get(dc, 'mesh_edgebreaker', 'encode_ms'))} | {get(dc, 'mesh_edgebreaker', 'bytes')} | "
      f"{fmt(get(sd, 'latency_ms', 'p50'))} | {fmt(get(sn, 'latency_ms', 'p50'))} |")
P()
if anim:
    P(f"Animation, {anim['frames']} frames: glTF {anim['glb']['bytes']} bytes p50 "
      f"{anim['glb']['p50_ms']} ms p99 {anim['glb']['p99_ms']} ms; JSON frames {anim['json']['bytes']} "
      f"bytes p50 {anim['json']['p50_ms']} ms p99 {anim['json']['p99_ms']} ms.")
    P()
if mem:
    P(f"Memory: sketchfaced RSS {mem['rss_one_character_kb'] / 1024:.1f} MB with one character, "
      f"{mem['rss_two_characters_kb'] / 1024:.1f} MB with two: {mem['per_character_kb'] / 1024:.1f} MB "
      f"per character, {mem['base_kb'] / 1024:.1f} MB base; model file {mem['model_file_bytes'] / 1e6:.2f} MB.")
    P()
dr = [r for r in rows if r.get("section") == "draco_settings"]
if dr:
    P("Draco settings (36 training poses of ict-generic, sketchface-draco):")
    P()
    P("| connectivity | bits | speed | mean bytes | ratio to raw | encode ms | Draco's encoder ms | writer "
      "| decode ms | max error (cm) |")
    P("|---|---|---|---|---|---|---|---|---|---|")
    for r in dr:
        mesh_row = r.get("templated", -1) >= 0
        draco_ms = f"{r['draco_encode_ms']:.2f}" if mesh_row and "draco_encode_ms" in r else "–"
        writer = ("template" if r["templated"] else "Draco") if mesh_row else "–"
        P(f"| {r['connectivity']} | {r['bits']} | {r['speed']} | {r['mean_bytes']:.0f} | "
          f"{r['ratio_to_raw']:.3f} | {r['encode_ms']:.2f} | {draco_ms} | {writer} | {r['decode_ms']:.2f} | "
          f"{r['max_error_cm']:.4f} |")
    P()
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from loops_table import table  # noqa: E402 (bench/loops_vs_pool.sh's rows)
for line in table(rows):
    P(line)
print(f"(results: {sys.argv[2]})")
