#!/usr/bin/env python3
"""The "loop per core vs compute pool" table (markdown) from the section
"loops" rows of bench/loops_vs_pool.sh; bench/results.py prints it too.
  bench/loops_table.py RESULTS.jsonl"""
import json
import sys

DESIGNS = ("pool-2", "loops-2", "loops-2-rr", "loop-1")


def table(rows):
    rows = [r for r in rows if r.get("section") == "loops"]
    if not rows:
        return []
    by = {(r["label"], r.get("tool"), r.get("connections")): r for r in rows}
    out = ["Loop per core vs compute pool (bench/loops_vs_pool.sh): req/s, p50 / p99 ms. "
           "pool-2: one loop + 2 compute threads; loops-2: --loops 2 (SO_REUSEPORT); "
           "loop-1: --threads 0.", "",
           "Each cell: req/s, p50 / p99 ms, server CPU ms per request; for the loop "
           "designs also the less busy loop's share of the row's replies (50 %: even).", "",
           "| reply | tool | connections | " + " | ".join(DESIGNS) + " |",
           "|---|---|---|" + "---|" * len(DESIGNS)]
    for reply in ("draco", "stream", "none"):
        for tool in ("wrk", "sketchface-load"):
            for c in (1, 16, 64):
                cells = []
                for d in DESIGNS:
                    r = by.get((f"{d} {reply}", tool, c))
                    if not r or "latency_ms" not in r:
                        cells.append("–")
                        continue
                    l = r["latency_ms"]
                    err = f", {r['errors']} errors" if r.get("errors") else ""
                    cpu = r.get("server_cpu_ms_per_request")
                    cpu = f", {cpu:.2f}" if cpu is not None else ""
                    split = r.get("pose_replies_per_loop")
                    split = (f", {min(split) / max(sum(split), 1):.0%}"
                             if split and None not in split else "")
                    cells.append(f"{r['req_per_s']:.0f}, {l['p50']:.2f} / {l['p99']:.2f}{cpu}"
                                 f"{split}{err}")
                if any(x != "–" for x in cells):
                    out.append(f"| {reply} | {tool} | {c} | " + " | ".join(cells) + " |")
    mem = [by.get((f"{d} memory", None, None)) for d in DESIGNS]  # and each loop's replies
    if any(mem):
        out += ["", "| | " + " | ".join(DESIGNS) + " |", "|---|" + "---|" * len(DESIGNS),
                "| RSS after the runs (MB) | " +
                " | ".join(f"{m['rss_kb'] / 1024:.1f}" if m else "–" for m in mem) + " |",
                "| peak RSS (MB) | " +
                " | ".join(f"{m['hwm_kb'] / 1024:.1f}" if m else "–" for m in mem) + " |",
                "| threads | " + " | ".join(str(m["threads"]) if m else "–" for m in mem) + " |",
                "| pose replies per loop, all rows | " +
                " | ".join(" / ".join(str(x) for x in m["pose_replies_per_loop"])
                           if m and m.get("pose_replies_per_loop") else "–" for m in mem) + " |"]
    return out + [""]


if __name__ == "__main__":
    print("\n".join(table([json.loads(l) for l in open(sys.argv[1]) if l.strip().startswith("{")])))
