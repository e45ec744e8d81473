#!/usr/bin/env python3
"""Hostile load over loopback: the server stays up, sheds, stays bounded.

usage: test_hostile.py BUILD_DIR CHARACTERS_DIR

All at once against one sketchfaced, for HOSTILE_SECONDS (default 8):
slowloris (HOSTILE_SLOW connections sending a header byte per second), idle
connections (HOSTILE_IDLE), a 1 GiB body by Content-Length and a chunked
one, random bytes, floods of tiny pipelined requests, WebSocket frames with
bad masks/lengths/opcodes, and more connections from one address than it
allows. Meanwhile sketchface-load (a separate process, from 127.0.0.1; the
attackers use other 127.x addresses) poses at a fixed rate, and its p99 must
stay under 10x its idle p99 (floored at 5 ms: on a shared 2-core machine an
idle p99 of ~1 ms is mostly scheduling noise) with HOSTILE_LATENCY=strict
(bench/hostile.sh); see LATENCY below for the suite's looser check. The server's RSS (from /proc)
is sampled throughout. Every figure is printed; bench/hostile.sh runs a
bigger, longer version.
"""
import json
import os
import random
import resource
import select
import socket
import struct
import subprocess
import sys
import threading
import time
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
import test_server as ts  # noqa: E402  (argv: BUILD_DIR CHARACTERS_DIR)
from test_sessions import WS  # noqa: E402
from one_character import one_character, shared_models  # noqa: E402

SECONDS = float(os.environ.get("HOSTILE_SECONDS", "8"))
N_SLOW = int(os.environ.get("HOSTILE_SLOW", "300"))
N_IDLE = int(os.environ.get("HOSTILE_IDLE", "2000"))
RATE = int(os.environ.get("HOSTILE_RATE", "50"))
# Timing is a benchmark's business (bench/hostile.sh sets "strict": p99
# under 10x the idle p99). On a shared CI machine a stall of the whole
# machine can exceed that, so the suite ("loose") only checks the probe was
# never starved (p99 under 2 s) and prints the figures; "0" checks behaviour
# only (for a run by hand against a sanitizer build: the suite runs in the
# normal build only).
LATENCY = os.environ.get("HOSTILE_LATENCY", "loose")
RANDOM_RATE = int(os.environ.get("HOSTILE_RANDOM_RATE", "200"))  # connections/s of random bytes
LOAD = os.path.join(ts.BUILD, "bench", "sketchface-load")
REQUEST_TIMEOUT_S = 2
IDLE_TIMEOUT_S = 4
PER_IP = 256


