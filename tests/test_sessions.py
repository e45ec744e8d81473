#!/usr/bin/env python3
"""Shared sessions over WebSocket against the real sketchfaced.

usage: test_sessions.py BUILD_DIR CHARACTERS_DIR

Several real WebSocket clients (RFC 6455, written here on the standard
library) on one session: identical ordering, late join, undo/redo,
keyframes, slow consumers, bad frames, persistence across kill -9.
"""
import base64
import hashlib
import json
import re
import os
import signal
import socket
import sqlite3
import struct
import subprocess
import sys
import tempfile
import threading
import time
import unittest

sys.path.insert(0, os.path.dirname(__file__))
import test_server as ts  # noqa: E402  (the Server helper and HTTP client)
from morph_basis import Basis, decode_runs  # noqa: E402

CHAR = ts.CHAR
SMILE = ts.SMILE


class WS:
    """A minimal WebSocket client: masked frames out, whole messages in."""

    def __init__(self, port, path, timeout=20, rcvbuf=None, sock=None):
        if sock:  # already connected (tests/deploy: TLS, through a proxy)
            self.sock = sock
        elif rcvbuf:  # before connect, so the TCP window really is small
            self.sock = socket.socket()
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
            self.sock.settimeout(timeout)
            self.sock.connect(("127.0.0.1", port))
        else:
            self.sock = ts.connect(port, timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall(("GET %s HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\n"
                           "Connection: Upgrade\r\nSec-WebSocket-Key: %s\r\n"
                           "Sec-WebSocket-Version: 13\r\n\r\n" % (path, key)).encode())
        buf = b""
        while b"\r\n\r\n" not in buf:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise EOFError("closed during the handshake")
            buf += chunk
        head, self.buf = buf.split(b"\r\n\r\n", 1)
        self.head = head.decode("latin-1")
        self.status = int(head.split()[1])
        accept = base64.b64encode(hashlib.sha1(
            (key + "258EAFA5-E914-47DA-95CA-C5AB0DC85B11").encode()).digest()).decode()
        if self.status == 101:
            assert ("Sec-WebSocket-Accept: " + accept).encode() in head, head
        self.close_code = None

    def send_frame(self, opcode, payload, fin=True, mask=True):
        b0 = (0x80 if fin else 0) | opcode
        n = len(payload)
        if n < 126:
            head = struct.pack("!BB", b0, (0x80 if mask else 0) | n)
        elif n < 65536:
            head = struct.pack("!BBH", b0, (0x80 if mask else 0) | 126, n)
        else:
            head = struct.pack("!BBQ", b0, (0x80 if mask else 0) | 127, n)
        if mask:
            key = os.urandom(4)
            payload = bytes(b ^ key[i % 4] for i, b in enumerate(payload))
            head += key
        self.sock.sendall(head + payload)

    def send_json(self, doc):
        self.send_frame(1, json.dumps(doc).encode())

    def _read(self, n):
        while len(self.buf) < n:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise EOFError("connection closed")
            self.buf += chunk
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def read_frame(self):
        """(opcode, payload) of the next frame, whatever it is."""
        b0, b1 = self._read(2)
        n = b1 & 0x7f
        if n == 126:
            n, = struct.unpack("!H", self._read(2))
        elif n == 127:
            n, = struct.unpack("!Q", self._read(8))
        return b0 & 0x0f, self._read(n)

    def recv(self):
        """(opcode, payload) of the next data message; answers pings."""
        while True:
            opcode, payload = self.read_frame()
            if opcode == 9:
                self.send_frame(10, payload)
                continue
            if opcode == 8:
                self.close_code = struct.unpack("!H", payload[:2])[0] if len(payload) >= 2 else 1005
                return 8, payload
            return opcode, payload

    def recv_json(self, want=None):
        """The next text message (of type want, skipping others)."""
        while True:
            op, payload = self.recv()
            if op == 8:
                raise EOFError("closed with %s" % self.close_code)
            if op == 1:
                doc = json.loads(payload)
                if want is None or doc["type"] in want:
                    return doc

    def recv_state(self):
        """A state (or welcome) message and the binary pose frame after it."""
        doc = self.recv_json(("state", "welcome"))
        op, frame = self.recv()
        assert op == 2, op
        ftype, rid, payload, _ = ts.read_frame(None, frame)
        assert ftype == 0x82 and rid == doc["seq"] & 0xffffffff, (ftype, rid, doc["seq"])
        return doc, ts.parse_pose_reply(payload)

    def close(self):
        self.sock.close()


def http(srv, method, path, doc=None):
    body = json.dumps(doc).encode() if doc is not None else None
    status, h, data = ts.request(srv.http_port, method, path, body,
                                 {"Content-Type": "application/json"} if body else None)
    return status, (json.loads(data) if data and h.get("content-type") == "application/json" else data)


def fps_of(state):
    return [f["xyz"] for f in state["pose"]["feature_points"]]


def stored_fps(blob):
    """The resulting FPs of a state as the store keeps it
    (sf_session_state_encode in server/session_state.c, little-endian)."""
    off = 0

    def u32():
        nonlocal off
        off += 4
        return struct.unpack_from("<I", blob, off - 4)[0]

    u32()  # version
    n3 = u32()
    off += 6 * 8  # the view
    n_points = sum(u32() for _ in range(u32()))
    off += 2 * n_points * 8 + n3 // 3 + n3 * 8  # points, fixed mask, fixed FPs
    v = struct.unpack_from("<%dd" % n3, blob, off)
    return [list(v[i:i + 3]) for i in range(0, n3, 3)]


class SessionTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.data = tempfile.mkdtemp(prefix="sketchface-data-")
        cls.srv = ts.Server("--data", cls.data)

    @classmethod
    def tearDownClass(cls):
        cls.srv.stop()

    def new_session(self):
        status, doc = http(self.srv, "POST", "/v1/sessions", {"character": CHAR})
        self.assertEqual(status, 201)
        return doc["id"]

    def join(self, sid, name="t", rcvbuf=None):
        ws = WS(self.srv.http_port, "/v1/sessions/%s/ws?name=%s" % (sid, name), rcvbuf=rcvbuf)
        self.assertEqual(ws.status, 101)
        return ws

    def test_http_session_lifecycle(self):
        self.assertEqual(http(self.srv, "POST", "/v1/sessions", {"character": "nobody"})[0], 404)
        self.assertEqual(http(self.srv, "POST", "/v1/sessions", {"who": 1})[0], 400)
        sid = self.new_session()
        status, doc = http(self.srv, "GET", "/v1/sessions/" + sid)
        self.assertEqual((status, doc["seq"], doc["keyframes"], doc["participants"]), (200, 0, [], []))
        self.assertEqual(len(doc["pose"]["feature_points"]), 46)
        self.assertIn(sid, [s["id"] for s in http(self.srv, "GET", "/v1/sessions")[1]["sessions"]])
        self.assertEqual(http(self.srv, "DELETE", "/v1/sessions/" + sid)[0], 204)
        self.assertEqual(http(self.srv, "GET", "/v1/sessions/" + sid)[0], 404)
        self.assertEqual(http(self.srv, "DELETE", "/v1/sessions")[0], 405)
        # Not an upgrade: 400; the wrong version: 426.
        self.assertEqual(ts.request(self.srv.http_port, "GET", "/v1/sessions/%s/ws" % self.new_session())[0], 400)

    def test_two_clients_same_order(self):
        sid = self.new_session()
        a, b = self.join(sid, "alice"), self.join(sid, "bob")
        wa, _ = a.recv_state()
        wb, _ = b.recv_state()
        self.assertEqual((wa["type"], wa["you"]["name"], wb["you"]["name"]), ("welcome", "alice", "bob"))
        self.assertEqual([p["name"] for p in a.recv_json(("participants",))["participants"]],
                         ["bob", "alice"])
        # Both send edits at once; both see the same sequence of states.
        a.send_json({"type": "stroke", "ref": "a1", "view": "front", "strokes": SMILE["strokes"][:1]})
        b.send_json({"type": "keyframe_add", "ref": "b1", "time": 0.0})
        a.send_json({"type": "stroke", "ref": "a2", "view": "front", "strokes": SMILE["strokes"][1:2]})
        b.send_json({"type": "undo", "ref": "b2"})
        seen = {}
        for name, ws in (("a", a), ("b", b)):
            states = []
            while len(states) < 4:
                doc = ws.recv_json(("state", "ack", "error"))
                if doc["type"] == "state":
                    ws.recv()  # its pose frame
                    states.append((doc["seq"], doc["edit"], json.dumps(fps_of(doc)),
                                   len(doc["keyframes"])))
                else:
                    self.assertEqual(doc["type"], "ack", doc)
            seen[name] = states
        self.assertEqual(seen["a"], seen["b"])
        self.assertEqual([s[0] for s in seen["a"]], [1, 2, 3, 4])
        a.close()
        b.close()

    def test_late_join_gets_state_and_undo_redo(self):
        sid = self.new_session()
        a = self.join(sid)
        neutral, _ = a.recv_state()
        a.send_json({"type": "stroke", "view": "front", "strokes": SMILE["strokes"]})
        self.assertEqual(a.recv_json(("ack",))["seq"], 1)
        smiled, frame = a.recv_state()
        self.assertNotEqual(fps_of(smiled), fps_of(neutral))
        self.assertTrue(smiled["can_undo"])
        self.assertGreater(len(frame["mesh"]), 1000)
        late = self.join(sid)
        welcome, _ = late.recv_state()
        self.assertEqual((welcome["seq"], fps_of(welcome)), (1, fps_of(smiled)))
        # The input strokes and view come with the state (float32-exact to 1e-6 cm).
        self.assertEqual(welcome["input"]["view"], {"right": [1, 0, 0], "up": [0, 1, 0]})
        self.assertEqual(len(welcome["input"]["strokes"]), len(SMILE["strokes"]))
        for got, sent in zip(welcome["input"]["strokes"], SMILE["strokes"]):
            self.assertEqual(len(got), len(sent))
            self.assertLess(max(abs(g - w) for p, q in zip(got, sent) for g, w in zip(p, q)), 1e-6)
        self.assertEqual(neutral["input"]["strokes"], [])
        a.send_json({"type": "undo"})
        undone, _ = a.recv_state()
        self.assertEqual(fps_of(undone), fps_of(neutral))
        self.assertTrue(undone["can_redo"])
        a.send_json({"type": "redo"})
        redone, _ = a.recv_state()
        self.assertEqual(fps_of(redone), fps_of(smiled))
        a.send_json({"type": "redo"})
        self.assertEqual(a.recv_json(("error",))["detail"], "nothing to redo")
        # The late joiner saw the same two states.
        self.assertEqual(fps_of(late.recv_state()[0]), fps_of(neutral))
        self.assertEqual(fps_of(late.recv_state()[0]), fps_of(smiled))
        # Clear, and a bad edit refused without a new sequence number.
        a.send_json({"type": "clear"})
        self.assertEqual(fps_of(a.recv_state()[0]), fps_of(neutral))
        a.send_json({"type": "stroke", "strokes": [[[0, 0]]]})
        err = a.recv_json(("error",))
        self.assertEqual(err["status"], 400)
        a.send_json({"type": "fly"})
        self.assertEqual(a.recv_json(("error",))["status"], 400)
        self.assertEqual(http(self.srv, "GET", "/v1/sessions/" + sid)[1]["seq"], 4)
        a.close()
        late.close()

    def test_stream_participants(self):
        """?mesh=stream: the welcome frame carries the full Draco mesh (the
        stream base), later frames positions only (mesh_format 3), the same
        bytes for every stream participant; others keep full meshes."""
        sid = self.new_session()
        self.assertEqual(ts.request(self.srv.http_port, "GET",
                                    "/v1/sessions/%s/ws?mesh=points" % sid)[0], 400)
        s1 = WS(self.srv.http_port, "/v1/sessions/%s/ws?name=s1&mesh=stream" % sid)
        s2 = WS(self.srv.http_port, "/v1/sessions/%s/ws?mesh=stream" % sid)
        full = self.join(sid, "full")
        self.assertEqual([ws.recv_state()[1]["mesh_format"] for ws in (s1, s2, full)], [1, 1, 1])
        s1.send_json({"type": "stroke", "ref": "x", "view": "front", "strokes": SMILE["strokes"]})
        got = {}
        for name, ws in (("s1", s1), ("s2", s2), ("full", full)):
            _, rep = ws.recv_state()
            got[name] = rep
        self.assertEqual([got[n]["mesh_format"] for n in ("s1", "s2", "full")], [3, 3, 1])
        self.assertEqual(got["s1"]["mesh"], got["s2"]["mesh"])
        with tempfile.TemporaryDirectory() as d:
            pts, mesh = os.path.join(d, "p.drc"), os.path.join(d, "m.drc")
            for path, data in ((pts, got["s1"]["mesh"]), (mesh, got["full"]["mesh"])):
                with open(path, "wb") as f:
                    f.write(data)
            out = subprocess.run([ts.DRACO_CHECK, "--points", pts, mesh], capture_output=True,
                                 text=True, check=True).stdout
        self.assertEqual(int(out.split()[1]), 9409)
        self.assertLess(float(out.split()[-1]), 0.003)
        for ws in (s1, s2, full):
            ws.close()

    def test_binary_pose_frames_as_edits(self):
        sid = self.new_session()
        a = self.join(sid)
        a.recv_state()
        verts, fps = ts.training_fps(9)
        index = {fid: i for i, (fid, _, _) in enumerate(ts.features())}
        fixed = ts.pose_payload(fixed=[(index[f], x) for f, x in fps])
        # Version 1: an edit of the session's pose (keep): every region moves
        # to meet its given FPs, to within the edit's prior.
        a.send_frame(2, ts.frame(2, 1, fixed))
        a.recv_json(("ack",))
        state, rep = a.recv_state()
        got = [f["xyz"] for f in state["pose"]["feature_points"]]
        self.assertLess(max(ts.math.dist(g, x) for g, (_, x) in zip(got, fps)), 5e-3)
        # Version 2 with rest infer (1): the whole-expression completion,
        # which reproduces a training pose exactly.
        a.send_frame(2, ts.frame(2, 2, fixed + bytes([1, 0]) + struct.pack("<HH", 0, 0), version=2))
        a.recv_json(("ack",))
        state, rep = a.recv_state()
        got = [f["xyz"] for f in state["pose"]["feature_points"]]
        self.assertLess(max(ts.math.dist(g, x) for g, (_, x) in zip(got, fps)), 1e-3)
        # Version 3: an FP dragged to a point of the view.
        corner = index["8.3"]
        to = (got[corner][0] + 0.1, got[corner][1] + 0.3)
        drag = (ts.pose_payload() + bytes([0, 0]) + struct.pack("<HH", 0, 0) +
                struct.pack("<HHff", 1, corner, *to))
        a.send_frame(2, ts.frame(2, 3, drag, version=3))
        a.recv_json(("ack",))
        state, rep = a.recv_state()
        moved = state["pose"]["feature_points"][corner]
        self.assertEqual(moved["source"], "dragged")
        self.assertLess(ts.math.dist(moved["xyz"][:2], to), 0.01)
        a.send_frame(2, ts.frame(2, 4, ts.pose_payload() + bytes([0, 0]) + struct.pack("<HH", 0, 0) +
                                 struct.pack("<HHff", 1, 999, 0, 0), version=3))
        self.assertIn("out of range", a.recv_json(("error",))["detail"])
        a.send_frame(2, b"SKFP\x01\x02")
        self.assertEqual(a.recv_json(("error",))["error"], "malformed frame")
        a.close()

    def test_keyframes(self):
        sid = self.new_session()
        a = self.join(sid)
        a.recv_state()
        a.send_json({"type": "keyframe_add", "time": 0.0})
        k0 = a.recv_json(("ack",))["keyframe"]
        a.recv_state()
        a.send_json({"type": "stroke", "strokes": SMILE["strokes"]})
        a.recv_state()
        a.send_json({"type": "keyframe_add", "time": 1.0})
        k1 = a.recv_json(("ack",))["keyframe"]
        st, _ = a.recv_state()
        self.assertEqual([k["time"] for k in st["keyframes"]], [0.0, 1.0])
        a.send_json({"type": "keyframe_add", "time": 1.0})
        self.assertEqual(a.recv_json(("error",))["status"], 400)
        a.send_json({"type": "keyframe_move", "id": k1, "time": 2.0})
        st, _ = a.recv_state()
        self.assertEqual([k["time"] for k in st["keyframes"]], [0.0, 2.0])
        # The animation: glTF, and frames whose ends are the keyframe poses.
        status, h, glb = ts.request(self.srv.http_port, "GET", "/v1/sessions/%s/animation.glb" % sid)
        self.assertEqual((status, h["content-type"], glb[:4]), (200, "model/gltf-binary", b"glTF"))
        jlen, = struct.unpack_from("<I", glb, 12)
        gltf = json.loads(glb[20:20 + jlen])
        self.assertEqual(len(gltf["animations"]), 1)
        self.assertEqual(len(gltf["meshes"][0]["primitives"][0]["targets"]), 2)
        status, h, body = ts.request(self.srv.http_port, "GET", "/v1/sessions/%s/animation?fps=10" % sid,
                                     headers={"Accept": "application/json"})
        frames = json.loads(body)["frames"]
        self.assertEqual(len(frames), 21)
        self.assertEqual([frames[0]["time"], frames[-1]["time"]], [0.0, 2.0])
        neutral = http(self.srv, "GET", "/v1/sessions/" + self.new_session())[1]
        for got, want in ((frames[0]["feature_points"], fps_of(neutral)),
                          (frames[-1]["feature_points"], fps_of(st))):
            self.assertLess(max(ts.math.dist(g, w) for g, w in zip(got, want)), 1e-4)
        a.send_json({"type": "keyframe_delete", "id": k0})
        st, _ = a.recv_state()
        self.assertEqual([k["id"] for k in st["keyframes"]], [k1])
        a.close()
        self.assertEqual(ts.request(self.srv.http_port, "GET",
                                    "/v1/sessions/%s/animation" % self.new_session())[0], 404)

    def test_stateless_animate(self):
        path = "/v1/characters/%s/animate" % CHAR
        body = open(os.path.join(os.path.dirname(__file__), "data", "keyframes.json"), "rb").read()
        status, h, glb = ts.request(self.srv.http_port, "POST", path, body,
                                    {"Content-Type": "application/json"})
        self.assertEqual((status, h["content-type"], glb[:4]), (200, "model/gltf-binary", b"glTF"))
        status, h, data = ts.request(self.srv.http_port, "POST", path + "?fps=24", body,
                                     {"Content-Type": "application/json", "Accept": "application/json"})
        doc = json.loads(data)
        self.assertEqual((status, doc["fps"], len(doc["frames"])), (200, 24, 25))
        for bad in (b'{"keyframes": []}', b'{"keyframes": [{"time": 0, "pose": "nope"}]}',
                    b'{"keyframes": [{"time": 0, "pose": "smile"}, {"time": 0, "pose": "neutral"}]}'):
            self.assertEqual(ts.request(self.srv.http_port, "POST", path, bad,
                                        {"Content-Type": "application/json"})[0], 400)
        self.assertEqual(ts.request(self.srv.http_port, "POST", path + "?fps=9999", body,
                                    {"Content-Type": "application/json"})[0], 400)

    def test_animations_do_not_stall_the_loop(self):
        """Animations are built in the compute pool: four 240-frame Draco
        animations at once (each ~0.5-1 s of encoding) leave /healthz
        answering (it used to wait for all of them)."""
        path = "/v1/characters/%s/animate?fps=240" % CHAR
        body = open(os.path.join(os.path.dirname(__file__), "data", "keyframes.json"), "rb").read()
        results = []

        def fetch():
            results.append(ts.request(self.srv.http_port, "POST", path, body,
                                      {"Content-Type": "application/json",
                                       "Accept": "application/x-sketchface"})[0])

        threads = [threading.Thread(target=fetch) for _ in range(4)]
        for t in threads:
            t.start()
        time.sleep(0.05)
        worst = 0.0
        while any(t.is_alive() for t in threads):
            t0 = time.time()
            self.assertEqual(http(self.srv, "GET", "/healthz")[0], 200)
            worst = max(worst, time.time() - t0)
            time.sleep(0.02)
        for t in threads:
            t.join()
        self.assertEqual(results, [200] * 4)
        self.assertLess(worst, 0.5, "/healthz waited %.2f s" % worst)

    def test_draco_frames_are_streamed(self):
        """577 Draco frames come as they are encoded (chunked, in parts):
        the first bytes long before the last; an HTTP/1.0 client gets them
        to the close; a client that stops reading holds the encoding back
        (one part queued, not the reply) and one that leaves mid-stream
        costs nothing after."""
        keys = {"keyframes": [{"time": 0, "pose": "neutral"}, {"time": 1.2, "pose": "smile"},
                              {"time": 2.4, "pose": "surprise"}]}
        path = "/v1/characters/%s/animate?fps=240" % CHAR
        body = json.dumps(keys).encode()
        head = ("POST %s HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                "Accept: application/x-sketchface\r\nContent-Length: %d\r\n\r\n" % (path, len(body)))
        sock = socket.create_connection(("127.0.0.1", self.srv.http_port), timeout=30)
        t0 = time.time()
        sock.sendall(head.encode() + body)
        first = sock.recv(65536)
        ttfb = time.time() - t0
        status, h, data, _ = ts.read_response(sock, first)
        total = time.time() - t0
        sock.close()
        self.assertEqual((status, h["transfer-encoding"], h["x-sketchface-frames"]), (200, "chunked", "577"))
        self.assertNotIn("content-length", h)
        self.assertEqual(self.frame_ids(data), list(range(577)))
        self.assertLess(ttfb, total / 4, "first bytes %.3f s, all %.3f s" % (ttfb, total))
        # HTTP/1.0: no chunks, the body runs to the close; the same frames.
        sock = socket.create_connection(("127.0.0.1", self.srv.http_port), timeout=30)
        sock.sendall(head.replace("HTTP/1.1", "HTTP/1.0").encode() + body)
        raw = b""
        while True:
            chunk = sock.recv(1 << 20)
            if not chunk:
                break
            raw += chunk
        sock.close()
        head10, body10 = raw.split(b"\r\n\r\n", 1)
        self.assertIn(b"Connection: close", head10)
        self.assertNotIn(b"Transfer-Encoding", head10)
        self.assertEqual(self.frame_ids(body10), list(range(577)))  # (timings differ)
        # A client that reads nothing: the server stops encoding once a part
        # waits on it (frames encoded so far well short of the reply), and
        # goes on when it reads.
        sock = socket.create_connection(("127.0.0.1", self.srv.http_port), timeout=30)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 65536)
        before = self.frames_encoded()
        sock.sendall(head.encode() + body)
        time.sleep(1.5)  # all 577 take ~1 s to encode on two cores
        stalled = self.frames_encoded() - before
        self.assertLess(stalled, 400, "%d frames encoded for a client reading nothing" % stalled)
        self.assertEqual(http(self.srv, "GET", "/healthz")[0], 200)
        status, h, late, _ = ts.read_response(sock)
        self.assertEqual(self.frame_ids(late), list(range(577)))
        sock.close()
        # One that leaves mid-stream: its job is dropped, the server goes on.
        for _ in range(3):
            sock = socket.create_connection(("127.0.0.1", self.srv.http_port), timeout=30)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 65536)
            sock.sendall(head.encode() + body)
            sock.recv(1000)
            sock.close()
        time.sleep(0.3)
        self.assertEqual(http(self.srv, "GET", "/healthz")[0], 200)

    def frame_ids(self, data):
        """The request ids of back-to-back POSE_REPLY frames, all of data."""
        ids, at = [], 0
        while at < len(data):
            magic, _, typ, _, rid, length = struct.unpack_from("<4sBBHII", data, at)
            self.assertEqual((magic, typ), (b"SKFP", 0x82))
            ids.append(rid)
            at += 16 + length
        self.assertEqual(at, len(data))
        return ids

    def frames_encoded(self):
        """Draco animation frames the server encoded so far (its /metrics)."""
        text = http(self.srv, "GET", "/metrics")[1].decode()
        return int(re.search(r"(?m)^sketchface_animation_frames_total (\d+)$", text).group(1))

    def test_animation_draco_frames(self):
        """Accept: application/x-sketchface: one POSE_REPLY frame per animation
        frame (request id = frame index), a Draco mesh each; the frames at the
        keyframes' times decode to the keyframes' meshes."""
        path = "/v1/characters/%s/animate?fps=4" % CHAR
        body = open(os.path.join(os.path.dirname(__file__), "data", "keyframes.json"), "rb").read()
        status, h, data = ts.request(self.srv.http_port, "POST", path, body,
                                     {"Content-Type": "application/json",
                                      "Accept": "application/x-sketchface"})
        self.assertEqual((status, h["content-type"]), (200, "application/x-sketchface"))
        frames, at = [], 0
        while at < len(data):
            magic, ver, typ, _, rid, length = struct.unpack_from("<4sBBHII", data, at)
            self.assertEqual((magic, ver, typ), (b"SKFP", 1, 0x82))
            rep = ts.parse_pose_reply(data[at + 16:at + 16 + length])
            self.assertEqual((rep["mesh_format"], rep["trailing"], rep["component"]), (1, 0, 0xffff))
            frames.append((rid, rep))
            at += 16 + length
        # keyframes at 0, 0.5 and 1 s, 4 frames per second: 5 frames.
        self.assertEqual([rid for rid, _ in frames], list(range(5)))
        self.assertEqual(h["x-sketchface-frames"], "5")
        with tempfile.TemporaryDirectory() as d:
            for index, pose in ((0, "neutral"), (2, "smile_open"), (4, "surprise")):
                _, _, raw = ts.request(self.srv.http_port, "GET",
                                       "/v1/characters/%s/mesh?pose=%s" % (CHAR, pose),
                                       headers={"Accept": "application/octet-stream"})
                for name, blob in (("f.drc", frames[index][1]["mesh"]), ("k.raw", raw)):
                    with open(os.path.join(d, name), "wb") as f:
                        f.write(blob)
                out = ts.subprocess.run([ts.DRACO_CHECK, os.path.join(d, "f.drc"),
                                         os.path.join(d, "k.raw")],
                                        capture_output=True, text=True, check=True).stdout
                self.assertEqual(int(out.split()[1]), 9409)
                self.assertLess(float(out.split()[-1]), 0.003, pose)  # 14-bit quantisation
        # A session's animation in the same form: its keyframe count of frames.
        sid = self.new_session()
        a = self.join(sid)
        a.recv_state()
        for t in (0.0, 0.25):
            a.send_json({"type": "keyframe_add", "time": t})
            a.recv_json(("ack",))
            a.recv_state()
        status, h, data = ts.request(self.srv.http_port, "GET",
                                     "/v1/sessions/%s/animation?fps=8" % sid,
                                     headers={"Accept": "application/x-sketchface"})
        self.assertEqual((status, h["x-sketchface-frames"]), (200, "3"))
        a.close()
        # Draco frames are bounded (each is encoded on the event loop).
        status, _, data = ts.request(self.srv.http_port, "POST",
                                     "/v1/characters/%s/animate?fps=240" % CHAR,
                                     body.replace(b'"time": 1.0', b'"time": 10.0'),
                                     {"Content-Type": "application/json",
                                      "Accept": "application/x-sketchface"})
        self.assertEqual(status, 400)
        self.assertIn(b"too many frames", data)

    def test_slow_consumer_gets_latest(self):
        sid = self.new_session()
        slow = self.join(sid, rcvbuf=65536)
        fast = self.join(sid)
        fast.recv_state()
        edits = 200  # ~6 MB of states: far more than the socket buffers hold
        for i in range(edits):
            fast.send_json({"type": "keyframe_add" if i % 2 == 0 else "keyframe_delete",
                            "time": 1.0, "id": i // 2 + 1})
            fast.recv_json(("ack",))
            fast.recv_state()
        # The slow client reads only now: it ends at the latest state, and
        # older states it fell behind on were skipped, not queued.
        received = 0
        while True:
            doc = slow.recv_json(("state", "welcome"))
            slow.recv()
            received += 1
            if doc["seq"] == edits:
                break
        self.assertLess(received, edits / 2)
        status, doc = http(self.srv, "GET", "/v1/sessions/" + sid)
        self.assertEqual(doc["seq"], edits)
        slow.close()
        fast.close()

    def test_bad_frames_close_with_codes(self):
        sid = self.new_session()
        a = self.join(sid)
        a.recv_state()
        a.send_frame(1, b'{"type":"undo"}', mask=False)  # clients must mask: protocol error
        code = None
        while code is None:
            op, payload = a.recv()
            if op == 8:
                code = a.close_code
        self.assertEqual(code, 1002)
        a.close()
        b = self.join(sid)
        b.recv_state()
        b.send_frame(1, b"\xff\xfe not utf-8")
        while b.recv()[0] != 8:
            pass
        self.assertEqual(b.close_code, 1007)
        b.close()
        self.assertEqual(http(self.srv, "GET", "/healthz")[0], 200)


def metric(srv, name):
    """The value of one /metrics sample (name with its labels)."""
    _, _, body = ts.request(srv.http_port, "GET", "/metrics")
    for line in body.decode().splitlines():
        if line.startswith(name + " "):
            return float(line.split()[-1])
    raise KeyError(name)


class SessionOrderTest(unittest.TestCase):
    """Session states are posed in the compute pool (--threads 2) or inline
    (--threads 0): edits still apply strictly in order, an edit followed by
    a close is answered and committed, participants may vanish (or the
    session be deleted) while an edit is being posed."""
    threads = "2"

    @classmethod
    def setUpClass(cls):
        cls.data = tempfile.mkdtemp(prefix="sketchface-data-")
        cls.srv = ts.Server("--data", cls.data, "--threads", cls.threads,
                            "--max-participants", "160")

    @classmethod
    def tearDownClass(cls):
        assert cls.srv.stop() == 0

    def new_session(self):
        status, doc = http(self.srv, "POST", "/v1/sessions", {"character": CHAR})
        self.assertEqual(status, 201)
        return doc["id"]

    def join(self, sid, query=""):
        ws = WS(self.srv.http_port, "/v1/sessions/%s/ws%s" % (sid, query))
        self.assertEqual(ws.status, 101)
        return ws

    def seq(self, sid):
        return http(self.srv, "GET", "/v1/sessions/" + sid)[1]["seq"]

    def test_pipelined_edits_in_order(self):
        sid = self.new_session()
        editor, watcher = self.join(sid), self.join(sid)
        editor.recv_state()
        watcher.recv_state()
        stroke = lambda i: {"type": "stroke", "view": "front",  # noqa: E731
                            "strokes": SMILE["strokes"][i % len(SMILE["strokes"]):][:1]}
        edits = [stroke(0), stroke(1), {"type": "undo"}, {"type": "keyframe_add", "time": 0.5},
                 stroke(2), {"type": "redo"}, {"type": "clear"}, stroke(3), {"type": "undo"},
                 {"type": "redo"}, {"type": "keyframe_add", "time": 1.0}, stroke(1)]
        # All sent at once, without waiting: the session applies them in order.
        payload = b""
        for i, e in enumerate(edits):
            e = dict(e, ref=i)
            body = json.dumps(e).encode()
            key = os.urandom(4)
            payload += struct.pack("!BBH", 0x81, 0x80 | 126, len(body)) if len(body) > 125 else \
                struct.pack("!BB", 0x81, 0x80 | len(body))
            payload += key + bytes(b ^ key[j % 4] for j, b in enumerate(body))
        editor.sock.sendall(payload)
        answers = []
        while len(answers) < len(edits):
            doc = editor.recv_json(("ack", "error"))
            answers.append((doc["type"], doc["ref"], doc.get("seq")))
        # "redo" after "stroke" has nothing to redo: refused, no seq taken.
        expect, seq = [], 0
        for i, e in enumerate(edits):
            if i == 5:
                expect.append(("error", i, None))
            else:
                seq += 1
                expect.append(("ack", i, seq))
        self.assertEqual(answers, expect)
        states = [watcher.recv_state()[0] for _ in range(seq)]
        self.assertEqual([st["seq"] for st in states], list(range(1, seq + 1)))
        self.assertEqual([st["edit"] for st in states],
                         [e["type"] for i, e in enumerate(edits) if i != 5])
        final = http(self.srv, "GET", "/v1/sessions/" + sid)[1]
        self.assertEqual((final["seq"], fps_of(final)), (seq, fps_of(states[-1])))
        editor.close()
        watcher.close()

    def test_ack_before_broadcast(self):
        """The editor's ack is written before the new state goes to the
        others: when it arrives, some of 120 others have nothing yet (when
        the editor was written last, all of them had the state by then).
        A timing observation (the test's reader shares the cores with the
        server and with other suites), so over ten edits, not one."""
        sid = self.new_session()
        editor = self.join(sid)
        editor.recv_state()
        others = [self.join(sid) for _ in range(120)]
        for ws in others:
            ws.recv_state()

        def drain(ws):  # what is there (participants lists), without waiting
            ws.sock.setblocking(False)
            try:
                while ws.sock.recv(65536):
                    pass
            except BlockingIOError:
                pass
            ws.sock.setblocking(True)
            ws.buf = b""
        time.sleep(0.3)
        empty = []
        for n in range(10):
            for ws in others + [editor]:
                drain(ws)
            editor.send_json({"type": "stroke", "view": "front",
                              "strokes": SMILE["strokes"][n % 2:][:1]})
            editor.recv_json(("ack",))
            waiting = 0
            for ws in others:
                try:
                    ws.sock.recv(1, socket.MSG_PEEK | socket.MSG_DONTWAIT)
                except BlockingIOError:
                    waiting += 1
            empty.append(waiting)
            for ws in others:  # everyone gets the state all the same
                self.assertEqual(ws.recv_state()[0]["seq"], n + 1)
        self.assertGreater(max(empty), 0, empty)
        for ws in others + [editor]:
            ws.close()

    def test_edit_then_close_in_one_write(self):
        """The close frame right behind an edit: the edit is committed, the
        ack and the new state come before the server's close."""
        sid = self.new_session()
        a, w = self.join(sid), self.join(sid)
        a.recv_state()
        w.recv_state()
        body = json.dumps({"type": "stroke", "ref": "last", "view": "front",
                           "strokes": SMILE["strokes"]}).encode()
        key, ckey = os.urandom(4), os.urandom(4)
        close = struct.pack("!H", 1000)
        a.sock.sendall(struct.pack("!BBH", 0x81, 0x80 | 126, len(body)) + key +
                       bytes(b ^ key[j % 4] for j, b in enumerate(body)) +
                       struct.pack("!BB", 0x88, 0x80 | len(close)) + ckey +
                       bytes(b ^ ckey[j % 4] for j, b in enumerate(close)))
        got = []
        while True:
            op, payload = a.recv()
            if op == 8:
                got.append(("close", a.close_code))
                break
            got.append(json.loads(payload)["type"] if op == 1 else "frame")
        got = [g for g in got if g != "participants"]
        self.assertEqual(got, ["ack", "state", "frame", ("close", 1000)])
        st, _ = w.recv_state()
        self.assertEqual((st["seq"], st["edit"]), (1, "stroke"))
        self.assertEqual(self.seq(sid), 1)
        # The same, and the client is gone at once: still committed and pushed.
        b = self.join(sid)
        b.recv_state()
        b.sock.sendall(struct.pack("!BBH", 0x81, 0x80 | 126, len(body)) + key +
                       bytes(b_ ^ key[j % 4] for j, b_ in enumerate(body)) +
                       struct.pack("!BB", 0x88, 0x80 | len(close)) + ckey +
                       bytes(b_ ^ ckey[j % 4] for j, b_ in enumerate(close)))
        b.sock.close()
        st, _ = w.recv_state()
        self.assertEqual(st["seq"], 2)
        self.assertEqual(self.seq(sid), 2)
        w.close()

    def test_vanishing_during_posing(self):
        sid = self.new_session()
        w = self.join(sid)
        w.recv_state()
        # The editor drops its connection right after a stroke edit.
        for n in range(3):
            a = self.join(sid)
            a.recv_state()
            a.send_json({"type": "stroke", "view": "front", "strokes": SMILE["strokes"][n % 2:][:1]})
            a.sock.close()
            st, _ = w.recv_state()
            self.assertEqual(st["seq"], n + 1)
        # The session deleted while edits are being posed and wait.
        a = self.join(sid)
        a.recv_state()
        for n in range(4):
            a.send_json({"type": "stroke", "view": "front", "strokes": SMILE["strokes"][n % 2:][:1]})
        self.assertEqual(http(self.srv, "DELETE", "/v1/sessions/" + sid)[0], 204)
        for ws in (a, w):
            while ws.recv()[0] != 8:
                pass
            self.assertEqual(ws.close_code, 4000)
            ws.close()
        self.assertEqual(http(self.srv, "GET", "/v1/sessions/" + sid)[0], 404)
        self.assertEqual(http(self.srv, "GET", "/healthz")[0], 200)
        # The server carries on.
        sid = self.new_session()
        b = self.join(sid)
        b.recv_state()
        b.send_json({"type": "stroke", "view": "front", "strokes": SMILE["strokes"]})
        self.assertEqual(b.recv_json(("ack",))["seq"], 1)
        b.close()

    def test_stream_only_session_encodes_no_full_mesh(self):
        """A session of stream participants encodes one point cloud per state;
        the full mesh only for a joiner (once per state, however many join)."""
        full = 'sketchface_session_mesh_encodes_total{mesh="full"}'
        stream = 'sketchface_session_mesh_encodes_total{mesh="stream"}'
        sid = self.new_session()
        f0, s0 = metric(self.srv, full), metric(self.srv, stream)
        clients = [self.join(sid, "?mesh=stream") for _ in range(3)]
        for c in clients:
            self.assertEqual(c.recv_state()[1]["mesh_format"], 1)
        self.assertEqual(metric(self.srv, full) - f0, 1)  # the joiners' base, once
        for n in range(4):
            clients[0].send_json({"type": "stroke", "view": "front",
                                  "strokes": SMILE["strokes"][n % 2:][:1]})
            reps = [c.recv_state()[1] for c in clients]
            self.assertEqual({r["mesh_format"] for r in reps}, {3})
        self.assertEqual((metric(self.srv, full) - f0, metric(self.srv, stream) - s0), (1, 4))
        late = self.join(sid, "?mesh=stream")
        self.assertEqual(late.recv_state()[1]["mesh_format"], 1)
        self.assertEqual(metric(self.srv, full) - f0, 2)
        for c in clients + [late]:
            c.close()

    def test_participants_coalesced(self):
        """Joins handled in one loop iteration give the others one
        participants message, not one per join."""
        sid = self.new_session()
        first = self.join(sid, "?name=first")
        first.recv_state()
        # Stopped, the server takes the ten upgrades in one go when it resumes.
        self.srv.proc.send_signal(signal.SIGSTOP)
        try:
            socks = []
            for i in range(10):
                sk = ts.connect(self.srv.http_port)
                sk.sendall(("GET /v1/sessions/%s/ws?name=j%d HTTP/1.1\r\nHost: 127.0.0.1\r\n"
                            "Upgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: "
                            "%s\r\nSec-WebSocket-Version: 13\r\n\r\n"
                            % (sid, i, base64.b64encode(os.urandom(16)).decode())).encode())
                socks.append(sk)
            time.sleep(0.2)
        finally:
            self.srv.proc.send_signal(signal.SIGCONT)
        lists = []
        while True:
            doc = first.recv_json(("participants",))
            lists.append(sorted(p["name"] for p in doc["participants"]))
            if len(lists[-1]) == 11:
                break
        self.assertLessEqual(len(lists), 2, lists)  # not 10
        self.assertEqual(lists[-1], sorted(["first"] + ["j%d" % i for i in range(10)]))
        for sk in socks:
            sk.close()
        while True:  # leaves coalesce the same way
            doc = first.recv_json(("participants",))
            if len(doc["participants"]) == 1:
                break
        first.close()


class SessionOrderInlineTest(SessionOrderTest):
    threads = "0"


def fps_by_id(state):
    return {f["id"]: f["xyz"] for f in state["pose"]["feature_points"]}


def raised(state, ids, dy):
    """A front-view stroke through the FPs ids of state, dy cm higher."""
    at = fps_by_id(state)
    pts = []
    for a, b in zip(ids, ids[1:]):
        for t in range(6):
            pts.append([at[a][0] + (at[b][0] - at[a][0]) * t / 6,
                        at[a][1] + (at[b][1] - at[a][1]) * t / 6 + dy])
    pts.append([at[ids[-1]][0], at[ids[-1]][1] + dy])
    return [pts]


BROW_R, BROW_L = ["4.6", "4.4", "4.2"], ["4.1", "4.3", "4.5"]


class LocalControlSessionTest(unittest.TestCase):
    """Session edits keep the rest of the face by default (docs/local-control.md)."""

    @classmethod
    def setUpClass(cls):
        cls.data = tempfile.mkdtemp(prefix="sketchface-data-")
        cls.srv = ts.Server("--data", cls.data)
        doc = http(cls.srv, "GET", "/v1/characters/" + CHAR)[1]
        cls.region_of = {f: r["name"] for r in doc["regions"] for f in r["feature_points"]}

    @classmethod
    def tearDownClass(cls):
        cls.srv.stop()

    def join(self, sid):
        ws = WS(self.srv.http_port, "/v1/sessions/%s/ws" % sid)
        self.assertEqual(ws.status, 101)
        return ws

    def edit(self, ws, doc):
        ws.send_json(doc)
        ws.recv_json(("ack",))
        return ws.recv_state()

    def moved(self, a, b):
        """The regions of the FPs that differ between states a and b."""
        fa, fb = fps_by_id(a), fps_by_id(b)
        return {self.region_of[f] for f in fa if fa[f] != fb[f]}

    def test_regions_listed(self):
        names = set(self.region_of.values())
        self.assertTrue({"brow_r", "brow_l", "eye_r", "eye_l", "mouth"} <= names, names)

    def test_strokes_edit_one_region_each_and_undo(self):
        sid = http(self.srv, "POST", "/v1/sessions", {"character": CHAR})[1]["id"]
        a = self.join(sid)
        neutral, _ = a.recv_state()
        brow, _ = self.edit(a, {"type": "stroke", "strokes": raised(neutral, BROW_R, 0.8)})
        self.assertEqual(self.moved(neutral, brow), {"brow_r"})
        self.assertEqual(brow["pose"]["strokes"][0]["group"], "brow_r")
        self.assertGreater(fps_by_id(brow)["4.4"][1] - fps_by_id(neutral)["4.4"][1], 0.5)
        # The smile moves the mouth's regions; the raised brow stays as it was.
        smile, smile_frame = self.edit(a, {"type": "stroke", "strokes": SMILE["strokes"]})
        self.assertTrue(self.moved(brow, smile) <= {"mouth", "mouth_l", "mouth_r"},
                        self.moved(brow, smile))
        self.assertEqual([fps_by_id(smile)[f] for f in BROW_R], [fps_by_id(brow)[f] for f in BROW_R])
        self.assertEqual(len(smile["input"]["strokes"]), len(SMILE["strokes"]),
                         "the state shows the edit's strokes")
        # The brow's stroke is kept to be shown, with its view and reading.
        self.assertEqual([(d["group"], len(d["points"])) for d in smile["input"]["drawn"]],
                         [("brow_r", len(raised(neutral, BROW_R, 0.8)[0]))])
        self.assertEqual(smile["input"]["drawn"][0]["view"], {"right": [1, 0, 0], "up": [0, 1, 0]})
        # The left brow, pinned at its inner end.
        left, _ = self.edit(a, {"type": "stroke", "strokes": raised(smile, BROW_L, 0.6),
                                "pins": ["4.1"]})
        self.assertEqual(self.moved(smile, left), {"brow_l"})
        self.assertLess(ts.math.dist(fps_by_id(left)["4.1"], fps_by_id(smile)["4.1"]), 0.01)
        # Undo and redo walk the poses exactly.
        undone, undone_frame = self.edit(a, {"type": "undo"})
        self.assertEqual(fps_by_id(undone), fps_by_id(smile))
        self.assertEqual(undone_frame["mesh"], smile_frame["mesh"])
        redone, _ = self.edit(a, {"type": "redo"})
        self.assertEqual(fps_by_id(redone), fps_by_id(left))
        # "rest": "infer": the whole expression from the strokes shown.
        whole, _ = self.edit(a, {"type": "stroke", "rest": "infer",
                                 "strokes": raised(left, BROW_R, 0.3)})
        self.assertGreater(len(self.moved(left, whole)), 2)
        self.assertEqual(len(whole["input"]["strokes"]), 2, "the left brow's and this one")
        self.assertEqual(whole["input"]["drawn"], [], "an infer edit shows its own input")
        # A base is the session's own pose: refused.
        a.send_json({"type": "stroke", "base": "smile", "strokes": SMILE["strokes"]})
        self.assertIn("base", a.recv_json(("error",))["detail"])
        a.close()

    def refused(self, ws, doc, needle):
        ws.send_json(doc)
        err = ws.recv_json(("error",))
        self.assertEqual(err["status"], 400, err)
        self.assertIn(needle, err["detail"])

    def test_editing_tools(self):
        sid = http(self.srv, "POST", "/v1/sessions", {"character": CHAR})[1]["id"]
        a = self.join(sid)
        neutral, _ = a.recv_state()
        n = fps_by_id(neutral)
        # Drag the left lip corner up: it goes there, the other corner, the
        # brows and the eyes stay exactly.
        to = [n["8.3"][0] + 0.2, n["8.3"][1] + 0.5]
        dragged, _ = self.edit(a, {"type": "drag_fp", "id": "8.3", "to": to})
        d = fps_by_id(dragged)
        self.assertLess(ts.math.dist(d["8.3"][:2], to), 0.01)
        self.assertEqual(d["8.3"], [f["xyz"] for f in dragged["pose"]["feature_points"]
                                    if f["source"] == "dragged"][0])
        self.assertTrue(self.moved(neutral, dragged) <= {"mouth_l", "mouth"},
                        self.moved(neutral, dragged))
        for f in ("8.4", "4.2", "4.1", "3.2", "3.1"):
            self.assertEqual(d[f], n[f])
        self.assertEqual(dragged["input"]["dragged"], {"8.3": to})
        # Mirror onto the right: the right corner rises as the left did.
        mirrored, _ = self.edit(a, {"type": "mirror", "to": "right"})
        m = fps_by_id(mirrored)
        self.assertLess(abs((m["8.4"][1] - n["8.4"][1]) - (d["8.3"][1] - n["8.3"][1])), 0.02)
        self.assertLess(abs((m["8.4"][0] - n["8.4"][0]) + (d["8.3"][0] - n["8.3"][0])), 0.02)
        self.assertEqual(m["8.3"], d["8.3"])
        # Pins are the session's: a stroke along the brow leaves its pinned inner end.
        pinned, _ = self.edit(a, {"type": "pin", "ids": ["4.2"]})
        self.assertEqual(pinned["pins"], ["4.2"])
        self.assertEqual(fps_by_id(pinned), m)
        brow, _ = self.edit(a, {"type": "stroke", "strokes": raised(pinned, BROW_R, 0.8)})
        b = fps_by_id(brow)
        self.assertLess(ts.math.dist(b["4.2"], m["4.2"]), 0.01)
        self.assertGreater(b["4.6"][1] - m["4.6"][1], 0.2)
        unpinned, _ = self.edit(a, {"type": "unpin", "ids": ["brow_r"]})
        self.assertEqual(unpinned["pins"], [])
        # The library: save, a name taken, apply, keyframe from it, delete.
        self.edit(a, {"type": "save_pose", "name": "corners"})
        self.edit(a, {"type": "save_pose", "name": "other"})
        renamed, _ = self.edit(a, {"type": "rename_pose", "name": "corners", "to": "corners up"})
        self.assertEqual(renamed["poses"], ["corners up", "other"])
        self.refused(a, {"type": "rename_pose", "name": "other", "to": "corners up"}, "saved already")
        self.refused(a, {"type": "rename_pose", "name": "nope", "to": "x"}, "no saved pose")
        self.refused(a, {"type": "rename_pose", "name": "other"}, "\"to\"")
        self.edit(a, {"type": "delete_pose", "name": "other"})
        self.refused(a, {"type": "save_pose", "name": "corners up"}, "saved already")
        cleared, _ = self.edit(a, {"type": "clear"})
        self.assertEqual(fps_by_id(cleared), n)
        self.assertEqual(cleared["poses"], ["corners up"])
        applied, _ = self.edit(a, {"type": "apply_pose", "name": "corners up"})
        self.assertEqual(fps_by_id(applied), b)
        status, doc = http(self.srv, "GET", "/v1/sessions/%s/poses" % sid)
        self.assertEqual(status, 200)
        self.assertEqual([p["name"] for p in doc["poses"]], ["corners up"])
        self.assertEqual(doc["poses"][0]["feature_points"]["4.6"], b["4.6"])
        self.edit(a, {"type": "clear"})
        a.send_json({"type": "keyframe_add", "time": 2, "pose": "corners up"})
        a.recv_json(("ack",))
        a.recv_state()
        status, h, body = ts.request(self.srv.http_port, "GET",
                                     "/v1/sessions/%s/animation?fps=1" % sid, None,
                                     {"Accept": "application/json"})
        self.assertEqual(json.loads(body)["frames"][0]["feature_points"][0], b["4.6"])
        self.refused(a, {"type": "apply_pose", "name": "grin"}, "no saved pose")
        self.refused(a, {"type": "keyframe_add", "time": 3, "pose": "grin"}, "no saved pose")
        gone, _ = self.edit(a, {"type": "delete_pose", "name": "corners up"})
        self.assertEqual(gone["poses"], [])
        # Delete a stroke: the rest of the edit is posed again.
        two, _ = self.edit(a, {"type": "stroke", "strokes": SMILE["strokes"]})
        one, _ = self.edit(a, {"type": "delete_stroke", "index": 0})
        self.assertEqual(len(one["input"]["strokes"]), len(SMILE["strokes"]) - 1)
        self.assertNotEqual(fps_by_id(one), fps_by_id(two))
        self.refused(a, {"type": "delete_stroke", "index": 5}, "no stroke")
        # Another reading of a stroke: the edit again, the stroke read so.
        alts = one["pose"]["strokes"][0]["alternatives"]
        self.assertGreater(len(alts), 1)
        pick = {k: alts[1][k] for k in ("group", "first", "last")}
        other, _ = self.edit(a, {"type": "relabel", "index": 0, "label": pick})
        chosen = other["pose"]["strokes"][0]["alternatives"][0]
        self.assertEqual({k: chosen[k] for k in ("group", "first", "last")}, pick)
        self.refused(a, {"type": "relabel", "index": 3, "label": pick}, "no stroke")
        self.refused(a, {"type": "relabel", "index": 0, "label": {"group": "ears", "first": "8.3",
                                                                   "last": "8.4"}}, "unknown group")
        # Refusals, each naming its problem.
        self.refused(a, {"type": "drag_fp", "id": "99.9", "to": [0, 0]}, "unknown feature point")
        self.refused(a, {"type": "drag_fp", "id": "8.3", "to": [1e9, 0]}, "within")
        self.refused(a, {"type": "drag_fp", "id": "8.3"}, "\"to\"")
        self.refused(a, {"type": "drag_fp", "fps": {"8.3": [0, 0]}, "rest": "infer"}, "keeps")
        self.refused(a, {"type": "pin", "ids": ["nose"]}, "neither an FP id nor a region")
        self.refused(a, {"type": "pin"}, "needs \"ids\"")
        self.refused(a, {"type": "mirror", "to": "up"}, "\"left\" or \"right\"")
        self.refused(a, {"type": "save_pose", "name": ""}, "1 to 63 bytes")
        self.refused(a, {"type": "delete_stroke", "index": -1}, "index")
        self.refused(a, {"type": "pin", "ids": ["4.2"], "extra": 1}, "unknown key")
        a.close()

    def test_a_drag_gesture_is_one_undo_step(self):
        sid = http(self.srv, "POST", "/v1/sessions", {"character": CHAR})[1]["id"]
        a = self.join(sid)
        neutral, _ = a.recv_state()
        n = fps_by_id(neutral)
        self.edit(a, {"type": "stroke", "strokes": raised(neutral, BROW_R, 0.8)})
        steps = []
        for k in range(1, 4):  # one pointer drag: three positions on the way
            to = [n["8.3"][0], n["8.3"][1] + 0.2 * k]
            st, _ = self.edit(a, {"type": "drag_fp", "id": "8.3", "to": to, "gesture": "g1"})
            steps.append(st)
        direct, _ = self.edit(a, {"type": "undo"})
        self.assertEqual(direct["seq"], 5)
        self.assertTrue(direct["can_redo"])
        # The undo went back past the whole gesture, to the raised brow.
        self.assertEqual(fps_by_id(direct)["8.3"], n["8.3"])
        self.assertNotEqual(fps_by_id(direct)["4.4"], n["4.4"])
        redone, _ = self.edit(a, {"type": "redo"})
        self.assertEqual(fps_by_id(redone), fps_by_id(steps[-1]))
        # Each step was made from the pose before the gesture: the last is
        # the same as one drag straight there.
        self.edit(a, {"type": "undo"})
        once, _ = self.edit(a, {"type": "drag_fp", "id": "8.3",
                                "to": [n["8.3"][0], n["8.3"][1] + 0.6]})
        self.assertEqual(fps_by_id(once), fps_by_id(steps[-1]))
        # Without a gesture (or after another edit) each drag is its own step.
        self.edit(a, {"type": "drag_fp", "id": "8.3", "to": [n["8.3"][0], n["8.3"][1] + 0.3]})
        back, _ = self.edit(a, {"type": "undo"})
        self.assertEqual(fps_by_id(back), fps_by_id(once))
        self.refused(a, {"type": "drag_fp", "id": "8.3", "to": [0, 0], "gesture": [1]}, "gesture")
        a.close()

    def test_undo_by_scope(self):
        sid = http(self.srv, "POST", "/v1/sessions", {"character": CHAR})[1]["id"]
        a = self.join(sid)
        neutral, _ = a.recv_state()
        brow, _ = self.edit(a, {"type": "stroke", "strokes": raised(neutral, BROW_R, 0.8)})
        self.edit(a, {"type": "keyframe_add", "time": 0})
        smile, _ = self.edit(a, {"type": "stroke", "strokes": SMILE["strokes"]})
        self.edit(a, {"type": "keyframe_add", "time": 1})
        # The keyframes' last edit undone, the pose kept.
        keys, _ = self.edit(a, {"type": "undo", "scope": "keyframes"})
        self.assertEqual([k["time"] for k in keys["keyframes"]], [0])
        self.assertEqual(fps_by_id(keys), fps_by_id(smile))
        # The pose's last edit undone, the keyframes kept.
        pose, _ = self.edit(a, {"type": "undo", "scope": "pose"})
        self.assertEqual(fps_by_id(pose), fps_by_id(brow))
        self.assertEqual([k["time"] for k in pose["keyframes"]], [0])
        # A scoped undo is an edit: plain undo takes it back.
        back, _ = self.edit(a, {"type": "undo"})
        self.assertEqual(fps_by_id(back), fps_by_id(smile))
        self.refused(a, {"type": "undo", "scope": "people"}, "scope")
        fresh = http(self.srv, "POST", "/v1/sessions", {"character": CHAR})[1]["id"]
        b = self.join(fresh)
        b.recv_state()
        self.refused(b, {"type": "undo", "scope": "keyframes"}, "no keyframe edit")
        b.close()
        a.close()

    def test_keyframe_interpolation(self):
        sid = http(self.srv, "POST", "/v1/sessions", {"character": CHAR})[1]["id"]
        a = self.join(sid)
        neutral, _ = a.recv_state()
        a.send_json({"type": "keyframe_add", "time": 0, "interpolation": "hold"})
        k0 = a.recv_json(("ack",))["keyframe"]
        a.recv_state()
        smile, _ = self.edit(a, {"type": "stroke", "strokes": SMILE["strokes"]})
        state, _ = self.edit(a, {"type": "keyframe_add", "time": 1})
        self.assertEqual([(k["interpolation"], k["ease"]) for k in state["keyframes"]],
                         [("hold", "none"), ("spline", "none")])

        def frame_at(i):
            status, h, body = ts.request(self.srv.http_port, "GET",
                                         "/v1/sessions/%s/animation?fps=4" % sid, None,
                                         {"Accept": "application/json"})
            return json.loads(body)["frames"][i]["feature_points"]

        self.assertEqual(frame_at(2), fps_of(neutral))  # held at 0.5 s
        state, _ = self.edit(a, {"type": "keyframe_set", "id": k0, "interpolation": "linear",
                                 "ease": "in_out"})
        self.assertEqual(state["keyframes"][0]["interpolation"], "linear")
        mid = frame_at(2)  # halfway, eased: halfway too
        for m, n0, s1 in zip(mid, fps_of(neutral), fps_of(smile)):
            for c in range(3):
                self.assertAlmostEqual(m[c], (n0[c] + s1[c]) / 2, delta=1e-4)
        self.refused(a, {"type": "keyframe_set", "id": k0, "interpolation": "bezier"}, "interpolation")
        a.send_json({"type": "keyframe_set", "id": 999, "ease": "in"})
        self.assertIn("no such keyframe", a.recv_json(("error",))["detail"])
        a.close()

    def test_keep_state_survives_a_restart(self):
        data = tempfile.mkdtemp(prefix="sketchface-data-")
        srv = ts.Server("--data", data)
        sid = http(srv, "POST", "/v1/sessions", {"character": CHAR})[1]["id"]
        a = WS(srv.http_port, "/v1/sessions/%s/ws" % sid)
        neutral, _ = a.recv_state()
        self.edit(a, {"type": "stroke", "strokes": raised(neutral, BROW_R, 0.8)})
        self.edit(a, {"type": "pin", "ids": ["brow_l"]})
        self.edit(a, {"type": "save_pose", "name": "brow"})
        posed, frame = self.edit(a, {"type": "stroke", "strokes": SMILE["strokes"]})
        a.close()
        self.assertEqual(srv.stop(), 0)
        srv = ts.Server("--data", data)
        try:
            b = WS(srv.http_port, "/v1/sessions/%s/ws" % sid)
            welcome, again = b.recv_state()
            self.assertEqual(fps_by_id(welcome), fps_by_id(posed))
            self.assertEqual(welcome["pins"], posed["pins"])
            self.assertEqual(sorted(welcome["pins"]), sorted(BROW_L))
            self.assertEqual(welcome["poses"], ["brow"])
            self.assertEqual(again["mesh"], frame["mesh"], "the same mesh, byte for byte")
            undone, _ = self.edit(b, {"type": "undo"})
            self.assertEqual(self.moved(undone, posed) - {"mouth", "mouth_l", "mouth_r"}, set())
            b.close()
        finally:
            self.assertEqual(srv.stop(), 0)

    def test_the_session_mesh_is_the_one_shown(self):
        sid = http(self.srv, "POST", "/v1/sessions", {"character": CHAR})[1]["id"]
        a = self.join(sid)
        neutral, _ = a.recv_state()
        self.edit(a, {"type": "stroke", "strokes": raised(neutral, BROW_R, 0.8)})
        shown, frame = self.edit(a, {"type": "stroke", "strokes": SMILE["strokes"]})
        a.close()
        status, h, raw = ts.request(self.srv.http_port, "GET", "/v1/sessions/%s/mesh" % sid, None,
                                    {"Accept": "application/octet-stream"})
        self.assertEqual((status, len(raw)), (200, 9409 * 12))
        with tempfile.TemporaryDirectory() as d:
            drc, ref = os.path.join(d, "m.drc"), os.path.join(d, "m.raw")
            for path, data in ((drc, frame["mesh"]), (ref, raw)):
                with open(path, "wb") as f:
                    f.write(data)
            out = subprocess.run([ts.DRACO_CHECK, drc, ref], capture_output=True, text=True,
                                 check=True).stdout
        self.assertLess(float(out.split()[-1]), 0.003, "the session's Draco frame is this mesh")
        status, h, glb = ts.request(self.srv.http_port, "GET",
                                    "/v1/sessions/%s/mesh?gltf=plain" % sid, None,
                                    {"Accept": "model/gltf-binary"})
        self.assertEqual((status, glb[:4]), (200, b"glTF"))

    def test_weights_participants(self):
        """?mesh=weights: every frame, the welcome's too, is the morph basis's
        weights (mesh_format 4), which rebuild the session's mesh from
        basis.glb within 1e-3 cm, through strokes, an undo and a layered pose."""
        sid = http(self.srv, "POST", "/v1/sessions", {"character": CHAR})[1]["id"]
        w = WS(self.srv.http_port, "/v1/sessions/%s/ws?mesh=weights" % sid)
        self.assertEqual(w.status, 101)
        info = http(self.srv, "GET", "/v1/characters/" + CHAR)[1]["basis"]
        basis = Basis(ts.request(self.srv.http_port, "GET", info["url"])[2])
        neutral, frame = w.recv_state()
        self.assertEqual(frame["mesh_format"], 4)
        tag, weights = decode_runs(frame["mesh"], len(basis.targets))
        self.assertEqual((tag, set(weights)), (basis.tag, {0.0}))
        self.assertEqual(len(frame["mesh"]), 8, "the neutral: no run at all")
        edits = ({"type": "stroke", "strokes": raised(neutral, BROW_R, 0.8)},
                 {"type": "stroke", "strokes": SMILE["strokes"]},
                 {"type": "undo"},
                 {"type": "stroke", "rest": "infer", "strokes": SMILE["strokes"]},
                 {"type": "stroke", "strokes": raised(neutral, BROW_R, 0.5)})
        sizes = []
        for edit in edits:
            state, frame = self.edit(w, edit)
            self.assertEqual(frame["mesh_format"], 4)
            tag, weights = decode_runs(frame["mesh"], len(basis.targets))
            sizes.append(len(frame["mesh"]))
            raw = ts.request(self.srv.http_port, "GET", "/v1/sessions/%s/mesh" % sid, None,
                             {"Accept": "application/octet-stream"})[2]
            self.assertLess(basis.error(weights, ts.raw_vertices(raw)), 1e-3, edit)
        self.assertLess(sizes[0], 400, "one region's weights")
        w.close()

    def test_keyframes_animate_the_poses_shown(self):
        sid = http(self.srv, "POST", "/v1/sessions", {"character": CHAR})[1]["id"]
        a = self.join(sid)
        neutral, _ = a.recv_state()
        brow, _ = self.edit(a, {"type": "stroke", "strokes": raised(neutral, BROW_R, 0.8)})
        self.edit(a, {"type": "keyframe_add", "time": 0})
        smile, frame = self.edit(a, {"type": "stroke", "strokes": SMILE["strokes"]})
        self.edit(a, {"type": "keyframe_add", "time": 1})
        a.close()
        status, h, body = ts.request(self.srv.http_port, "GET",
                                     "/v1/sessions/%s/animation?fps=4" % sid, None,
                                     {"Accept": "application/json"})
        self.assertEqual(status, 200)
        frames = json.loads(body)["frames"]
        self.assertEqual(len(frames), 5)
        for got, want in ((frames[0], brow), (frames[-1], smile)):
            for g, w in zip(got["feature_points"], fps_of(want)):
                self.assertLess(ts.math.dist(g, w), 1e-5)
        # The last Draco frame is the session's own mesh of that pose.
        status, h, body = ts.request(self.srv.http_port, "GET",
                                     "/v1/sessions/%s/animation?fps=4" % sid, None,
                                     {"Accept": "application/x-sketchface"})
        self.assertEqual(status, 200)
        replies = []
        while body:
            n, = struct.unpack_from("<I", body, 12)
            replies.append(ts.parse_pose_reply(body[16:16 + n]))
            body = body[16 + n:]
        self.assertEqual(len(replies), 5)
        self.assertEqual(replies[-1]["mesh"], frame["mesh"])
        # ?mesh=weights: keyframe weights once, a blend per frame; the last
        # frame rebuilt from basis.glb is the session's mesh of that pose.
        status, h, body = ts.request(self.srv.http_port, "GET",
                                     "/v1/sessions/%s/animation?fps=4&mesh=weights" % sid, None,
                                     {"Accept": "application/json"})
        self.assertEqual(status, 200)
        doc = json.loads(body)
        info = http(self.srv, "GET", "/v1/characters/" + CHAR)[1]["basis"]
        self.assertEqual((doc["basis"], len(doc["keyframe_weights"]), len(doc["frames"])), (info["tag"], 2, 5))
        basis = Basis(ts.request(self.srv.http_port, "GET", info["url"])[2])
        last = doc["frames"][-1]["blend"]
        w = [sum(b * k[t] for b, k in zip(last, doc["keyframe_weights"])) for t in range(len(basis.targets))]
        raw = ts.request(self.srv.http_port, "GET", "/v1/sessions/%s/mesh" % sid, None,
                         {"Accept": "application/octet-stream"})[2]
        self.assertLess(basis.error(w, ts.raw_vertices(raw)), 1e-3)
        self.assertEqual(ts.request(self.srv.http_port, "GET", "/v1/sessions/%s/animation?mesh=weights" % sid,
                                    None, {"Accept": "model/gltf-binary"})[0], 406)


class PersistenceTest(unittest.TestCase):
    def test_kill_9_keeps_acked_edits(self):
        data = tempfile.mkdtemp(prefix="sketchface-data-")
        srv = ts.Server("--data", data)
        sid = http(srv, "POST", "/v1/sessions", {"character": CHAR})[1]["id"]
        a = WS(srv.http_port, "/v1/sessions/%s/ws" % sid)
        a.recv_state()
        a.send_json({"type": "stroke", "strokes": SMILE["strokes"]})
        a.recv_json(("ack",))
        posed, _ = a.recv_state()
        a.send_json({"type": "keyframe_add", "time": 0.5})
        self.assertEqual(a.recv_json(("ack",))["seq"], 2)
        a.recv_state()
        for seq, edit in ((3, {"type": "pin", "ids": ["brow_l"]}),
                          (4, {"type": "save_pose", "name": "smiled"})):
            a.send_json(edit)
            self.assertEqual(a.recv_json(("ack",))["seq"], seq)
            a.recv_state()
        srv.proc.send_signal(signal.SIGKILL)
        srv.proc.wait()
        a.close()
        db = sqlite3.connect(os.path.join(data, "sketchface.db"))
        self.assertEqual(db.execute("PRAGMA integrity_check").fetchone()[0], "ok")
        # The pool job committed the stroke's state: as posed, with its
        # resulting FPs.
        blob = db.execute("SELECT blob FROM states WHERE session = ? AND idx = 1",
                          (sid,)).fetchone()[0]
        db.close()
        stored = stored_fps(blob)
        self.assertEqual(len(stored), len(fps_of(posed)))
        for got, want in zip(stored, fps_of(posed)):
            for g, w in zip(got, want):
                self.assertAlmostEqual(g, w, delta=1e-4 * max(1.0, abs(w)))
        srv = ts.Server("--data", data)
        try:
            status, doc = http(srv, "GET", "/v1/sessions/" + sid)
            self.assertEqual(status, 200)
            self.assertEqual(doc["seq"], 4)
            self.assertEqual([k["time"] for k in doc["keyframes"]], [0.5])
            self.assertEqual(fps_of(doc), fps_of(posed))
            # The pins and the library, acknowledged, survive kill -9.
            self.assertEqual(sorted(doc["pins"]), ["4.1", "4.3", "4.5"])
            self.assertEqual(doc["poses"], ["smiled"])
            b = WS(srv.http_port, "/v1/sessions/%s/ws" % sid)
            welcome, _ = b.recv_state()
            self.assertTrue(welcome["can_undo"])
            b.send_json({"type": "undo"})
            self.assertEqual(b.recv_json(("ack",))["seq"], 5)
            b.close()
        finally:
            self.assertEqual(srv.stop(), 0)


class PoisonTest(unittest.TestCase):
    """No edit can poison a session (issue 20): coordinates are bounded, and
    a stored session that can't be read is skipped at start, not fatal."""

    def test_huge_coordinates_refused(self):
        data = tempfile.mkdtemp(prefix="sketchface-data-")
        srv = ts.Server("--data", data)
        try:
            sid = http(srv, "POST", "/v1/sessions", {"character": CHAR})[1]["id"]
            a = WS(srv.http_port, "/v1/sessions/%s/ws" % sid)
            neutral, _ = a.recv_state()
            for big in (1e39, 1e308, 3e3):
                a.send_json({"type": "set_fps", "feature_points": {"8.3": [big, big, big]}})
                err = a.recv_json(("error",))
                self.assertEqual(err["status"], 400, err)
                self.assertIn("1000 cm", err["detail"])
            a.send_json({"type": "stroke", "strokes": [[[0, 0], [5e38, 0]]]})
            self.assertEqual(a.recv_json(("error",))["status"], 400)
            # A binary frame with 3e38 (a finite float32) too.
            payload = ts.pose_payload(fixed=[(0, (3e38, 0.0, 0.0))])
            a.send_frame(2, ts.frame(2, 1, payload))
            self.assertEqual(a.recv_json(("error",))["status"], 400)
            # The session is as it was and still serves a new joiner.
            b = WS(srv.http_port, "/v1/sessions/%s/ws" % sid)
            welcome, frame = b.recv_state()
            self.assertEqual(fps_of(welcome), fps_of(neutral))
            self.assertGreater(len(frame["mesh"]), 1000)
            b.close()
            a.close()
            status, doc = http(srv, "POST", "/v1/characters/%s/pose" % CHAR,
                               {"feature_points": {"8.3": [1e308, 0, 0]}})
            self.assertEqual(status, 400)
        finally:
            self.assertEqual(srv.stop(), 0)

    def test_the_store_keeps_edits_normalised(self):
        data = tempfile.mkdtemp(prefix="sketchface-data-")
        srv = ts.Server("--data", data)
        try:
            sid = http(srv, "POST", "/v1/sessions", {"character": CHAR})[1]["id"]
            a = WS(srv.http_port, "/v1/sessions/%s/ws" % sid)
            a.recv_state()
            a.send_json({"type": "undo", "pad": "x" * 900000})
            self.assertIn("unknown key", a.recv_json(("error",))["detail"])
            # Whitespace padding is not kept either: the log is compact.
            text = json.dumps({"type": "stroke", "strokes": SMILE["strokes"]}, indent=40)
            a.send_frame(1, text.encode())
            a.recv_json(("ack",))
            a.close()
            status, h, body = ts.request(srv.http_port, "GET", "/metrics")
            self.assertRegex(body.decode(), r"sketchface_store_bytes [1-9][0-9]*")
        finally:
            self.assertEqual(srv.stop(), 0)
        db = sqlite3.connect(os.path.join(data, "sketchface.db"))
        (kept,), = db.execute("SELECT payload FROM edits WHERE session = ?", (sid,)).fetchall()
        db.close()
        self.assertLess(len(kept), len(text) / 4)
        self.assertEqual(json.loads(kept)["strokes"], json.loads(text)["strokes"])

    def test_a_session_log_is_bounded(self):
        data = tempfile.mkdtemp(prefix="sketchface-data-")
        srv = ts.Server("--data", data, "--max-session-bytes", "4096")
        try:
            sid = http(srv, "POST", "/v1/sessions", {"character": CHAR})[1]["id"]
            a = WS(srv.http_port, "/v1/sessions/%s/ws" % sid)
            a.recv_state()
            edit = {"type": "stroke", "strokes": SMILE["strokes"]}
            refused = None
            for k in range(20):
                a.send_json(edit)
                doc = a.recv_json(("ack", "error"))
                if doc["type"] == "error":
                    refused = doc
                    break
                a.recv_state()
            self.assertIsNotNone(refused, "the log filled up")
            self.assertEqual((refused["status"], refused["error"]), (507, "session storage full"))
            a.send_json({"type": "undo"})  # small edits still fit...
            a.close()
        finally:
            self.assertEqual(srv.stop(), 0)
        # ...and the bound holds after a restart (the log's size is read back).
        srv = ts.Server("--data", data, "--max-session-bytes", "4096")
        try:
            b = WS(srv.http_port, "/v1/sessions/%s/ws" % sid)
            b.recv_state()
            b.send_json(edit)
            self.assertEqual(b.recv_json(("ack", "error"))["status"], 507)
            b.close()
        finally:
            self.assertEqual(srv.stop(), 0)

    def test_an_unreadable_session_is_skipped_at_start(self):
        data = tempfile.mkdtemp(prefix="sketchface-data-")
        srv = ts.Server("--data", data)
        ids = [http(srv, "POST", "/v1/sessions", {"character": CHAR})[1]["id"] for _ in range(2)]
        self.assertEqual(srv.stop(), 0)
        db = sqlite3.connect(os.path.join(data, "sketchface.db"))
        db.execute("UPDATE states SET blob = x'0200000001' WHERE session = ?", (ids[0],))
        db.commit()
        db.close()
        srv = ts.Server("--data", data)
        try:
            self.assertEqual(http(srv, "GET", "/healthz")[0], 200)
            status, doc = http(srv, "GET", "/v1/sessions/" + ids[0])
            self.assertEqual((status, doc["error"]), (503, "session not restored"))
            self.assertEqual(http(srv, "GET", "/v1/sessions/" + ids[1])[0], 200)
            self.assertEqual(http(srv, "GET", "/v1/sessions/nosuch")[0], 404)
        finally:
            self.assertEqual(srv.stop(), 0)
        self.assertTrue(any(ids[0] in l and "not restored" in l for l in srv.log), srv.log)


class StartupCheckTest(unittest.TestCase):
    def test_a_damaged_database_is_refused_at_start(self):
        data = tempfile.mkdtemp(prefix="sketchface-data-")
        srv = ts.Server("--data", data)
        for _ in range(20):
            http(srv, "POST", "/v1/sessions", {"character": CHAR})
        self.assertEqual(srv.stop(), 0)
        path = os.path.join(data, "sketchface.db")
        size = os.path.getsize(path)
        self.assertGreater(size, 3 * 4096)
        with open(path, "r+b") as f:  # a page in the middle, not the header
            f.seek(2 * 4096)
            f.write(bytes(range(256)) * 16)
        with self.assertRaises(RuntimeError) as cm:
            ts.Server("--data", data)
        self.assertIn("is damaged", str(cm.exception))
        self.assertIn("move it aside", str(cm.exception))


class StorageTroubleTest(unittest.TestCase):
    """When the store stops taking writes (here a file-size limit put on the
    running server, as a full disk would), edits get 500 "edit not saved",
    /healthz says so with 503 and /metrics counts the failures; once writes
    succeed again both are back to ok."""

    def test_healthz_reports_a_failing_store(self):
        import resource
        data = tempfile.mkdtemp(prefix="sketchface-data-")
        srv = ts.Server("--data", data)
        try:
            health = http(srv, "GET", "/healthz")[1]
            self.assertTrue(health["storage"]["ok"], health)
            self.assertGreater(health["storage"]["free_bytes"], 0)
            sid = http(srv, "POST", "/v1/sessions", {"character": CHAR})[1]["id"]
            a = WS(srv.http_port, "/v1/sessions/%s/ws" % sid)
            a.recv_state()
            files = [os.path.join(data, f) for f in os.listdir(data) if f.startswith("sketchface.db")]
            limit = max(os.path.getsize(f) for f in files) + 16384
            resource.prlimit(srv.proc.pid, resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))
            refused = None
            for i in range(400):
                a.send_json({"type": "set_fps", "ref": "e%d" % i,
                             "feature_points": {"8.3": [0.01 * i, 0.02 * i, 0.0]}})
                reply = a.recv_json(("ack", "error"))
                if reply["type"] == "error":
                    refused = reply
                    break
            self.assertIsNotNone(refused, "the limit never bit")
            self.assertEqual((refused["status"], refused["error"]), (500, "edit not saved"))
            status, health = http(srv, "GET", "/healthz")
            self.assertEqual((status, health["status"], health["storage"]["ok"]),
                             (503, "storage failing", False), health)
            self.assertIn("sessions store failed", health["storage"]["error"])
            metrics = ts.request(srv.http_port, "GET", "/metrics")[2].decode()
            self.assertRegex(metrics, r"sketchface_store_write_failures_total [1-9]")
            # The disk has room again: the next edit is saved, and all is well.
            resource.prlimit(srv.proc.pid, resource.RLIMIT_FSIZE,
                             (resource.RLIM_INFINITY, resource.RLIM_INFINITY))
            a.send_json({"type": "set_fps", "ref": "again", "feature_points": {"8.3": [0.5, 0.5, 0.0]}})
            self.assertEqual(a.recv_json(("ack", "error"))["type"], "ack")
            status, health = http(srv, "GET", "/healthz")
            self.assertEqual((status, health["storage"]["ok"]), (200, True), health)
            a.close()
        finally:
            self.assertEqual(srv.stop(), 0)


class SessionTimeoutsTest(unittest.TestCase):
    """What ends a WebSocket whose client stops taking part: short limits,
    so that each case takes seconds."""

    @classmethod
    def setUpClass(cls):
        cls.data = tempfile.mkdtemp(prefix="sketchface-data-")
        cls.srv = ts.Server("--data", cls.data, "--idle-timeout-ms", "1500",
                            "--write-timeout-ms", "1500", "--max-output-bytes", "65536")

    @classmethod
    def tearDownClass(cls):
        cls.srv.stop()

    def join(self, name="t", rcvbuf=None):
        sid = http(self.srv, "POST", "/v1/sessions", {"character": CHAR})[1]["id"]
        ws = WS(self.srv.http_port, "/v1/sessions/%s/ws?name=%s" % (sid, name), rcvbuf=rcvbuf)
        self.assertEqual(ws.status, 101)
        return sid, ws

    def closed_within(self, ws, seconds):
        """The close code the server sends (or 'eof') within seconds,
        reading without answering pings."""
        ws.sock.settimeout(seconds)
        deadline = time.time() + seconds
        while time.time() < deadline:
            try:
                opcode, payload = ws.read_frame()
            except (EOFError, ConnectionError):
                return "eof"
            except socket.timeout:
                break
            if opcode == 8:
                return struct.unpack("!H", payload[:2])[0]
        return None

    def test_silent_client_times_out_despite_our_pings(self):
        # The server pings a third of the idle timeout apart; its own pings
        # must not count as the client's activity.
        _, ws = self.join()
        ws.recv_state()
        t0 = time.time()
        self.assertEqual(self.closed_within(ws, 6), 1001)
        self.assertLess(time.time() - t0, 4)
        ws.close()

    def test_pong_keeps_a_client(self):
        _, ws = self.join()
        ws.recv_state()
        ws.sock.settimeout(0.5)
        end = time.time() + 3.5  # more than twice the idle timeout
        pings = 0
        while time.time() < end:
            try:
                opcode, payload = ws.read_frame()
            except socket.timeout:
                continue
            self.assertNotEqual(opcode, 8, "closed although it answered every ping")
            if opcode == 9:
                ws.send_frame(10, payload)
                pings += 1
        self.assertGreaterEqual(pings, 3)
        ws.close()

    def test_ignored_close_frame_ends_the_connection(self):
        sid, ws = self.join()
        ws.recv_state()
        self.assertEqual(http(self.srv, "DELETE", "/v1/sessions/" + sid)[0], 204)
        # The client never answers the close frame: the server stops
        # waiting for it after a few seconds.
        code = self.closed_within(ws, 3)
        self.assertEqual(code, 4000)
        self.assertEqual(self.closed_within(ws, 9), "eof")
        ws.close()

    def test_ping_flood_without_reading_is_bounded(self):
        # A client that sends pings and never reads: the pongs must not pile
        # up in the server; it stops reading the client and the write
        # timeout ends it, and the server goes on serving others.
        _, ws = self.join(rcvbuf=4096)
        before = rss_kb(self.srv)
        ping = b"\x89\xfd" + b"\x00" * 4 + b"p" * 125  # masked (key 0), 125 bytes
        ws.sock.settimeout(0.2)
        sent, t0, ended = 0, time.time(), False
        while time.time() - t0 < 8:
            try:
                ws.sock.sendall(ping * 64)
                sent += 64 * len(ping)
            except socket.timeout:
                continue
            except (ConnectionError, BrokenPipeError):
                ended = True
                break
        self.assertTrue(ended, "still accepted after %d bytes of pings" % sent)
        self.assertLess(rss_kb(self.srv) - before, 64 << 10)  # under 64 MiB more
        status, _, _ = ts.request(self.srv.http_port, "GET", "/healthz")
        self.assertEqual(status, 200)
        ws.close()

    def test_name_not_utf8_becomes_a_guest(self):
        _, ws = self.join(name="%FF%FE")
        welcome, _ = ws.recv_state()
        self.assertTrue(welcome["you"]["name"].startswith("guest"), welcome["you"])
        self.assertIn(welcome["you"]["id"], [p["id"] for p in welcome["participants"]])
        ws.close()


def rss_kb(srv):
    with open("/proc/%d/status" % srv.proc.pid) as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


if __name__ == "__main__":
    result = unittest.main(argv=[sys.argv[0], "-v"], exit=False).result
    failed = len(result.failures) + len(result.errors)
    print("%d passed, %d failed" % (result.testsRun - failed, failed))
    sys.exit(1 if failed else 0)
