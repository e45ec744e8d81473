#!/usr/bin/env python3
"""Crash safety: kill -9 at random moments during keyframe edits, many times.

usage: test_crash.py BUILD_DIR CHARACTERS_DIR [ITERATIONS]

One session, one WebSocket client pipelining keyframe edits (add, move,
delete, now and then a stroke). Each iteration kills the server with SIGKILL
at a random moment: while edits are in flight, or during start-up and
restore. Then: the database passes PRAGMA integrity_check, and after a
restart every acknowledged edit is there (acknowledged adds and moves
present with their times, acknowledged deletes absent, the sequence number
at least the last acknowledged one); edits sent but not acknowledged may or
may not have been committed, and nothing else appears.
"""
import os
import random
import shutil
import signal
import sqlite3
import sys
import tempfile
import threading
import time
import unittest
import faulthandler
faulthandler.dump_traceback_later(int(os.environ.get("CRASH_WATCHDOG", "0")) or 10**6)

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
import test_server as ts  # noqa: E402  (argv: BUILD_DIR CHARACTERS_DIR)
from test_sessions import WS, http  # noqa: E402
from one_character import shared_models  # noqa: E402

ITERATIONS = int(sys.argv[3]) if len(sys.argv) > 3 else 50
SID = "crash-loop"


