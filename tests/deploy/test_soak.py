#!/usr/bin/env python3
"""Soak: full load for SOAK_SECONDS (default 10; bench/soak.sh: 600).

usage: test_soak.py BUILD_DIR CHARACTERS_DIR

sketchface-load (closed loop, SOAK_CONNECTIONS connections, Draco meshes,
over HTTP and the binary port) keeps the server busy while a WebSocket
client edits a shared session without pause (strokes, undo, keyframes
added and deleted) and a second one watches. The server's RSS and open
descriptors are sampled every second. Pass: no error response and no
refused edit, RSS flat after warm-up (the last half's peak within
SOAK_RSS_SLACK_MIB of the first half's), descriptors back to where they
started once the load stops.
"""
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
import test_server as ts  # noqa: E402  (argv: BUILD_DIR CHARACTERS_DIR)
from test_sessions import WS, http  # noqa: E402
from one_character import one_character, shared_models  # noqa: E402

SECONDS = int(os.environ.get("SOAK_SECONDS", "10"))
CONNECTIONS = int(os.environ.get("SOAK_CONNECTIONS", "4"))
RSS_SLACK_MIB = float(os.environ.get("SOAK_RSS_SLACK_MIB", "8"))
LOAD = os.path.join(ts.BUILD, "bench", "sketchface-load")


def rss_mib(pid):
    with open("/proc/%d/status" % pid) as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return 0.0


def fds(pid):
    return len(os.listdir("/proc/%d/fd" % pid))


class SoakTest(unittest.TestCase):
    def test_soak(self):
        data = tempfile.mkdtemp(prefix="sketchface-soak-")
        chars = one_character(ts.CHARACTERS)
        srv = ts.Server("--data", data, "--characters", chars, "--models", shared_models(ts.BUILD))
        try:
            self.soak(srv, data)
        finally:
            srv.stop()
            shutil.rmtree(data, ignore_errors=True)
            shutil.rmtree(chars, ignore_errors=True)

    def soak(self, srv, data):
        pid = srv.proc.pid
        status, doc = http(srv, "POST", "/v1/sessions", {"character": ts.CHAR})
        self.assertEqual(status, 201)
        sid = doc["id"]
        fds0 = fds(pid)
        loads = [subprocess.Popen([LOAD, "--port", str(port), "--" + tr, "--connections",
                                   str(CONNECTIONS), "--duration", str(SECONDS), "--format", "draco",
                                   "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                 for tr, port in (("http", srv.http_port), ("binary", srv.binary_port))]
        stop = threading.Event()
        edits = {"sent": 0, "acked": 0, "errors": [], "states_seen": 0}

        def editor():
            ws = WS(srv.http_port, "/v1/sessions/%s/ws?name=editor" % sid)
            ws.recv_state()
            cycle = [{"type": "stroke", "view": "front", "strokes": ts.SMILE["strokes"]},
                     {"type": "keyframe_add", "time": 1.0},
                     {"type": "undo"}, {"type": "redo"},
                     {"type": "keyframe_delete"},
                     {"type": "clear"}]
            last_key = None
            while not stop.is_set():
                for msg in cycle:
                    msg = dict(msg, ref=str(edits["sent"]))
                    if msg["type"] == "keyframe_delete":
                        msg["id"] = last_key
                    ws.send_json(msg)
                    edits["sent"] += 1
                    reply = ws.recv_json(("ack", "error"))
                    if reply["type"] == "error":
                        edits["errors"].append(reply)
                    else:
                        edits["acked"] += 1
                        last_key = reply.get("keyframe", last_key)
            ws.close()

        def watcher():
            ws = WS(srv.http_port, "/v1/sessions/%s/ws?name=watcher" % sid)
            try:
                while not stop.is_set():
                    if ws.recv_json(("state",)):
                        edits["states_seen"] += 1
            except (EOFError, OSError):
                pass
            ws.close()

        threads = [threading.Thread(target=editor), threading.Thread(target=watcher, daemon=True)]
        for t in threads:
            t.start()
        samples = []
        t0 = time.time()
        while any(p.poll() is None for p in loads):
            samples.append((time.time() - t0, rss_mib(pid), fds(pid)))
            time.sleep(1)
        stop.set()
        threads[0].join(30)
        results = []
        for p in loads:
            out, err = p.communicate(timeout=30)
            self.assertEqual(p.returncode, 0, err)
            results.append(json.loads(out.strip().splitlines()[-1]))
        time.sleep(1.5)  # the load generators' connections close
        fds_end = fds(pid)
        half = len(samples) // 2
        early = max(s[1] for s in samples[:half]) if half else samples[0][1]
        late = max(s[1] for s in samples[half:])
        db = os.path.getsize(os.path.join(data, "sketchface.db"))
        figures = {
            "seconds": SECONDS, "connections_per_transport": CONNECTIONS,
            "requests": [r["requests"] for r in results], "errors": [r["errors"] for r in results],
            "req_per_s": [r["req_per_s"] for r in results],
            "p99_ms": [r["latency_ms"]["p99"] for r in results],
            "edits_sent": edits["sent"], "edits_acked": edits["acked"],
            "edit_errors": len(edits["errors"]), "states_seen_by_watcher": edits["states_seen"],
            "rss_mib": {"first": round(samples[0][1], 1), "first_half_max": round(early, 1),
                        "second_half_max": round(late, 1), "end": round(samples[-1][1], 1)},
            "fds": {"start": fds0, "max": max(s[2] for s in samples), "end": fds_end},
            "db_bytes": db,
        }
        print("soak figures:", json.dumps(figures))
        self.assertEqual([r["errors"] for r in results], [0, 0], results)
        self.assertTrue(all(r["requests"] > 0 for r in results))
        self.assertEqual(edits["errors"], [])
        self.assertGreater(edits["acked"], 0)
        self.assertLessEqual(late - early, RSS_SLACK_MIB, "RSS grew: %s" % figures["rss_mib"])
        self.assertLessEqual(fds_end, fds0 + 1, "descriptors leaked: %s" % figures["fds"])
        self.assertIsNone(srv.proc.poll())


if __name__ == "__main__":
    unittest.main(argv=sys.argv[:1], verbosity=2)