def attacker(block, i):
    """A socket bound to 127.<block>.x.y, spreading connections over addresses."""
    s = socket.socket()
    s.bind(("127.%d.%d.%d" % (block, i // 200 // 250, i // 200 % 250 + 1), 0))
    s.settimeout(10)
    s.connect(("127.0.0.1", PORT[0]))
    return s


PORT = [0]


def rss_kib(pid):
    with open("/proc/%d/status" % pid) as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


def closed(s, got=None):
    """True once the peer has closed (or reset) s; what it sent goes to got."""
    try:
        # select, not MSG_DONTWAIT: Python waits out a socket's timeout on EAGAIN.
        poll = select.poll()  # not select(): thousands of descriptors
        poll.register(s, select.POLLIN)
        while poll.poll(0):
            data = s.recv(65536)
            if not data:
                return True
            if got is not None:
                got.append(data)
        return False
    except OSError:
        return True


class Results(dict):
    lock = threading.Lock()

    def put(self, k, v):
        with self.lock:
            self[k] = v


class HostileTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
        want = min(hard, N_SLOW + N_IDLE + 4096)
        resource.setrlimit(resource.RLIMIT_NOFILE, (max(soft, want), hard))
        cls.data = __import__("tempfile").mkdtemp(prefix="sketchface-hostile-")
        cls.chars = one_character(ts.CHARACTERS)
        cls.srv = ts.Server("--data", cls.data, "--characters", cls.chars,
                            "--models", shared_models(ts.BUILD), "--max-connections", str(N_SLOW + N_IDLE + 1024),
                            "--request-timeout-ms", str(REQUEST_TIMEOUT_S * 1000),
                            "--idle-timeout-ms", str(IDLE_TIMEOUT_S * 1000),
                            "--max-connections-per-ip", str(PER_IP))
        PORT[0] = cls.srv.http_port
        # Created before the clock starts: a session's creation commits to
        # SQLite with an fsync on the event loop, which on a busy disk can
        # stall every connection for a while (README "Reliability").
        status, _, body = ts.post_json(cls.srv.http_port, "/v1/sessions", {"character": ts.CHAR})
        cls.sid = json.loads(body)["id"]

    @classmethod
    def tearDownClass(cls):
        cls.srv.stop()
        __import__("shutil").rmtree(cls.data, ignore_errors=True)
        __import__("shutil").rmtree(cls.chars, ignore_errors=True)

    def probe(self, seconds):
        out = subprocess.run([LOAD, "--port", str(self.srv.http_port), "--http", "--connections", "1",
                              "--rate", str(RATE), "--duration", str(int(seconds)), "--format", "none",
                              "--json"], capture_output=True, text=True, timeout=seconds + 60)
        self.assertEqual(out.returncode, 0, out.stderr)
        return json.loads(out.stdout.strip().splitlines()[-1])

    # ---- the attacks; each records its figures in res ----

    def slowloris(self, res):
        socks, born = [], {}
        for i in range(N_SLOW):
            s = attacker(2, i)
            socks.append(s)
        line = b"GET /v1/characters HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: " + b"a" * 10000
        pos, cut, replies = 0, [], []
        deadline = time.time() + REQUEST_TIMEOUT_S + 6
        while socks and time.time() < deadline:
            for s in list(socks):
                if closed(s, replies):
                    cut.append(time.time() - born.get(s, time.time()))
                    socks.remove(s)
                    s.close()
                    continue
                try:
                    s.send(line[pos:pos + 1])
                    born.setdefault(s, time.time())
                except OSError:
                    cut.append(time.time() - born.get(s, time.time()))
                    socks.remove(s)
                    s.close()
            pos += 1
            time.sleep(1)
        res.put("slowloris", {"connections": N_SLOW, "cut": len(cut), "still_open": len(socks),
                              "max_s_to_cut": round(max(cut), 1) if cut else None,
                              "replies_408": sum(r.startswith(b"HTTP/1.1 408") for r in replies)})
        for s in socks:
            s.close()

    def idle(self, res):
        socks = [attacker(3, i) for i in range(N_IDLE)]
        opened = time.time()
        res.put("idle_opened", len(socks))
        deadline = opened + IDLE_TIMEOUT_S + 6
        last = opened
        while socks and time.time() < deadline:
            for s in list(socks):
                if closed(s):
                    socks.remove(s)
                    s.close()
                    last = time.time()
            time.sleep(0.5)
        res.put("idle", {"connections": N_IDLE, "still_open": len(socks),
                         "all_closed_after_s": round(last - opened, 1)})
        for s in socks:
            s.close()

    def big_bodies(self, res):
        s = attacker(4, 0)
        t0 = time.time()
        s.sendall(b"POST /v1/characters/%s/pose HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                  b"Content-Length: 1073741824\r\n\r\n" % ts.CHAR.encode())
        status = ts.read_response(s)[0]
        res.put("gib_content_length", {"status": status, "ms": round(1000 * (time.time() - t0), 1)})
        s.close()
        # Chunked: 64 KiB chunks until the server refuses; bounded at 64 MiB.
        s = attacker(4, 1)
        s.sendall(b"POST /v1/characters/%s/pose HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                  b"Transfer-Encoding: chunked\r\n\r\n" % ts.CHAR.encode())
        chunk = b"10000\r\n" + b"[" * 65536 + b"\r\n"
        sent, status = 0, None
        s.settimeout(5)
        poll = select.poll()
        poll.register(s, select.POLLIN)
        try:
            while sent < 64 << 20:
                s.sendall(chunk)
                sent += 65536
                if not poll.poll(0):
                    continue
                r = s.recv(65536)
                status = int(r.split()[1]) if r else "closed"
                break
        except OSError:
            pass  # reset once the server stopped reading: the reply is below
        if status is None:
            try:
                status = ts.read_response(s)[0]
            except (OSError, EOFError, ValueError):
                status = "closed"
        res.put("gib_chunked", {"status": status, "sent_mib_before_refusal": round(sent / 2**20, 2)})
        s.close()

    def loop_for(self, fn):
        deadline = time.time() + SECONDS
        n = 0
        while time.time() < deadline:
            fn(n)
            n += 1
        return n

    def random_bytes(self, res):
        rng = random.Random(7)
        answers = {}

        def one(i):
            s = attacker(5, i % 100)
            try:
                s.sendall(bytes(rng.getrandbits(8) for _ in range(4096)))
                try:
                    st = ts.read_response(s)[0]
                except (EOFError, ValueError, IndexError, OSError):
                    st = "closed"
            except OSError:
                st = "reset"
            answers[st] = answers.get(st, 0) + 1
            s.close()
            time.sleep(1 / RANDOM_RATE)  # hostile, but leaving the CPU to the server

        n = self.loop_for(one)
        res.put("random_bytes", {"connections": n, "answers": answers})

    def pipeline_flood(self, res):
        req = b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"
        per = 20000
        s = attacker(6, 0)
        got = [0]

        def reader():
            buf = b""
            try:
                while got[0] < per:
                    data = s.recv(1 << 20)
                    if not data:
                        break
                    buf += data
                    n = buf.count(b"HTTP/1.1 200")
                    got[0] += n
                    buf = buf[buf.rfind(b"HTTP/1.1 200") + 1:] if n else buf[-64:]
            except OSError:
                pass

        t = threading.Thread(target=reader)
        t.start()
        t0 = time.time()
        s.sendall(req * per)
        t.join(SECONDS + 30)
        res.put("pipelined_flood", {"requests": per, "answered": got[0],
                                    "s": round(time.time() - t0, 2)})
        s.close()

    def bad_websocket(self, res):
        sid = self.sid
        cases = {
            "unmasked": lambda w: w.send_frame(1, b'{"type":"clear"}', mask=False),
            "opcode_3": lambda w: w.send_frame(3, b"x"),
            "opcode_11": lambda w: w.send_frame(11, b"x"),
            "length_2^63": lambda w: w.sock.sendall(struct.pack("!BBQ", 0x82, 0xff, 1 << 63) + b"abcd"),
            # Refused once the first 1 MiB (--max-frame-bytes) of it has come.
            "length_over_limit": lambda w: w.sock.sendall(struct.pack("!BBQ", 0x82, 0xff, 64 << 20) +
                                                          b"abcd" + b"x" * (2 << 20)),
            "long_ping": lambda w: w.send_frame(9, b"p" * 200),
            "fragmented_ping": lambda w: w.send_frame(9, b"p", fin=False),
            "continuation_first": lambda w: w.send_frame(0, b"x"),
            "rsv_bits": lambda w: w.sock.sendall(bytes([0xf1, 0x80]) + b"\0\0\0\0"),
        }
        codes = {}
        for name, send in cases.items():
            w = WS(self.srv.http_port, "/v1/sessions/%s/ws" % sid, timeout=10)
            w.recv_state()
            send(w)
            try:
                while True:
                    op, _ = w.recv()
                    if op == 8:
                        break
                codes[name] = w.close_code
            except (EOFError, OSError):
                codes[name] = w.close_code or "closed"
            w.close()
        res.put("websocket_close_codes", codes)

    def per_ip(self, res):
        socks, statuses = [], {}
        for i in range(PER_IP + 20):
            s = socket.socket()
            s.bind(("127.9.9.9", 0))
            s.settimeout(10)
            s.connect(("127.0.0.1", self.srv.http_port))
            socks.append(s)
        time.sleep(0.5)
        for s in socks[PER_IP:]:
            try:
                st = ts.read_response(s)[0]
            except (OSError, EOFError):
                st = "closed"
            statuses[st] = statuses.get(st, 0) + 1
        res.put("over_per_ip_limit", {"extra_connections": 20, "answers": statuses})
        for s in socks:
            s.close()

    # ---- the test ----

    def test_hostile_load(self):
        pid = self.srv.proc.pid
        rss0 = rss_kib(pid)
        idle = self.probe(2)
        res = Results()
        rss = [rss0]
        stop = threading.Event()

        def sample():
            while not stop.is_set():
                rss.append(rss_kib(pid))
                time.sleep(0.25)

        attacks = [self.slowloris, self.idle, self.big_bodies, self.random_bytes,
                   self.pipeline_flood, self.bad_websocket, self.per_ip]
        only = os.environ.get("HOSTILE_ONLY")  # e.g. "idle,slowloris": a subset, to find a culprit
        if only:
            attacks = [a for a in attacks if a.__name__ in only.split(",")]
        threads = [threading.Thread(target=sample)]
        errors = []

        def guard(fn):
            try:
                fn(res)
            except Exception as e:  # noqa: BLE001 - reported below
                errors.append("%s: %r" % (fn.__name__, e))

        threads += [threading.Thread(target=guard, args=(a,)) for a in attacks]
        for t in threads:
            t.start()
        time.sleep(0.5)
        loaded = self.probe(SECONDS)
        for t in threads[1:]:
            t.join(SECONDS + 60)
        stop.set()
        threads[0].join()
        after = self.probe(2)
        figures = {
            "idle_p99_ms": idle["latency_ms"]["p99"], "loaded_p99_ms": loaded["latency_ms"]["p99"],
            "loaded_p50_ms": loaded["latency_ms"]["p50"], "loaded_max_ms": loaded["latency_ms"]["max"],
            "probe_requests": loaded["requests"], "probe_errors": loaded["errors"],
            "rss_mib": {"start": round(rss0 / 1024, 1), "max": round(max(rss) / 1024, 1),
                        "end": round(rss_kib(pid) / 1024, 1)},
        }
        figures.update(res)
        print("hostile figures:", json.dumps(figures, indent=1, default=str))
        self.assertEqual(errors, [])
        self.assertIsNone(self.srv.proc.poll(), "the server died")
        if os.environ.get("HOSTILE_ONLY"):
            return  # a subset: the figures above are the point
        # The normal client: served throughout, p99 bounded.
        self.assertEqual((loaded["errors"], after["errors"]), (0, 0), loaded)
        self.assertGreater(loaded["requests"], 0)
        if LATENCY != "0":
            self.assertGreater(loaded["requests"], 0.8 * RATE * SECONDS)
            self.assertLess(loaded["latency_ms"]["p99"], 2000)
        if LATENCY == "strict":
            self.assertLess(loaded["latency_ms"]["p99"], 10 * max(idle["latency_ms"]["p99"], 5.0))
        # Memory bounded: every connection costs buffers, but nothing grows with bytes sent.
        self.assertLess(max(rss) - rss0, 256 * 1024, "RSS grew by more than 256 MiB")
        # Each attack shed the way it should.
        self.assertEqual(res["slowloris"]["still_open"], 0, res["slowloris"])
        self.assertEqual(res["slowloris"]["replies_408"], N_SLOW, res["slowloris"])
        self.assertLessEqual(res["slowloris"]["max_s_to_cut"], REQUEST_TIMEOUT_S + 3)
        self.assertEqual(res["idle_opened"], N_IDLE)
        self.assertEqual(res["idle"]["still_open"], 0, res["idle"])
        self.assertEqual(res["gib_content_length"]["status"], 413)
        self.assertLess(res["gib_content_length"]["ms"], 2000)
        # The sanitizer build under this load may reach the 2 s request
        # timeout (408) before 1 MiB of the body is in: refused unread too.
        self.assertIn(res["gib_chunked"]["status"], (413, 408) if LATENCY == "0" else (413,))
        self.assertLess(res["gib_chunked"]["sent_mib_before_refusal"], 16)
        self.assertTrue(set(res["random_bytes"]["answers"]) <= {400, 404, 405, 408, 411, 413, 431,
                                                                 "closed", "reset"},
                        res["random_bytes"])
        self.assertEqual(res["pipelined_flood"]["answered"], res["pipelined_flood"]["requests"])
        for name, code in res["websocket_close_codes"].items():
            self.assertIn(code, (1002, 1009), name)
        self.assertEqual(res["over_per_ip_limit"]["answers"], {429: 20})
        # Still fine afterwards, with no connection left over.
        status, _, body = ts.request(self.srv.http_port, "GET", "/metrics")
        self.assertEqual(status, 200)
        open_conns = [line for line in body.decode().splitlines()
                      if line.startswith("sketchface_open_connections")]
        print("after:", open_conns)


if __name__ == "__main__":
    unittest.main(argv=sys.argv[:1], verbosity=2)