def spawn_raw(chars, models, data):
    """sketchfaced started without waiting for ready (to kill during start-up)."""
    import subprocess
    return subprocess.Popen([ts.SERVER, "--listen", "127.0.0.1:0", "--characters", chars,
                             "--models", models, "--data", data, "--access-log", "off"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


class CrashLoopTest(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.mkdtemp(prefix="sketchface-crash-")
        # One character (a link to the bundled one) and cached models: a
        # restart is loading one model file and restoring the session.
        self.chars = os.path.join(self.tmp, "characters")
        os.mkdir(self.chars)
        os.symlink(os.path.join(os.path.abspath(ts.CHARACTERS), ts.CHAR),
                   os.path.join(self.chars, ts.CHAR))
        self.models = shared_models(ts.BUILD)
        self.data = os.path.join(self.tmp, "data")
        self.rng = random.Random(int(os.environ.get("CRASH_SEED", "8")))

    def tearDown(self):
        shutil.rmtree(self.tmp, ignore_errors=True)

    def start(self):
        return ts.Server("--characters", self.chars, "--models", self.models, "--data", self.data)

    def integrity(self):
        db = sqlite3.connect(os.path.join(self.data, "sketchface.db"))
        try:
            return db.execute("PRAGMA integrity_check").fetchall()
        finally:
            db.close()

    def state(self, srv):
        status, doc = http(srv, "GET", "/v1/sessions/" + SID)
        self.assertEqual(status, 200, doc)
        return doc["seq"], {k["id"]: k["time"] for k in doc["keyframes"]}

    def test_kill9_loop(self):
        self.srv = None
        try:
            self.loop()
        finally:
            if self.srv and self.srv.proc.poll() is None:
                self.srv.proc.kill()
                self.srv.proc.wait()

    def loop(self):
        srv = self.srv = self.start()
        status, _, doc = ts.request(srv.http_port, "POST", "/v1/sessions",
                                 b'{"character": "%s"}' % ts.CHAR.encode(),
                                 {"Content-Type": "application/json", "X-Sketchface-Session-Id": SID})
        self.assertEqual(status, 201, doc)
        # How long one edit takes here (a sanitizer build is several times
        # slower): kills then fall anywhere across a round's 8 edits.
        ws = WS(srv.http_port, "/v1/sessions/%s/ws" % SID)
        ws.recv_state()
        t0 = time.time()
        ws.send_json({"type": "keyframe_add", "time": 0.0})
        self.assertEqual(ws.recv_json(("ack", "error"))["type"], "ack")
        edit_s = time.time() - t0
        window = max(0.15, 10 * edit_s)
        ws.close()
        known_seq, known = self.state(srv)  # the committed state as last read back
        next_time = 0.0
        acked_total = sent_total = restarts = 0
        started = time.time()
        for it in range(ITERATIONS):
            if it % 10 == 9:  # now and then: kill during start-up / restore
                srv.proc.kill()
                srv.proc.wait()
                raw = spawn_raw(self.chars, self.models, self.data)
                try:
                    time.sleep(self.rng.uniform(0, 0.3))
                finally:
                    raw.kill()
                    raw.wait()
                self.assertEqual(self.integrity(), [("ok",)], "iteration %d (start-up)" % it)
                srv = self.srv = self.start()
                self.assertEqual(self.state(srv), (known_seq, known))
            ws = WS(srv.http_port, "/v1/sessions/%s/ws" % SID)
            self.assertEqual(ws.status, 101)
            ws.recv_state()
            # The edits of this round, pipelined: ref -> what it does.
            edits = {}
            ids = sorted(known)
            for j in range(8):
                ref = "%d-%d" % (it, j)
                kind = self.rng.random()
                if kind < 0.45 or len(ids) < 4:
                    next_time += 0.25
                    edits[ref] = ("add", None, next_time)
                    msg = {"type": "keyframe_add", "time": next_time}
                elif kind < 0.7:
                    k = self.rng.choice(ids)
                    next_time += 0.25
                    edits[ref] = ("move", k, next_time)
                    msg = {"type": "keyframe_move", "id": k, "time": next_time}
                elif kind < 0.95:
                    k = ids.pop(self.rng.randrange(len(ids)))
                    edits[ref] = ("delete", k, None)
                    msg = {"type": "keyframe_delete", "id": k}
                else:
                    edits[ref] = ("stroke", None, None)
                    msg = {"type": "stroke", "view": "front", "strokes": ts.SMILE["strokes"][:1]}
                msg["ref"] = ref
                ws.send_json(msg)
            sent_total += len(edits)
            acks = {}

            def read_acks():
                try:
                    while True:
                        m = ws.recv_json(("ack", "error"))
                        if m["type"] == "ack":
                            acks[m["ref"]] = m
                except (EOFError, OSError, ValueError):
                    pass

            reader = threading.Thread(target=read_acks)
            reader.start()
            time.sleep(self.rng.uniform(0, window))
            srv.proc.send_signal(signal.SIGKILL)
            srv.proc.wait()
            reader.join(10)
            ws.close()
            self.assertEqual(self.integrity(), [("ok",)], "iteration %d" % it)
            srv = self.srv = self.start()
            restarts += 1
            seq, got = self.state(srv)
            acked_total += len(acks)
            # What the acknowledged edits imply.
            want, gone = dict(known), set()
            unacked_add_times = set()
            max_ack_seq = known_seq
            for ref, (op, k, t) in edits.items():
                a = acks.get(ref)
                if a:
                    max_ack_seq = max(max_ack_seq, a["seq"])
                if op == "add":
                    if a:
                        want[a["keyframe"]] = t
                    else:
                        unacked_add_times.add(t)
                elif op == "move" and a:
                    want[k] = t
                elif op == "delete" and a:
                    want.pop(k, None)
                    gone.add(k)
            self.assertGreaterEqual(seq, max_ack_seq, "iteration %d" % it)
            self.assertLessEqual(seq, known_seq + len(edits))
            for k, t in want.items():
                deleted_unacked = any(op == "delete" and kk == k for op, kk, _ in edits.values())
                moved = {tt for op, kk, tt in edits.values() if op == "move" and kk == k}
                if k in got:
                    self.assertIn(got[k], {t} | moved, "keyframe %d, iteration %d" % (k, it))
                else:
                    self.assertTrue(deleted_unacked, "acknowledged keyframe %d lost, iteration %d" % (k, it))
            self.assertFalse(gone & set(got), "deleted keyframes came back, iteration %d" % it)
            for k, t in got.items():
                if k not in want:
                    self.assertIn(t, unacked_add_times, "keyframe %d from nowhere" % k)
            known_seq, known = seq, got
        srv.stop()
        elapsed = time.time() - started
        print("one edit took %.0f ms: kills 0-%.0f ms into each round" % (edit_s * 1000, window * 1000))
        print("crash loop: %d kill -9 (%d during start-up), %d edits sent, %d acknowledged, "
              "all acknowledged edits kept; %.1f s (%.0f ms per iteration)"
              % (ITERATIONS + ITERATIONS // 10, ITERATIONS // 10, sent_total, acked_total, elapsed,
                 1000 * elapsed / ITERATIONS))
        self.assertGreater(acked_total, 0)
        self.assertLess(acked_total, sent_total)  # some kills really hit edits in flight


if __name__ == "__main__":
    unittest.main(argv=sys.argv[:1], verbosity=2)
