#!/usr/bin/env python3
"""sketchfaced --loops 2: two event loops sharing the ports (SO_REUSEPORT).

usage: test_loops.py BUILD_DIR CHARACTERS_DIR

A real server on ephemeral loopback ports: both loops answer and new
connections spread over them, each poses (HTTP and the binary port),
/healthz and /metrics, sessions refused with a clear 503, --threads with
--loops refused, and SIGTERM drains and stops every loop. Standard library
only; the helpers are test_server.py's.
"""
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import unittest

sys.argv, ARGS = sys.argv[:1], sys.argv[1:]
sys.argv += ARGS  # test_server.py reads BUILD and CHARACTERS from argv
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import test_server as ts  # noqa: E402

del sys.argv[1:]


def healthz_loop(port, sock=None):
    status, _, body = ts.request(port, "GET", "/healthz", sock=sock)
    assert status == 200, (status, body)
    return json.loads(body)["loop"]


def pose_draco(port, sock):
    body = json.dumps(ts.SMILE).encode()
    status, headers, data = ts.request(port, "POST", "/v1/characters/%s/pose" % ts.CHAR, body,
                                       {"Content-Type": "application/json",
                                        "Accept": "application/x-draco"}, sock=sock)
    return status, headers, data


class LoopsServer(unittest.TestCase):
    """A sketchfaced with ARGS for the class's tests (run in name order)."""
    ARGS = ()

    @classmethod
    def setUpClass(cls):
        cls.data = tempfile.mkdtemp(prefix="sketchface-loops-")
        cls.srv = ts.Server(*cls.ARGS, "--data", cls.data)

    @classmethod
    def tearDownClass(cls):
        if cls.srv.proc.poll() is None:
            cls.srv.proc.kill()
            cls.srv.proc.wait()


class LoopsTest(LoopsServer):
    ARGS = ("--loops", "2")

    def test_a_start_up_names_the_loops(self):
        self.assertTrue(any("2 event loops" in line for line in self.srv.log), self.srv.log)

    def test_b_connections_spread_and_every_loop_poses(self):
        port = self.srv.http_port
        seen = {}
        socks = []
        # The kernel hashes each new connection onto a loop: 64 fresh ones
        # land on one loop only with probability 2^-63.
        for _ in range(64):
            s = ts.connect(port)
            socks.append(s)
            seen.setdefault(healthz_loop(port, s), s)
        self.assertEqual(sorted(seen), [0, 1])
        for loop, s in sorted(seen.items()):
            status, headers, data = pose_draco(port, s)
            self.assertEqual(status, 200, data[:200])
            self.assertEqual(headers["content-type"], "application/x-draco")
            self.assertGreater(len(data), 10000)
            self.assertEqual(healthz_loop(port, s), loop)  # same connection, same loop
        for s in socks:
            s.close()

    def test_c_binary_port_poses_on_every_connection(self):
        answered = 0
        for i in range(16):  # fresh connections: both loops get some
            s = ts.connect(self.srv.binary_port)
            s.sendall(ts.frame(2, i + 1, ts.pose_payload(ts.CHAR, strokes=ts.SMILE["strokes"],
                                                         mesh_format=0)))
            ftype, req_id, payload, _ = ts.read_frame(s)
            self.assertEqual((ftype, req_id), (130, i + 1), payload[:100])  # the pose reply
            s.close()
            answered += 1
        self.assertEqual(answered, 16)

    def test_d_metrics_per_loop(self):
        status, _, body = ts.request(self.srv.http_port, "GET", "/metrics")
        self.assertEqual(status, 200)
        self.assertIn(b"sketchface_requests_total", body)

    def test_e_sessions_refused_clearly(self):
        status, _, body = ts.post_json(self.srv.http_port, "/v1/sessions",
                                       {"character": ts.CHAR})
        self.assertEqual(status, 503)
        doc = json.loads(body)
        self.assertIn("--loops", doc["error"])
        self.assertIn("without --loops", doc["detail"])

    def test_f_threads_with_loops_refused(self):
        p = subprocess.run([ts.SERVER, "--loops", "2", "--threads", "2", "--listen", "127.0.0.1:0"],
                           stderr=subprocess.PIPE, text=True, timeout=30)
        self.assertEqual(p.returncode, 2)
        self.assertIn("--threads 0", p.stderr)

    def test_z_sigterm_stops_every_loop(self):
        port = self.srv.http_port
        idle = {}
        for _ in range(64):  # an idle keep-alive connection on each loop
            s = ts.connect(port)
            loop = healthz_loop(port, s)
            if loop in idle:
                s.close()
            else:
                idle[loop] = s
            if len(idle) == 2:
                break
        self.assertEqual(sorted(idle), [0, 1])
        t0 = time.time()
        self.srv.proc.send_signal(signal.SIGTERM)
        self.assertEqual(self.srv.proc.wait(timeout=30), 0)
        self.assertLess(time.time() - t0, 10)
        for s in idle.values():  # both drained: closed by the server
            s.settimeout(5)
            self.assertEqual(s.recv(1), b"")
            s.close()
        time.sleep(0.2)
        self.assertTrue(any("stopped" in line for line in self.srv.log), self.srv.log)



class HandoffTest(LoopsServer):
    """--loops-handoff: loop 0 accepts and deals connections round-robin."""
    ARGS = ("--loops", "2", "--loops-handoff")

    def test_a_connections_alternate_and_both_pose(self):
        port = self.srv.http_port
        socks = [ts.connect(port) for _ in range(8)]
        loops = [healthz_loop(port, s) for s in socks]
        self.assertEqual(sorted(loops), [0, 0, 0, 0, 1, 1, 1, 1], loops)  # dealt in turn
        for s, loop in zip(socks[:2], loops[:2]):
            status, _, data = pose_draco(port, s)
            self.assertEqual(status, 200, data[:200])
            self.assertEqual(healthz_loop(port, s), loop)
        for s in socks:
            s.close()
        s = ts.connect(self.srv.binary_port)  # the binary port is dealt out too
        s.sendall(ts.frame(2, 7, ts.pose_payload(ts.CHAR, strokes=ts.SMILE["strokes"],
                                                 mesh_format=0)))
        self.assertEqual(ts.read_frame(s)[:2], (130, 7))
        s.close()

    def test_z_sigterm_stops_every_loop(self):
        port = self.srv.http_port
        idle = [ts.connect(port) for _ in range(2)]  # one on each loop
        self.assertEqual(sorted(healthz_loop(port, s) for s in idle), [0, 1])
        self.srv.proc.send_signal(signal.SIGTERM)
        self.assertEqual(self.srv.proc.wait(timeout=30), 0)
        for s in idle:
            s.settimeout(5)
            self.assertEqual(s.recv(1), b"")
            s.close()


del LoopsServer  # a base, not tests of its own

if __name__ == "__main__":
    unittest.main(verbosity=2)
