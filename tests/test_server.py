#!/usr/bin/env python3
"""Integration tests: the real sketchfaced on ephemeral loopback ports.

usage: test_server.py BUILD_DIR CHARACTERS_DIR

Every endpoint and media type, the binary protocol on its own port and in
HTTP bodies, pipelining, concurrency, every error status, slow clients and
SIGTERM draining. Standard library only; Draco replies are decoded with
Draco's own decoder through tests/draco_check.
"""
import atexit
import json
import math
import os
import re
import shutil
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
import unittest

BUILD, CHARACTERS = sys.argv[1], sys.argv[2]
SERVER = os.path.join(BUILD, "server", "sketchfaced")
DRACO_CHECK = os.path.join(BUILD, "tests", "draco_check")
CHAR = "ict-generic"
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "support"))
from morph_basis import Basis, decode_runs  # noqa: E402
from glb_writer import morph_glb  # noqa: E402
from shuffled_face import shuffled_face_glb  # noqa: E402
# Trained models and the servers' data folders live in one temporary folder,
# removed at exit (only the tests' own: never $HOME/.local/share/sketchface).
SCRATCH = tempfile.mkdtemp(prefix="sketchface-test-")
atexit.register(shutil.rmtree, SCRATCH, True)
MODELS = tempfile.mkdtemp(prefix="models-", dir=SCRATCH)


class Server:
    """A sketchfaced process on ports chosen by the kernel."""

    def __init__(self, *args, web=None):
        self.web = web
        cmd = [SERVER, "--listen", "127.0.0.1:0", "--listen-binary", "127.0.0.1:0",
               "--characters", CHARACTERS, "--models", MODELS, "--access-log", "off"]
        if web:
            cmd += ["--web", web]
        # Never the user's data folder: a server the caller gives no --data
        # gets a temporary one of its own.
        if "--data" not in args:
            self.data = tempfile.mkdtemp(prefix="data-", dir=SCRATCH)
            cmd += ["--data", self.data]
        self.proc = subprocess.Popen(cmd + list(args), stderr=subprocess.PIPE, text=True)
        self.log = []
        self.http_port = self.binary_port = None
        deadline = time.time() + 120
        while time.time() < deadline:
            line = self.proc.stderr.readline()
            if not line:
                raise RuntimeError("sketchfaced exited: " + "".join(self.log))
            self.log.append(line)
            m = re.search(r"HTTP on port (\d+)", line)
            if m:
                self.http_port = int(m.group(1))
            m = re.search(r"binary protocol on port (\d+)", line)
            if m:
                self.binary_port = int(m.group(1))
            if "ready" in line:
                break
        threading.Thread(target=self._drain_stderr, daemon=True).start()

    def _drain_stderr(self):
        for line in self.proc.stderr:
            self.log.append(line)

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        return self.proc.wait(timeout=30)


def connect(port, timeout=20):
    s = socket.create_connection(("127.0.0.1", port), timeout=timeout)
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return s


def read_chunked(sock, buf):
    """A chunked body (RFC 9112 §7.1) to its last chunk: (body, rest). A
    body cut before the 0-size chunk raises."""
    body = b""

    def need(n):
        nonlocal buf
        while len(buf) < n:
            chunk = sock.recv(65536)
            if not chunk:
                raise EOFError("connection closed inside a chunked body")
            buf += chunk

    while True:
        while b"\r\n" not in buf:
            need(len(buf) + 1)
        line, buf = buf.split(b"\r\n", 1)
        size = int(line.split(b";")[0], 16)
        need(size + 2)
        if buf[size:size + 2] != b"\r\n":
            raise ValueError("a chunk without its CRLF")
        body += buf[:size]
        buf = buf[size + 2:]
        if size == 0:
            return body, buf


def read_response(sock, buf=b""):
    """One HTTP response from sock: (status, headers, body, rest)."""
    while b"\r\n\r\n" not in buf:
        chunk = sock.recv(65536)
        if not chunk:
            raise EOFError("connection closed before the headers")
        buf += chunk
    head, buf = buf.split(b"\r\n\r\n", 1)
    lines = head.decode("latin-1").split("\r\n")
    status = int(lines[0].split()[1])
    headers = {}
    for line in lines[1:]:
        k, v = line.split(":", 1)
        headers[k.strip().lower()] = v.strip()
    if status == 100:
        return read_response(sock, buf)
    if headers.get("transfer-encoding") == "chunked":
        return (status, headers) + read_chunked(sock, buf)
    n = int(headers.get("content-length", "0"))
    while len(buf) < n:
        chunk = sock.recv(65536)
        if not chunk:
            raise EOFError("connection closed inside the body")
        buf += chunk
    return status, headers, buf[:n], buf[n:]


def request(port, method, path, body=None, headers=None, sock=None):
    """One request (on a fresh connection unless sock is given)."""
    own = sock is None
    sock = sock or connect(port)
    hdrs = {"Host": "127.0.0.1"}
    hdrs.update(headers or {})
    if body is not None:
        hdrs.setdefault("Content-Length", str(len(body)))
    text = "%s %s HTTP/1.1\r\n" % (method, path)
    text += "".join("%s: %s\r\n" % kv for kv in hdrs.items()) + "\r\n"
    sock.sendall(text.encode() + (body or b""))
    status, headers_out, data, _ = read_response(sock)
    if own:
        sock.close()
    return status, headers_out, data


def post_json(port, path, doc, accept=None):
    h = {"Content-Type": "application/json"}
    if accept:
        h["Accept"] = accept
    return request(port, "POST", path, json.dumps(doc).encode(), h)


def read_obj_vertices(path):
    out = []
    with open(path) as f:
        for line in f:
            if line.startswith("v "):
                out.append(tuple(float(x) for x in line.split()[1:4]))
    return out


def raw_vertices(data):
    floats = struct.unpack("<%df" % (len(data) // 4), data)
    return [floats[i:i + 3] for i in range(0, len(floats), 3)]


def max_error(a, b):
    return max(math.dist(p, q) for p, q in zip(a, b))


def features():
    rows = []
    with open(os.path.join(CHARACTERS, CHAR, "features.tsv")) as f:
        next(f)
        for line in f:
            fid, name, group, vertex, sketchable, boundary = line.rstrip("\n").split("\t")
            rows.append((fid, int(vertex), sketchable == "1"))
    return rows


def pose_obj(index):
    folder = os.path.join(CHARACTERS, CHAR, "poses")
    name = sorted(os.listdir(folder))[index]
    return os.path.join(folder, name), name[3:-4]


# ---- binary protocol (proto/PROTOCOL.md), written independently of the C codec ----
MAGIC = b"SKFP"


def frame(ftype, rid, payload=b"", version=1):
    return MAGIC + struct.pack("<BBHII", version, ftype, 0, rid, len(payload)) + payload


def pstr(s):
    b = s.encode()
    return struct.pack("<H", len(b)) + b


def pose_payload(character="", strokes=(), fixed=(), mesh_format=2, view="front"):
    p = pstr(character) + b"\x00" + pstr(view) + bytes([0, mesh_format])
    p += struct.pack("<H", len(strokes))
    for st in strokes:
        p += struct.pack("<I", len(st)) + b"".join(struct.pack("<ff", u, v) for u, v in st)
    p += struct.pack("<H", len(fixed))
    for f, xyz in fixed:
        p += struct.pack("<Hfff", f, *xyz)
    return p


def read_frame(sock, buf=b""):
    while len(buf) < 16:
        chunk = sock.recv(65536)
        if not chunk:
            raise EOFError("closed before a frame header")
        buf += chunk
    magic, version, ftype, flags, rid, n = struct.unpack("<4sBBHII", buf[:16])
    assert magic == MAGIC, magic
    while len(buf) < 16 + n:
        chunk = sock.recv(65536)
        if not chunk:
            raise EOFError("closed inside a frame")
        buf += chunk
    return ftype, rid, buf[16:16 + n], buf[16 + n:]


def parse_error(payload):
    status, = struct.unpack_from("<H", payload, 0)
    n, = struct.unpack_from("<H", payload, 2)
    error = payload[4:4 + n].decode()
    return status, error


def parse_pose_reply(payload):
    at = 0
    component, nf = struct.unpack_from("<HH", payload, at)
    at += 4
    fps = struct.unpack_from("<%df" % (3 * nf), payload, at)
    at += 12 * nf + 16
    ns, = struct.unpack_from("<H", payload, at)
    at += 2
    strokes = []
    for _ in range(ns):
        npts, = struct.unpack_from("<I", payload, at)
        at += 4
        labels = struct.unpack_from("<%dh" % npts, payload, at)
        at += 2 * npts
        nplaced, = struct.unpack_from("<H", payload, at)
        at += 2 + 10 * nplaced
        strokes.append(labels)
    fmt, size = struct.unpack_from("<BI", payload, at)
    at += 5
    return {"component": component, "fps": fps, "strokes": strokes, "mesh_format": fmt,
            "mesh": payload[at:at + size], "trailing": len(payload) - at - size}


VALIDATOR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "gltf_validate.mjs")


def gltf_errors(named):
    """The Khronos validator's report ("" when clean) on {name: GLB bytes}."""
    with tempfile.TemporaryDirectory() as d:
        paths = []
        for name, data in named.items():
            paths.append(os.path.join(d, name + ".glb"))
            with open(paths[-1], "wb") as f:
                f.write(data)
        run = subprocess.run(["node", VALIDATOR] + paths, capture_output=True, text=True)
        return "" if run.returncode == 0 else run.stdout + run.stderr


def ws_upgrade_request(sid, extra=""):
    """A session's WebSocket upgrade request, with extra header lines."""
    return ("GET /v1/sessions/%s/ws HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\n"
            "Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
            "Sec-WebSocket-Version: 13\r\n%s\r\n" % (sid, extra)).encode()


def status_line(sock):
    """The status of the response arriving on sock (0 if it closes first)."""
    line = b""
    while b"\r\n" not in line:
        chunk = sock.recv(4096)
        if not chunk:
            break
        line += chunk
    return int(line.split()[1]) if line else 0


def training_fps(index):
    path, _ = pose_obj(index)
    verts = read_obj_vertices(path)
    return verts, [(fid, verts[v]) for fid, v, _ in features()]


SMILE = json.load(open(os.path.join(os.path.dirname(__file__), "data", "smile_lips.json")))


class ServerTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.web = tempfile.mkdtemp(prefix="sketchface-web-")
        with open(os.path.join(cls.web, "index.html"), "w") as f:
            f.write("<!doctype html><title>sketchface</title>")
        os.mkdir(os.path.join(cls.web, "js"))
        with open(os.path.join(cls.web, "js", "app.js"), "w") as f:
            f.write("export {};\n")
        with open(os.path.join(cls.web, ".secret"), "w") as f:
            f.write("hidden")
        # A folder linked out of the root, and one linked inside it.
        cls.outside = tempfile.mkdtemp(prefix="sketchface-outside-")
        with open(os.path.join(cls.outside, "secret.txt"), "w") as f:
            f.write("outside")
        os.symlink(cls.outside, os.path.join(cls.web, "escape"))
        os.symlink("js", os.path.join(cls.web, "scripts"))
        cls.srv = Server(web=cls.web)
        cls.port = cls.srv.http_port

    @classmethod
    def tearDownClass(cls):
        cls.srv.stop()

    # ---- endpoints and media types ----
    def test_characters(self):
        status, h, body = request(self.port, "GET", "/v1/characters")
        self.assertEqual(status, 200)
        self.assertEqual(h["content-type"], "application/json")
        doc = json.loads(body)
        ids = [c["id"] for c in doc["characters"]]
        self.assertEqual(ids, sorted(ids))
        self.assertIn(CHAR, ids)
        c = doc["characters"][ids.index(CHAR)]
        self.assertEqual(c["vertices"], 9409)
        self.assertEqual(len(c["feature_points"]), 46)
        self.assertEqual(len(c["poses"]), 36)
        fp = c["feature_points"][0]
        self.assertEqual(set(fp), {"id", "name", "group", "sketchable", "boundary"})
        self.assertEqual([f["id"] for f in c["feature_points"]], [f[0] for f in features()])
        status, _, body = request(self.port, "GET", "/v1/characters/" + CHAR)
        self.assertEqual((status, json.loads(body)["id"]), (200, CHAR))

    def test_mesh_media_types(self):
        path, name = pose_obj(5)
        ref = read_obj_vertices(path)
        base = "/v1/characters/%s/mesh?pose=%s" % (CHAR, name)
        status, h, raw = request(self.port, "GET", base, headers={"Accept": "application/octet-stream"})
        self.assertEqual((status, h["content-type"], len(raw)), (200, "application/octet-stream", 9409 * 12))
        self.assertLess(max_error(raw_vertices(raw), ref), 1e-3)
        status, h, obj = request(self.port, "GET", base, headers={"Accept": "model/obj"})
        self.assertEqual((status, h["content-type"]), (200, "model/obj"))
        self.assertEqual(obj.count(b"\nv "), 9409)
        # glTF: plain unless ?gltf=draco asks for the Draco one.
        for query, draco in (("", False), ("&gltf=draco", True), ("&gltf=plain", False)):
            status, h, glb = request(self.port, "GET", base + query, headers={"Accept": "model/gltf-binary"})
            self.assertEqual((status, h["content-type"]), (200, "model/gltf-binary"))
            magic, version, length = struct.unpack_from("<4sII", glb, 0)
            self.assertEqual((magic, version, length), (b"glTF", 2, len(glb)))
            jlen, jtype = struct.unpack_from("<I4s", glb, 12)
            gltf = json.loads(glb[20:20 + jlen])
            self.assertEqual(jtype, b"JSON")
            self.assertEqual("KHR_draco_mesh_compression" in gltf.get("extensionsRequired", []), draco, query)
        status, h, drc = request(self.port, "GET", base)  # Draco is the default
        self.assertEqual((status, h["content-type"]), (200, "application/x-draco"))
        self.assertLess(len(drc), len(raw) / 3)
        status, _, neutral = request(self.port, "GET", "/v1/characters/%s/mesh" % CHAR,
                                     headers={"Accept": "application/octet-stream"})
        self.assertLess(max_error(raw_vertices(neutral), read_obj_vertices(pose_obj(0)[0])), 1e-4)
        self.assertEqual(request(self.port, "GET", base, headers={"Accept": "text/html"})[0], 406)
        self.assertEqual(request(self.port, "GET", "/v1/characters/%s/mesh?pose=nope" % CHAR)[0], 404)
        # HEAD: the same headers, no body.
        sock = connect(self.port)
        sock.sendall(("HEAD %s HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\nGET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"
                      % base).encode())
        buf = b""
        while b"\r\n\r\n" not in buf:
            buf += sock.recv(65536)
        head, rest = buf.split(b"\r\n\r\n", 1)
        self.assertIn(b"Content-Length: %d" % len(drc), head)
        status, _, body, _ = read_response(sock, rest)
        self.assertEqual((status, json.loads(body)["status"]), (200, "ok"))
        sock.close()

    def test_pose_from_all_fps_reconstructs_training_mesh(self):
        for index in (3, 17, 30):
            verts, fps = training_fps(index)
            doc = {"feature_points": {fid: list(xyz) for fid, xyz in fps}}
            status, h, raw = post_json(self.port, "/v1/characters/%s/pose" % CHAR, doc,
                                       "application/octet-stream")
            self.assertEqual(status, 200)
            self.assertLess(max_error(raw_vertices(raw), verts), 1e-3)

    def test_pose_json_reply(self):
        status, h, body = post_json(self.port, "/v1/characters/%s/pose" % CHAR, SMILE,
                                    "application/json")
        self.assertEqual(status, 200)
        doc = json.loads(body)
        self.assertEqual([f["id"] for f in doc["feature_points"]], [f[0] for f in features()])
        self.assertEqual(len(doc["strokes"]), len(SMILE["strokes"]))
        for st, pts in zip(doc["strokes"], SMILE["strokes"]):
            self.assertEqual(len(st["point_labels"]), len(pts))
        sources = {f["source"] for f in doc["feature_points"]}
        self.assertEqual(sources, {"sketched", "completed"})
        self.assertIn("component", doc)
        self.assertEqual(set(doc["timing_ms"]), {"labelling", "completion", "mesh", "encoding"})

    def test_pose_draco_decodes_within_quantisation(self):
        path = "/v1/characters/%s/pose" % CHAR
        status, h, drc = post_json(self.port, path, SMILE)
        self.assertEqual((status, h["content-type"]), (200, "application/x-draco"))
        status, _, raw = post_json(self.port, path, SMILE, "application/octet-stream")
        with tempfile.TemporaryDirectory() as d:
            for name, data in (("m.drc", drc), ("m.raw", raw)):
                with open(os.path.join(d, name), "wb") as f:
                    f.write(data)
            out = subprocess.run([DRACO_CHECK, os.path.join(d, "m.drc"), os.path.join(d, "m.raw")],
                                 capture_output=True, text=True, check=True).stdout
        points, err = int(out.split()[1]), float(out.split()[-1])
        self.assertEqual(points, 9409)
        # 14-bit positions over a ~30 cm box: half a step is ~0.001 cm per axis.
        self.assertLess(err, 0.003)
        for accept, ctype in (("model/obj", "model/obj"), ("model/gltf-binary", "model/gltf-binary"),
                              ("*/*", "application/x-draco")):
            status, h, _ = post_json(self.port, path, SMILE, accept)
            self.assertEqual((status, h["content-type"]), (200, ctype))

    def test_pose_stream_frames(self):
        """?mesh=stream: a point cloud whose point j is point j of the stream
        base (any full Draco mesh of the character) — checked against a full
        Draco reply of the same request (both quantised, 14 bits) and of a
        training pose, whose raw reply gives the exact positions."""
        path = "/v1/characters/%s/pose" % CHAR
        _, _, full = post_json(self.port, path, SMILE)
        status, h, pts = post_json(self.port, path + "?mesh=stream", SMILE)
        self.assertEqual((status, h["content-type"], h["x-sketchface-mesh"]),
                         (200, "application/x-draco", "stream"))
        # Quantised values stored without Draco's entropy coder: 2 bytes per
        # coordinate at 14 bits (56 454) and a small header, half of raw float32.
        self.assertLess(len(pts), 57000)
        mesh = "/v1/characters/%s/mesh?pose=smile" % CHAR
        _, _, smile_full = request(self.port, "GET", mesh)
        status, _, smile_pts = request(self.port, "GET", mesh + "&mesh=stream")
        self.assertEqual(status, 200)
        with tempfile.TemporaryDirectory() as d:
            files = {}
            for name, data in (("full.drc", full), ("pts.drc", pts), ("smile.drc", smile_full),
                               ("smile_pts.drc", smile_pts)):
                files[name] = os.path.join(d, name)
                with open(files[name], "wb") as f:
                    f.write(data)
            for frame, ref in (("pts.drc", "full.drc"), ("smile_pts.drc", "smile.drc")):
                out = subprocess.run([DRACO_CHECK, "--points", files[frame], files[ref]],
                                     capture_output=True, text=True, check=True).stdout
                points, err = int(out.split()[1]), float(out.split()[-1])
                self.assertEqual(points, 9409)
                # Half a step of each grid (~0.001 cm + ~0.0011 cm).
                self.assertLess(err, 0.003, (frame, ref))
        # Refusals: an unknown switch, and stream with a non-Draco type.
        self.assertEqual(post_json(self.port, path + "?mesh=points", SMILE)[0], 400)
        self.assertEqual(post_json(self.port, path + "?mesh=stream", SMILE, "model/obj")[0], 406)
        self.assertEqual(request(self.port, "GET", mesh + "&mesh=stream",
                                 headers={"Accept": "application/octet-stream"})[0], 406)
        self.assertEqual(post_json(self.port, path + "?mesh=full", SMILE)[2][:5], b"DRACO")

    def test_binary_frames_in_http(self):
        verts, fps = training_fps(8)
        index = {fid: i for i, (fid, _, _) in enumerate(features())}
        payload = pose_payload(fixed=[(index[fid], xyz) for fid, xyz in fps])
        status, h, body = request(self.port, "POST", "/v1/characters/%s/pose" % CHAR,
                                  frame(2, 41, payload), {"Content-Type": "application/x-sketchface"})
        self.assertEqual((status, h["content-type"]), (200, "application/x-sketchface"))
        ftype, rid, reply, rest = read_frame(None, body)
        self.assertEqual((ftype, rid, rest), (0x82, 41, b""))
        rep = parse_pose_reply(reply)
        self.assertEqual(rep["trailing"], 0)
        self.assertLess(max_error(raw_vertices(rep["mesh"]), verts), 1e-3)
        # A bad frame in a body: 400 with an error frame.
        status, h, body = request(self.port, "POST", "/v1/characters/%s/pose" % CHAR,
                                  frame(2, 5, payload)[:-3], {"Content-Type": "application/x-sketchface"})
        self.assertEqual(status, 400)
        self.assertEqual(read_frame(None, body)[0], 0xff)

    # ---- the binary port ----
    def test_binary_port(self):
        sock = connect(self.srv.binary_port)
        index = {fid: i for i, (fid, _, _) in enumerate(features())}
        verts, fps = training_fps(12)
        # Pipelined: list, pose, mesh, unknown type, pose of an unknown character.
        sock.sendall(frame(1, 1) +
                     frame(2, 2, pose_payload(CHAR, fixed=[(index[f], x) for f, x in fps])) +
                     frame(3, 3, pstr(CHAR) + pstr("") + b"\x01") +
                     frame(0x42, 4) +
                     frame(2, 5, pose_payload("nobody", strokes=SMILE["strokes"])))
        buf = b""
        replies = []
        for _ in range(5):
            ftype, rid, payload, buf = read_frame(sock, buf)
            replies.append((ftype, rid, payload))
        self.assertEqual([(t, r) for t, r, _ in replies],
                         [(0x81, 1), (0x82, 2), (0x83, 3), (0xff, 4), (0xff, 5)])
        n, = struct.unpack_from("<H", replies[0][2], 0)
        self.assertEqual(n, len([d for d in os.listdir(CHARACTERS)
                                 if os.path.exists(os.path.join(CHARACTERS, d, "features.tsv"))]))
        self.assertLess(max_error(raw_vertices(parse_pose_reply(replies[1][2])["mesh"]), verts), 1e-3)
        self.assertEqual(parse_error(replies[3][2]), (400, "unknown message type"))
        self.assertEqual(parse_error(replies[4][2])[0], 404)
        # Strokes over the binary port give the same labels as over HTTP/JSON.
        sock.sendall(frame(2, 6, pose_payload(CHAR, strokes=SMILE["strokes"], mesh_format=0)))
        ftype, rid, payload, buf = read_frame(sock, buf)
        rep = parse_pose_reply(payload)
        _, _, body = post_json(self.port, "/v1/characters/%s/pose" % CHAR, SMILE, "application/json")
        ids = [f[0] for f in features()]
        json_labels = [[l for l in st["point_labels"]] for st in json.loads(body)["strokes"]]
        self.assertEqual([[ids[i] if i >= 0 else None for i in st] for st in rep["strokes"]],
                         json_labels)
        # A NaN point is refused with an error frame; the connection stays usable.
        sock.sendall(frame(2, 7, pose_payload(CHAR, strokes=[[(float("nan"), 0.0), (1.0, 1.0)]])))
        ftype, rid, payload, buf = read_frame(sock, buf)
        self.assertEqual((ftype, rid, parse_error(payload)[0]), (0xff, 7, 400))
        sock.sendall(frame(1, 8))
        ftype, rid, payload, buf = read_frame(sock, buf)
        self.assertEqual((ftype, rid), (0x81, 8))
        # Pose stream frames (mesh_format 3) for a pose and a mesh request.
        sock.sendall(frame(2, 9, pose_payload(CHAR, strokes=SMILE["strokes"], mesh_format=3)) +
                     frame(3, 10, pstr(CHAR) + pstr("smile") + b"\x03"))
        ftype, rid, payload, buf = read_frame(sock, buf)
        rep = parse_pose_reply(payload)
        self.assertEqual((ftype, rid, rep["mesh_format"], rep["trailing"]), (0x82, 9, 3, 0))
        self.assertEqual(rep["mesh"][:5], b"DRACO")
        ftype, rid, payload, buf = read_frame(sock, buf)
        self.assertEqual((ftype, rid, payload[0]), (0x83, 10, 3))
        sock.close()

    def test_binary_framing_errors_close(self):
        for data, status in ((b"HTTP/1.1 GET /\r\n\r\n", 400),                 # bad magic
                             (frame(1, 9, version=9), 400),                    # unknown version
                             (MAGIC + struct.pack("<BBHII", 1, 2, 0, 3, 1 << 30), 413)):  # oversize
            sock = connect(self.srv.binary_port)
            sock.sendall(data)
            ftype, rid, payload, rest = read_frame(sock)
            self.assertEqual((ftype, parse_error(payload)[0]), (0xff, status))
            self.assertEqual(sock.recv(100), b"")  # closed after the error
            sock.close()
        # A truncated frame followed by the peer closing: no reply, no crash.
        sock = connect(self.srv.binary_port)
        sock.sendall(frame(2, 1, pose_payload(CHAR, strokes=SMILE["strokes"]))[:40])
        sock.shutdown(socket.SHUT_WR)
        self.assertEqual(sock.recv(100), b"")
        sock.close()
        self.assertEqual(request(self.port, "GET", "/healthz")[0], 200)

    # ---- connections ----
    def test_http_pipelining_and_keep_alive(self):
        sock = connect(self.port)
        body = json.dumps(SMILE).encode()
        pose = ("POST /v1/characters/%s/pose HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                "Accept: application/json\r\nContent-Length: %d\r\n\r\n" % (CHAR, len(body))).encode() + body
        sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n" + pose +
                     b"GET /v1/characters/nobody HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n" + pose +
                     b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
        rest = b""
        statuses = []
        for _ in range(5):
            status, h, data, rest = read_response(sock, rest)
            statuses.append(status)
        self.assertEqual(statuses, [200, 200, 404, 200, 200])
        self.assertEqual(h["connection"], "close")
        self.assertEqual(sock.recv(100), b"")
        sock.close()

    def test_concurrent_clients(self):
        results, errors = [], []

        def client(k):
            try:
                sock = connect(self.port)
                for _ in range(4):
                    status, _, _ = request(self.port, "POST", "/v1/characters/%s/pose" % CHAR,
                                           json.dumps(SMILE).encode(),
                                           {"Content-Type": "application/json"}, sock=sock)
                    results.append(status)
                sock.close()
            except Exception as e:  # noqa: BLE001 - reported below
                errors.append(repr(e))

        threads = [threading.Thread(target=client, args=(k,)) for k in range(8)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        self.assertEqual(errors, [])
        self.assertEqual(results, [200] * 32)

    def test_stalled_client_does_not_block_others(self):
        stalled = connect(self.port)
        stalled.sendall(b"POST /v1/characters/%s/pose HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: "
                        b"application/json\r\nContent-Length: 500\r\n\r\n{\"strokes\":" % CHAR.encode())
        t0 = time.time()
        for _ in range(5):
            self.assertEqual(post_json(self.port, "/v1/characters/%s/pose" % CHAR, SMILE)[0], 200)
        self.assertLess(time.time() - t0, 5)
        stalled.close()

    # ---- local control (issue 17) ----
    def test_rest_keep_base_pins(self):
        pose = "/v1/characters/%s/pose" % CHAR

        def fps(doc):
            got = post_json(self.port, pose, doc, "application/json")
            self.assertEqual(got[0], 200, got[2][:300])
            return {fp["id"]: fp["xyz"] for fp in json.loads(got[2])["feature_points"]}

        brow = {"4.6": [-5.4, 4.9, 8.9]}  # the right brow's outer end, raised
        keep = fps({"base": "smile", "feature_points": brow})  # keep: the default with a base
        other = fps({"base": "smile", "feature_points": {"4.5": [5.4, 4.9, 8.9]}})
        infer = fps({"rest": "infer", "feature_points": brow})
        # The mouth (lip corners 8.3, 8.4) is the smile's in both keep edits,
        # bit for bit; the whole-expression reading changes it.
        for lip in ("8.3", "8.4"):
            self.assertEqual(keep[lip], other[lip])
            self.assertNotEqual(keep[lip], infer[lip])
        self.assertEqual(keep["4.5"], fps({"base": "smile", "feature_points": {"8.4": keep["8.4"]}})["4.5"])
        # A pin holds an FP of the region edited where the base has it.
        pinned = fps({"base": "smile", "pins": ["4.4"], "feature_points": brow})
        smile_brow = fps({"base": "smile", "feature_points": {"4.5": [5.4, 4.9, 8.9]}})["4.4"]
        for a, b in zip(pinned["4.4"], smile_brow):
            self.assertAlmostEqual(a, b, delta=0.01)
        for doc, needle in (({"rest": "still", "feature_points": {"4.6": [0, 0, 0]}}, "\"rest\" must be"),
                            ({"base": "grin", "feature_points": {"4.6": [0, 0, 0]}}, "no pose named"),
                            ({"base": "smile", "pins": ["jaw"], "feature_points": {"4.6": [0, 0, 0]}},
                             "neither an FP id nor a region"),
                            ({"pins": ["4.4"], "feature_points": {"4.6": [0, 0, 0]}}, "need \"rest\": \"keep\""),
                            ({"base": {"4.6": [0, 0, 0]}, "feature_points": {"4.6": [0, 0, 0]}},
                             "\"base\" lacks feature point")):
            got_err = post_json(self.port, pose, doc)
            self.assertError(got_err, 400)
            self.assertIn(needle, json.loads(got_err[2])["detail"])

    def test_binary_rest_keep_base_pins(self):
        # Version 2 of the binary protocol carries "rest", "base" and "pins"
        # (PROTOCOL.md, POSE): the same poses as the JSON requests.
        pose = "/v1/characters/%s/pose" % CHAR
        ids = [f[0] for f in features()]
        index = {fid: i for i, fid in enumerate(ids)}

        def json_fps(doc):
            got = post_json(self.port, pose, doc, "application/json")
            self.assertEqual(got[0], 200, got[2][:300])
            out = {fp["id"]: fp["xyz"] for fp in json.loads(got[2])["feature_points"]}
            return [out[fid] for fid in ids]

        def local(rest=0, base=None, pins=(), regions=()):
            p = bytes([rest])
            if base is None:
                p += b"\x00"
            elif isinstance(base, str):
                p += b"\x01" + pstr(base)
            else:
                p += b"\x02" + struct.pack("<H", len(base))
                p += b"".join(struct.pack("<fff", *xyz) for xyz in base)
            p += struct.pack("<H", len(pins)) + b"".join(struct.pack("<H", i) for i in pins)
            return p + struct.pack("<H", len(regions)) + b"".join(pstr(r) for r in regions)

        def fixed(doc):
            return [(index[fid], xyz) for fid, xyz in doc.items()]

        def close_to(got, want):
            self.assertEqual(len(got), 3 * len(want))
            for i, xyz in enumerate(want):
                for k in range(3):
                    self.assertAlmostEqual(got[3 * i + k], xyz[k], delta=2e-4,
                                           msg="FP %s" % ids[i])

        brow = {"4.6": [-5.4, 4.9, 8.9]}
        sock = connect(self.srv.binary_port)
        buf = b""

        def binary(rid, payload, version=2):
            nonlocal buf
            sock.sendall(frame(2, rid, payload, version=version))
            ftype, got_rid, reply, buf = read_frame(sock, buf)
            self.assertEqual(got_rid, rid)
            return ftype, reply

        # A keep edit of a training pose by name, with a pin: over the binary port.
        want = json_fps({"rest": "keep", "base": "smile", "pins": ["4.4"], "feature_points": brow})
        ftype, reply = binary(1, pose_payload(CHAR, fixed=fixed(brow), mesh_format=0) +
                              local(2, "smile", [index["4.4"]]))
        self.assertEqual(ftype, 0x82, reply[:80])
        rep = parse_pose_reply(reply)
        self.assertEqual((rep["mesh_format"], rep["trailing"]), (0, 0))
        close_to(rep["fps"], want)
        # The base as every FP, the default rest (keep with a base) and a region
        # pin, in an HTTP body: as the same JSON request.
        base = want
        other = {"4.5": [5.4, 4.9, 8.9]}
        want = json_fps({"base": {fid: xyz for fid, xyz in zip(ids, base)}, "pins": ["mouth"],
                         "feature_points": other})
        status, h, body = request(self.port, "POST", pose,
                                  frame(2, 2, pose_payload(fixed=fixed(other), mesh_format=0) +
                                        local(0, base, regions=["mouth"]), version=2),
                                  {"Content-Type": "application/x-sketchface"})
        self.assertEqual(status, 200, body[:200])
        ftype, rid, reply, rest = read_frame(None, body)
        self.assertEqual((ftype, rid, rest), (0x82, 2, b""))
        close_to(parse_pose_reply(reply)["fps"], want)
        # An old client's frame (version 1) still poses, inferring the rest, as
        # JSON without a base does.
        want = json_fps({"feature_points": brow})
        ftype, reply = binary(3, pose_payload(CHAR, fixed=fixed(brow), mesh_format=0), version=1)
        self.assertEqual(ftype, 0x82)
        close_to(parse_pose_reply(reply)["fps"], want)
        # Refusals: an error frame with 400 and what is wrong.
        n = len(ids)
        for rid, (ext, version, error, needle) in enumerate((
                (local(2, "grin"), 2, "bad pose request", 'base: no pose named "grin"'),
                (local(2, "smile", [n]), 2, "bad pose request",
                 "pins: feature point index %d is out of range (0-%d)" % (n, n - 1)),
                (local(1, "smile", [0]), 2, "bad pose request", "they need rest keep (2)"),
                (local(0, None, [0]), 2, "bad pose request", "they need rest keep (2)"),
                (local(2, None, regions=["jaw"]), 2, "bad pose request", 'pins: "jaw" is not a region'),
                (local(2, base[:3]), 2, "bad pose request", "a base gives every FP"),
                (local(3), 2, "malformed pose request", "out of range"),
                (local(2, "smile"), 1, "malformed pose request", "bytes left after the last field"),
                (b"", 2, "malformed pose request", "payload ends inside a field")), start=10):
            ftype, reply = binary(rid, pose_payload(CHAR, fixed=fixed(brow), mesh_format=0) + ext,
                                  version=version)
            self.assertEqual(ftype, 0xff)
            status, got_error = parse_error(reply)
            at = 4 + len(got_error.encode())
            dn, = struct.unpack_from("<H", reply, at)
            detail = reply[at + 2:at + 2 + dn].decode()
            self.assertEqual((status, got_error), (400, error), detail)
            self.assertIn(needle, detail)
        # The connection is still good.
        sock.sendall(frame(1, 99))
        self.assertEqual(read_frame(sock, buf)[:2], (0x81, 99))
        sock.close()

    def test_stroke_near_no_feature(self):
        """2 cm below the right eye: refused, naming the nearest feature."""
        pose = "/v1/characters/%s/pose" % CHAR
        with open(os.path.join(CHARACTERS, CHAR, "features.tsv")) as f:
            vertex = next(int(row.split("\t")[3]) for row in f if row.startswith("3.4\t"))
        eye = read_obj_vertices(os.path.join(CHARACTERS, CHAR, "poses", "00_neutral.obj"))[vertex]
        stroke = [[eye[0] - 1 + 0.25 * i, eye[1] - 2] for i in range(9)]
        got = post_json(self.port, pose, {"strokes": [stroke]})
        self.assertError(got, 400)
        detail = json.loads(got[2])["detail"]
        m = re.search(r"near no feature: the nearest, eye_r, is ([0-9.]+) cm", detail)
        self.assertTrue(m and 1.5 <= float(m.group(1)) <= 2.5, detail)
        loose = Server("--stroke-reach", "0")
        try:
            self.assertEqual(post_json(loose.http_port, pose, {"strokes": [stroke]})[0], 200)
        finally:
            loose.stop()

    def test_stroke_alternatives_and_forced_labels(self):
        """Each stroke lists its ranked readings, the chosen first; forcing
        another changes that stroke's labels; a reading the character lacks
        is refused, naming the stroke (issue 17)."""
        pose = "/v1/characters/%s/pose" % CHAR
        status, _, body = post_json(self.port, pose, SMILE, "application/json")
        self.assertEqual(status, 200)
        strokes = json.loads(body)["strokes"]
        for st in strokes:
            alts = st["alternatives"]
            self.assertTrue(1 <= len(alts) <= 5, alts)
            self.assertEqual(alts[0]["group"], st["group"])
            self.assertEqual(alts[0]["score"], 0)
            self.assertEqual(set(alts[0]), {"group", "first", "last", "score"})
            scores = [a["score"] for a in alts[1:]]
            self.assertEqual(scores, sorted(scores))
            self.assertEqual({st["point_labels"][0], st["point_labels"][-1]},
                             {alts[0]["first"], alts[0]["last"]})
        self.assertGreater(len(strokes[0]["alternatives"]), 1)
        other = strokes[0]["alternatives"][1]
        labels = [{k: other[k] for k in ("group", "first", "last")}] + [None] * (len(strokes) - 1)
        status, _, body = post_json(self.port, pose, dict(SMILE, labels=labels), "application/json")
        self.assertEqual(status, 200, body[:200])
        forced = json.loads(body)["strokes"]
        self.assertEqual(forced[0]["group"], other["group"])
        self.assertEqual({k: forced[0]["alternatives"][0][k] for k in ("group", "first", "last")},
                         labels[0])
        self.assertNotEqual(forced[0]["point_labels"], strokes[0]["point_labels"])
        bad = [{"group": "lips_outer", "first": "4.1", "last": "8.3"}] + [None] * (len(strokes) - 1)
        got = post_json(self.port, pose, dict(SMILE, labels=bad))
        self.assertError(got, 400)
        self.assertIn("stroke 0: forced reading: FP 4.1 is not of group lips_outer",
                      json.loads(got[2])["detail"])
        got = post_json(self.port, pose, dict(SMILE, labels=[None]))
        self.assertError(got, 400)
        self.assertIn("\"labels\" has 1 entries for %d strokes" % len(strokes),
                      json.loads(got[2])["detail"])

    # ---- errors ----
    def assertError(self, got, status):
        self.assertEqual(got[0], status, got[2][:200])
        doc = json.loads(got[2])
        self.assertEqual(set(doc), {"error", "detail"})
        self.assertEqual(got[1]["content-type"], "application/json")

    def test_error_statuses(self):
        pose = "/v1/characters/%s/pose" % CHAR
        js = {"Content-Type": "application/json"}
        self.assertError(request(self.port, "POST", pose, b"{not json", js), 400)
        self.assertError(request(self.port, "POST", pose, b'{"strokes":[[]]}', js), 400)
        self.assertError(request(self.port, "POST", pose, b'{"strokes":[[[NaN,1]]]}', js), 400)
        self.assertError(request(self.port, "POST", pose, b'{"strokes":[[[1e999,1],[2,2]]]}', js), 400)
        self.assertError(request(self.port, "POST", pose, b'{"feature_points":{"99.9":[0,0,0]}}', js), 400)
        self.assertError(request(self.port, "POST", pose, b'{"view":{"right":[1,0,0],"up":[1,0,0]},'
                                 b'"strokes":[[[0,0],[1,1]]]}', js), 400)
        far = {"strokes": [[[100 + i, 100] for i in range(10)]]}
        self.assertError(post_json(self.port, pose, far), 400)
        huge = {"strokes": [[[0.001 * i, 0] for i in range(100000)]]}
        self.assertIn(post_json(self.port, pose, huge)[0], (400, 413))
        self.assertError(request(self.port, "GET", "/v1/characters/nobody"), 404)
        self.assertError(request(self.port, "POST", "/v1/characters/nobody/pose", b"{}", js), 404)
        self.assertError(request(self.port, "GET", "/v1/nothing"), 404)
        got = request(self.port, "DELETE", "/v1/characters")
        self.assertError(got, 405)
        self.assertEqual(got[1]["allow"], "GET, HEAD, POST")
        self.assertError(request(self.port, "GET", pose), 405)
        self.assertError(request(self.port, "POST", pose, b"a=b",
                                 {"Content-Type": "application/x-www-form-urlencoded"}), 415)
        self.assertError(post_json(self.port, pose, SMILE, "text/html"), 406)
        sock = connect(self.port)  # POST without a length: 411
        sock.sendall(("POST %s HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n\r\n" % pose).encode())
        self.assertError(read_response(sock)[:3], 411)
        sock.close()
        sock = connect(self.port)  # an announced body over the limit: 413 before it is sent
        sock.sendall(("POST %s HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                      "Content-Length: 999999999\r\n\r\n" % pose).encode() + b"x" * 100000)
        self.assertError(read_response(sock)[:3], 413)
        sock.close()
        sock = connect(self.port)  # a chunked body over the limit: 413
        sock.sendall(("POST %s HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                      "Transfer-Encoding: chunked\r\n\r\n" % pose).encode())
        try:
            for _ in range(40):
                sock.sendall(b"10000\r\n" + b" " * 0x10000 + b"\r\n")
        except (BrokenPipeError, ConnectionResetError):
            pass
        self.assertError(read_response(sock)[:3], 413)
        sock.close()
        self.assertError(request(self.port, "GET", "/", headers={"X-Big": "a" * 20000}), 431)
        sock = connect(self.port)
        sock.sendall(b"BREW /pot HTCPCP/1.0\r\n\r\n")
        self.assertError(read_response(sock)[:3], 400)
        sock.close()
        self.assertEqual(request(self.port, "GET", "/healthz")[0], 200)

    def test_static_files_and_traversal(self):
        status, h, body = request(self.port, "GET", "/")
        self.assertEqual((status, h["content-type"]), (200, "text/html; charset=utf-8"))
        self.assertIn(b"sketchface", body)
        status, h, _ = request(self.port, "GET", "/js/app.js")
        self.assertEqual((status, h["content-type"]), (200, "text/javascript; charset=utf-8"))
        for bad in ("/../etc/passwd", "/%2e%2e/%2e%2e/etc/passwd", "/js/..%2f..%2fetc%2fpasswd",
                    "/.secret", "/js/", "//etc/passwd", "/index.html%00.js", "/js/%2e/app.js",
                    "/nope.html", "/escape/secret.txt"):
            self.assertEqual(request(self.port, "GET", bad)[0], 404, bad)
        # A folder linked inside the root is followed; out of it, never.
        self.assertEqual(request(self.port, "GET", "/scripts/app.js")[0], 200)

    def test_plain_gltf_for_pipelines(self):
        # ?gltf=plain: no extension, metres at the node, read by real tools.
        status, h, body = request(self.port, "GET", "/v1/characters/%s/mesh?pose=smile&gltf=plain" % CHAR,
                                  headers={"Accept": "model/gltf-binary"})
        self.assertEqual((status, h["content-type"]), (200, "model/gltf-binary"))
        n, = struct.unpack_from("<I", body, 12)
        doc = json.loads(body[20:20 + n])
        self.assertNotIn("extensionsRequired", doc)
        self.assertEqual(doc["nodes"][0]["scale"], [0.01, 0.01, 0.01])
        self.assertEqual([a["count"] for a in doc["accessors"][:2]], [9409, 9409])
        self.assertIn("NORMAL", doc["meshes"][0]["primitives"][0]["attributes"])
        raw = request(self.port, "GET", "/v1/characters/%s/mesh?pose=smile" % CHAR,
                      headers={"Accept": "application/octet-stream"})[2]
        bin_at = 20 + n + 8
        self.assertEqual(body[bin_at:bin_at + len(raw)], raw, "the positions are the raw reply's")
        status, _, posed = request(self.port, "POST", "/v1/characters/%s/pose?gltf=plain" % CHAR,
                                   json.dumps(SMILE).encode(),
                                   {"Content-Type": "application/json", "Accept": "model/gltf-binary"})
        self.assertEqual(status, 200)
        self.assertEqual(request(self.port, "GET", "/v1/characters/%s/mesh?gltf=zip" % CHAR,
                                 headers={"Accept": "model/gltf-binary"})[0], 400)
        draco_glb = request(self.port, "GET", "/v1/characters/%s/mesh?pose=smile&gltf=draco" % CHAR,
                            headers={"Accept": "model/gltf-binary"})[2]
        self.assertEqual(request(self.port, "GET", "/v1/characters/%s/mesh?pose=smile" % CHAR,
                                 headers={"Accept": "model/gltf-binary"})[2], body, "plain is the default")
        self.assertEqual(gltf_errors({"plain": body, "posed": posed, "draco": draco_glb}), "")
        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "pose.glb")
            with open(path, "wb") as f:
                f.write(posed)
            self.assertTrue(shutil.which("assimp") and shutil.which("gltfpack"),
                            "assimp-utils and gltfpack (deploy/install-deps.sh)")
            info = subprocess.run(["assimp", "info", path], capture_output=True, text=True).stdout
            self.assertRegex(info, r"Vertices:\s+9409")
            self.assertRegex(info, r"Faces:\s+18460")
            lo = [float(x) for x in re.search(r"Minimum point\s+\(([^)]*)\)", info).group(1).split()]
            self.assertLess(max(abs(x) for x in lo), 0.5, "life size in metres")
            packed = os.path.join(d, "packed.glb")
            run = subprocess.run(["gltfpack", "-i", path, "-o", packed], capture_output=True, text=True)
            self.assertEqual(run.returncode, 0, run.stderr)
            self.assertGreater(os.path.getsize(packed), 1000)

    def test_morph_weights_replies(self):
        # basis.glb once; then each pose is its weights, and neutral + Σ w·target
        # is the raw mesh reply within 1e-3 cm, by every transport.
        status, h, doc = request(self.port, "GET", "/v1/characters/%s" % CHAR)
        info = json.loads(doc)["basis"]
        status, h, glb = request(self.port, "GET", info["url"])
        self.assertEqual((status, h["content-type"]), (200, "model/gltf-binary"))
        self.assertEqual(h["etag"], '"%s"' % info["tag"])
        self.assertIn("immutable", h["cache-control"])
        b = Basis(glb)
        self.assertEqual((b.tag, len(b.targets)), (info["tag"], info["targets"]))
        self.assertEqual(b.doc["nodes"][0]["scale"], [0.01, 0.01, 0.01])
        self.assertEqual(b.blocks[0]["name"], "global")
        self.assertEqual(len(b.extras["targetNames"]), len(b.targets))
        self.assertEqual(request(self.port, "GET", "/v1/characters/%s/basis.glb" % CHAR,
                                 headers={"If-None-Match": h["etag"]})[0], 304)
        self.assertEqual(request(self.port, "GET", "/v1/characters/%s/basis.glb?basis=0badf00d" % CHAR)[0], 404)
        # The compressed variant: its own ETag, meshopt and quantisation required,
        # under half the bytes (the browser decodes it: tests/browser).
        status, hc, packed = request(self.port, "GET", info["url"] + "&compress=meshopt")
        self.assertEqual((status, hc["etag"]), (200, '"%s-meshopt"' % info["tag"]))
        n_json, = struct.unpack_from("<I", packed, 12)
        doc_c = json.loads(packed[20:20 + n_json])
        self.assertEqual(doc_c["extensionsRequired"], ["EXT_meshopt_compression", "KHR_mesh_quantization"])
        self.assertEqual(len(doc_c["meshes"][0]["extras"]["sketchface"]["targetScales"]), info["targets"])
        self.assertLess(len(packed), len(glb) / 2)
        self.assertEqual(gltf_errors({"basis": glb, "basis_meshopt": packed}), "")
        self.assertEqual(request(self.port, "GET", info["url"] + "&compress=zip")[0], 400)
        n = len(b.targets)
        raw_h = {"Content-Type": "application/json", "Accept": "application/octet-stream"}
        keep = {"view": SMILE["view"], "strokes": SMILE["strokes"][:1], "base": "jaw_open"}
        for body in (SMILE, keep):
            data = json.dumps(body).encode()
            raw = raw_vertices(request(self.port, "POST", "/v1/characters/%s/pose" % CHAR, data, raw_h)[2])
            status, h, w = request(self.port, "POST", "/v1/characters/%s/pose?mesh=weights" % CHAR, data,
                                   {"Content-Type": "application/json"})
            self.assertEqual((status, h["content-type"], len(w)), (200, "application/octet-stream", 4 * n))
            self.assertEqual((h["x-sketchface-mesh"], h["x-sketchface-basis"]), ("weights", b.tag))
            weights = struct.unpack("<%df" % n, w)
            self.assertLess(b.error(weights, raw), 1e-3)
            doc = json.loads(request(self.port, "POST", "/v1/characters/%s/pose?mesh=weights" % CHAR, data,
                                     {"Content-Type": "application/json", "Accept": "application/json"})[2])
            self.assertEqual(doc["morph_weights"]["basis"], b.tag)
            values = doc["morph_weights"]["values"]  # JSON numbers at 7 digits
            self.assertEqual(len(values), n)
            self.assertLess(max(abs(x - y) for x, y in zip(values, weights)), 1e-5)
        # The binary protocol: mesh format 4, one run per block that moves.
        fixed = [(i, xyz) for i, (_, xyz) in enumerate(training_fps(19)[1])]
        status, h, body = request(self.port, "POST", "/v1/characters/%s/pose" % CHAR,
                                  frame(0x02, 7, pose_payload(CHAR, fixed=fixed, mesh_format=4)),
                                  {"Content-Type": "application/x-sketchface"})
        self.assertEqual((status, body[5]), (200, 0x82))
        rep = parse_pose_reply(body[16:])
        self.assertEqual(rep["mesh_format"], 4)
        tag, weights = decode_runs(rep["mesh"], n)
        self.assertEqual(tag, b.tag)
        self.assertLess(len(rep["mesh"]), 400, "a global-map pose is its global block alone")
        verts = training_fps(19)[0]
        self.assertLess(b.error(weights, verts), 1e-3)
        # Training poses by the mesh route too; the neutral is all zeros.
        status, h, w = request(self.port, "GET", "/v1/characters/%s/mesh?mesh=weights" % CHAR)
        self.assertEqual((status, len(w)), (200, 4 * n))
        self.assertEqual(set(struct.unpack("<%df" % n, w)), {0.0})
        # Refusals: another type, rig weights with it.
        self.assertEqual(request(self.port, "POST", "/v1/characters/%s/pose?mesh=weights" % CHAR,
                                 json.dumps(SMILE).encode(),
                                 {"Content-Type": "application/json", "Accept": "model/obj"})[0], 406)
        self.assertEqual(request(self.port, "POST", "/v1/characters/%s/pose?mesh=weights&weights=rig" % CHAR,
                                 json.dumps(SMILE).encode(),
                                 {"Content-Type": "application/json", "Accept": "application/json"})[0], 400)

    def test_rig_weights(self):
        # A training pose from its FPs: its own target at 1, the others near 0.
        verts, fps = training_fps(1)
        status, h, body = request(self.port, "POST", "/v1/characters/%s/pose?weights=rig" % CHAR,
                                  json.dumps({"feature_points": dict(fps)}).encode(),
                                  {"Content-Type": "application/json", "Accept": "application/json"})
        self.assertEqual(status, 200)
        doc = json.loads(body)
        w = doc["rig_weights"]
        self.assertEqual(len(w), 35)
        top = max(w, key=w.get)
        self.assertEqual(top, pose_obj(1)[1])
        self.assertAlmostEqual(w[top], 1.0, delta=0.02)
        self.assertTrue(all(0.0 <= x <= 1.0 for x in w.values()))
        self.assertLess(sum(x for k, x in w.items() if k != top), 0.05)
        self.assertLess(doc["rig_residual_cm"], 0.01)
        # In the binary protocol: the request's header flag SFP_FLAG_RIG_WEIGHTS
        # (1) gives a version-2 POSE_REPLY with them after the (here absent) mesh.
        order = [f["id"] for f in json.loads(request(self.port, "GET", "/v1/characters/" + CHAR)[2])["feature_points"]]
        given = [(order.index(k), xyz) for k, xyz in fps]
        body = MAGIC + struct.pack("<BBHII", 1, 2, 1, 7, 0)
        payload = pose_payload(fixed=given, mesh_format=0)
        body = body[:12] + struct.pack("<I", len(payload)) + payload
        status, h, reply = request(self.port, "POST", "/v1/characters/%s/pose" % CHAR, body,
                                   {"Content-Type": "application/x-sketchface"})
        self.assertEqual(status, 200)
        version, ftype = reply[4], reply[5]
        self.assertEqual((version, ftype), (2, 0x82))
        rep = parse_pose_reply(reply[16:])
        self.assertEqual((rep["mesh_format"], len(rep["mesh"]), rep["trailing"]), (0, 0, 2 + 4 * 35 + 4))
        tail = reply[len(reply) - rep["trailing"]:]
        n_rig, = struct.unpack_from("<H", tail)
        bw = struct.unpack_from("<%df" % n_rig, tail, 2)
        residual, = struct.unpack_from("<f", tail, 2 + 4 * n_rig)
        names = json.loads(request(self.port, "GET", "/v1/characters/" + CHAR)[2])["poses"][1:]
        self.assertEqual(n_rig, 35)
        self.assertLess(max(abs(bw[i] - w[names[i]]) for i in range(35)), 1e-5)
        self.assertLess(residual, 0.01)
        # Not with morph weights as the mesh (they are another basis's).
        payload = pose_payload(fixed=given, mesh_format=4)
        body = MAGIC + struct.pack("<BBHII", 1, 2, 1, 8, len(payload)) + payload
        status, h, reply = request(self.port, "POST", "/v1/characters/%s/pose" % CHAR, body,
                                   {"Content-Type": "application/x-sketchface"})
        self.assertEqual((status, reply[5]), (400, 0xff))
        self.assertIn(b"mesh_format 0 to 3", reply)
        # Only with a JSON reply, and only "rig".
        for q, accept in (("weights=rig", "application/x-draco"), ("weights=all", "application/json")):
            status = request(self.port, "POST", "/v1/characters/%s/pose?%s" % (CHAR, q),
                             json.dumps(SMILE).encode(),
                             {"Content-Type": "application/json", "Accept": accept})[0]
            self.assertEqual(status, 400, q)

    def test_animation_on_the_rigs_targets(self):
        # ?targets=rig: one morph target per example pose, named as the pose,
        # and per frame the rig's weights of the frame's mesh.
        keys = {"keyframes": [{"time": 0, "pose": "smile"}, {"time": 1, "pose": "jaw_open"}]}
        status, h, glb = request(self.port, "POST", "/v1/characters/%s/animate?targets=rig&fps=4" % CHAR,
                                 json.dumps(keys).encode(), {"Content-Type": "application/json"})
        self.assertEqual((status, glb[:4]), (200, b"glTF"))
        self.assertLess(float(h["x-sketchface-rig-residual-cm"]), 0.01)
        plain_anim = request(self.port, "POST", "/v1/characters/%s/animate?fps=4" % CHAR,
                             json.dumps(keys).encode(), {"Content-Type": "application/json"})[2]
        self.assertEqual(gltf_errors({"rig": glb, "keyframes": plain_anim}), "")
        b = Basis(glb)  # a glTF reader: the targets and the animation's accessors
        names = b.extras["targetNames"]
        self.assertEqual(len(names), 35)
        self.assertIn("smile", names)
        out = b.doc["animations"][0]["samplers"][0]["output"]
        a = b.doc["accessors"][out]
        w = b.view(a["bufferView"], "f", a["count"])
        frames = [w[i:i + 35] for i in range(0, len(w), 35)]
        self.assertEqual(len(frames), 5)
        for frame, pose in ((frames[0], "smile"), (frames[-1], "jaw_open")):
            i = names.index(pose)
            self.assertAlmostEqual(frame[i], 1.0, delta=0.02)
            self.assertLess(sum(x for j, x in enumerate(frame) if j != i), 0.05)
            self.assertTrue(all(0.0 <= x <= 1.0 for x in frame))
        self.assertEqual(request(self.port, "POST", "/v1/characters/%s/animate?targets=rig" % CHAR,
                                 json.dumps(keys).encode(),
                                 {"Content-Type": "application/json", "Accept": "application/json"})[0], 400)

    def test_strict_request_heads(self):
        # RFC 9112: exactly one Host in HTTP/1.1; field names are tokens.
        for head in (b"GET /healthz HTTP/1.1\r\n\r\n",
                     b"GET /healthz HTTP/1.1\r\nHost: a\r\nHost: b\r\n\r\n",
                     b"GET /healthz HTTP/1.1\r\nHost: a\r\nBad Name: x\r\n\r\n"):
            sock = connect(self.port)
            sock.sendall(head)
            status, _, body, _ = read_response(sock)
            sock.close()
            self.assertEqual(status, 400, head)
        sock = connect(self.port)
        sock.sendall(b"GET /healthz HTTP/1.0\r\n\r\n")  # HTTP/1.0 may leave it out
        self.assertEqual(read_response(sock)[0], 200)
        sock.close()

    def test_strict_framing(self):
        # RFC 9112 framing the lenient parser would let through: each is
        # refused at once (no 408 wait), naming what is wrong.
        pose = b"POST /v1/characters/%s/pose HTTP/1.1\r\nHost: 127.0.0.1\r\n" % CHAR.encode()
        chunked = pose + b"Content-Type: application/json\r\nTransfer-Encoding: chunked\r\n\r\n"
        body = json.dumps(SMILE).encode()
        cases = [
            (b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\nX-A: one\r\n two\r\n\r\n", 400, "obs-fold"),
            (pose + b"Content-Length: 2\r\n\t0\r\n\r\n{}", 400, "obs-fold"),
            (chunked + b"2;ext\nxx\r\n{}\r\n0\r\n\r\n", 400, "bare LF"),
            (chunked + b"80000000\r\n{}", 413, "body limit"),
            (chunked + b"1FFFFFFFFFFFFFFFFF\r\n{}", 400, "16 hex digits"),
            (chunked + b"2\r\n{}XY0\r\n\r\n", 400, "CRLF"),
            (chunked + b";x\r\n", 400, "size"),
            (chunked + b"2;a=\x01\r\n{}\r\n0\r\n\r\n", 400, "character"),
            (chunked + b"0\r\n folded: trailer\r\n\r\n", 400, "obs-fold"),
        ]
        for raw, want, words in cases:
            sock = connect(self.port, timeout=5)
            t = time.time()
            sock.sendall(raw)
            status, _, reply, _ = read_response(sock)
            sock.close()
            self.assertEqual(status, want, raw)
            self.assertIn(words, json.loads(reply)["detail"], raw)
            self.assertLess(time.time() - t, 2.0)
        # What RFC 9112 allows still works: extensions (quoted, with an
        # escape), trailers, bare-LF head lines, CRLF before the request
        # line, and pipelined chunked requests split anywhere.
        ok = (chunked + b"%x;name=value;q=\"a \\\" b\"\r\n%s\r\n0\r\nX-Trailer: t\r\n\r\n" % (len(body), body))
        self.assertEqual(request(self.port, "GET", "/healthz")[0], 200)
        sock = connect(self.port)
        stream = b"\r\n" + ok + ok + b"GET /healthz HTTP/1.1\nHost: 127.0.0.1\n\n"
        for k in range(0, len(stream), 7):
            sock.sendall(stream[k:k + 7])
        rest = b""
        for _ in range(3):
            status, _, _, rest = read_response(sock, rest)
            self.assertEqual(status, 200)
        sock.close()

    def test_metrics_and_health(self):
        post_json(self.port, "/v1/characters/%s/pose" % CHAR, SMILE)
        status, h, body = request(self.port, "GET", "/metrics")
        self.assertEqual(status, 200)
        self.assertTrue(h["content-type"].startswith("text/plain"))
        text = body.decode()
        self.assertRegex(text, r'sketchface_requests_total\{route="pose",status="200"\} \d+')
        self.assertIn('sketchface_request_duration_seconds_bucket{route="pose",le="+Inf"}', text)
        self.assertRegex(text, r"sketchface_open_connections \d+")
        self.assertRegex(text, r'sketchface_pose_stage_seconds_total\{stage="labelling"\} [0-9.]+')


class BadCharacterTest(unittest.TestCase):
    """One character folder that fails to load does not stop the others: it
    is listed as failed with its message, and the rest serve."""

    def test_a_bad_folder_is_skipped(self):
        chars = tempfile.mkdtemp(prefix="sketchface-chars-", dir=SCRATCH)
        os.symlink(os.path.join(CHARACTERS, CHAR), os.path.join(chars, CHAR))
        os.mkdir(os.path.join(chars, "broken"))
        with open(os.path.join(chars, "broken", "features.tsv"), "w") as f:
            f.write("not a feature table\n")
        srv = Server("--characters", chars)
        try:
            self.assertTrue(any("broken: not served" in l for l in srv.log), srv.log)
            status, h, body = request(srv.http_port, "GET", "/v1/characters")
            doc = json.loads(body)
            self.assertEqual([c["id"] for c in doc["characters"]], [CHAR])
            self.assertEqual([(f["id"], f["status"]) for f in doc["failed"]], [("broken", "failed")])
            self.assertTrue(doc["failed"][0]["message"])
            status, h, body = request(srv.http_port, "GET", "/v1/characters/broken")
            self.assertEqual((status, json.loads(body)["error"]), (503, "character failed to load"))
            health = json.loads(request(srv.http_port, "GET", "/healthz")[2])
            self.assertEqual((health["characters"], health["failed"]), (1, ["broken"]))
            self.assertEqual(post_json(srv.http_port, "/v1/characters/%s/pose" % CHAR, SMILE)[0], 200)
        finally:
            self.assertEqual(srv.stop(), 0)


class ModelOnlyTest(unittest.TestCase):
    """A model file in --models with no character folder (an imported glTF:
    sketchface-train --from-glb) is served from the file alone; one that
    cannot be read is listed as failed, the rest serve."""

    def test_a_model_file_alone_serves(self):
        chars = tempfile.mkdtemp(prefix="sketchface-chars-", dir=SCRATCH)
        models = tempfile.mkdtemp(prefix="sketchface-models-", dir=SCRATCH)
        os.symlink(os.path.join(CHARACTERS, "ict-identity-b"), os.path.join(chars, "ict-identity-b"))
        subprocess.run([os.path.join(BUILD, "server", "sketchface-train"), "-q",
                        os.path.join(CHARACTERS, CHAR), "-o", os.path.join(models, CHAR + ".skfm")],
                       check=True, stdout=subprocess.DEVNULL)
        with open(os.path.join(models, "junk.skfm"), "wb") as f:
            f.write(b"not a model")
        srv = Server("--characters", chars, "--models", models)
        try:
            self.assertTrue(any("(no character folder)" in l for l in srv.log), srv.log)
            doc = json.loads(request(srv.http_port, "GET", "/v1/characters")[2])
            self.assertEqual([c["id"] for c in doc["characters"]], [CHAR, "ict-identity-b"])
            self.assertEqual([f["id"] for f in doc["failed"]], ["junk"])
            self.assertIn("bad magic", doc["failed"][0]["message"])
            status, h, body = post_json(srv.http_port, "/v1/characters/%s/pose" % CHAR, SMILE,
                                        accept="application/json")
            self.assertEqual(status, 200)
        finally:
            self.assertEqual(srv.stop(), 0)


GRID = 6
GRID_FEATURES = ("id\tname\tgroup\tvertex\tsketchable\tboundary\n"
                 "4.6\tbrow_outer\tbrow_r\t30\t1\t1\n4.4\tbrow_mid\tbrow_r\t31\t1\t0\n"
                 "4.2\tbrow_inner\tbrow_r\t32\t1\t1\n3.8\teye_outer\teye_r\t13\t1\t1\n"
                 "3.2\teye_upper\teye_r\t19\t1\t0\n3.12\teye_inner\teye_r\t20\t1\t1\n"
                 "3.4\teye_lower\teye_r\t14\t1\t0\n9.3\tnose_tip\tnose\t2\t0\t0\n"
                 "9.15\tnose_bridge\tnose\t3\t0\t0\n")


def glb_parts(data):
    """A GLB's JSON document and BIN chunk."""
    js_len = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20:20 + js_len])
    at = 20 + js_len
    bin_len = struct.unpack_from("<I", data, at)[0]
    return doc, data[at + 8:at + 8 + bin_len]


def glb_from_parts(doc, binary):
    """A GLB of a JSON document and BIN chunk (glb_parts' inverse)."""
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    binary += b"\0" * (-len(binary) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js + struct.pack("<II", len(binary), 0x004E4942) + binary
    return struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body


def glb_floats(doc, binary, accessor):
    """A float accessor's values (tightly packed views, as sketchface writes them)."""
    a = doc["accessors"][accessor]
    v = doc["bufferViews"][a["bufferView"]]
    n = a["count"] * {"SCALAR": 1, "VEC2": 2, "VEC3": 3}[a["type"]]
    return list(struct.unpack_from("<%df" % n, binary, v.get("byteOffset", 0) + a.get("byteOffset", 0)))


def grid_glb(n_poses=8, targets=True, uvs=None):
    """A 6×6 vertex sheet (a topology no bundled face has) with n_poses - 1
    shape keys mixing three smooth modes, in metres."""
    import random
    rng = random.Random(7)
    n = GRID * GRID
    neutral = [((v % GRID) / 100.0, (v // GRID) / 100.0, 0.0) for v in range(n)]
    modes = [[[0.003 * math.sin((m + 1) * 0.7 * (v % GRID) + j) * math.cos((m + 2) * 0.5 * (v // GRID) - j)
               for j in range(3)] for v in range(n)] for m in range(3)]
    shapes = []
    for _ in range(n_poses - 1):
        w = [rng.gauss(0, 1) for _ in range(3)]
        shapes.append([tuple(sum(w[m] * modes[m][v][j] for m in range(3)) for j in range(3))
                       for v in range(n)])
    tris = []
    for r in range(GRID - 1):
        for c in range(GRID - 1):
            a = r * GRID + c
            tris += [(a, a + 1, a + 1 + GRID), (a, a + 1 + GRID, a + GRID)]
    return morph_glb(neutral, shapes if targets else [], tris,
                     ["key_%d" % i for i in range(1, n_poses)], uvs=uvs)


class UploadTest(unittest.TestCase):
    """POST /v1/characters: a glTF with shape keys becomes a character while
    the server runs (FPs from a served character of the same topology, or
    PUT later), trained on the background thread, stored under --data and
    back after a restart; DELETE removes it. Every refusal names its cause."""

    GLB = "model/gltf-binary"

    @classmethod
    def setUpClass(cls):
        cls.data = tempfile.mkdtemp(prefix="data-", dir=SCRATCH)
        cls.srv = Server("--data", cls.data, "--max-upload-bytes", "20000000")
        cls.port = cls.srv.http_port
        names = json.loads(request(cls.port, "GET", "/v1/characters/" + CHAR)[2])["poses"]
        keys = [{"time": i, "pose": name} for i, name in enumerate(names[1:])]
        status, _, cls.face = request(cls.port, "POST", "/v1/characters/%s/animate?fps=1" % CHAR,
                                      json.dumps({"keyframes": keys}).encode(),
                                      {"Content-Type": "application/json"})
        assert status == 200 and cls.face[:4] == b"glTF"

    @classmethod
    def tearDownClass(cls):
        code = cls.srv.stop()  # (under ASan a memory error makes it non-zero)
        assert code == 0, "".join(cls.srv.log)

    def upload(self, cid, glb, wait=True, headers=None, port=None):
        h = {"Content-Type": self.GLB}
        h.update(headers or {})
        return request(port or self.port, "POST", "/v1/characters?id=%s%s" % (cid, "&wait=1" if wait else ""),
                       glb, h)

    def status(self, cid, port=None):
        status, _, body = request(port or self.port, "GET", "/v1/characters/" + cid)
        return status, json.loads(body)

    def test_face_of_a_known_topology(self):
        t0 = time.time()
        status, h, body = self.upload("my-face", self.face)
        took = time.time() - t0
        doc = json.loads(body)
        self.assertEqual((status, doc["status"], doc["uploaded"]), (201, "ready", True), body)
        self.assertLess(took, 3.0)  # import + train of 9409 vertices, 36 poses (the issue's target)
        self.assertEqual(len(doc["poses"]), 36)
        # Its FPs came from ict-generic's topology; its poses are the bundled face's.
        for pose in ("smile", "jaw_open"):
            mine = request(self.port, "GET", "/v1/characters/my-face/mesh?pose=" + pose,
                           headers={"Accept": "application/octet-stream"})[2]
            theirs = request(self.port, "GET", "/v1/characters/%s/mesh?pose=%s" % (CHAR, pose),
                             headers={"Accept": "application/octet-stream"})[2]
            self.assertLess(max_error(raw_vertices(mine), raw_vertices(theirs)), 1e-3)
        mine = post_json(self.port, "/v1/characters/my-face/pose", SMILE, accept="application/octet-stream")
        theirs = post_json(self.port, "/v1/characters/%s/pose" % CHAR, SMILE, accept="application/octet-stream")
        self.assertEqual(mine[0], 200)
        self.assertLess(max_error(raw_vertices(mine[2]), raw_vertices(theirs[2])), 1e-3)
        # Its FP tables, to download: the bundled files, byte for byte.
        for table in ("features.tsv", "contours.tsv"):
            status, h, body = request(self.port, "GET", "/v1/characters/my-face/" + table)
            self.assertEqual((status, h["content-type"].split(";")[0]), (200, "text/tab-separated-values"))
            with open(os.path.join(CHARACTERS, CHAR, table), "rb") as f:
                self.assertEqual(body, f.read())
        listed = json.loads(request(self.port, "GET", "/v1/characters")[2])
        self.assertIn(("my-face", "ready", True), [(c["id"], c["status"], c["uploaded"]) for c in listed["characters"]])
        # Taken: a second upload of that id, and a bundled id.
        self.assertEqual(self.upload("my-face", self.face)[0], 409)
        self.assertEqual(self.upload(CHAR, self.face)[0], 409)
        # Not while a session poses it; then deleted: gone from the list, the disk and the routes.
        sid = json.loads(post_json(self.port, "/v1/sessions", {"character": "my-face"})[2])["id"]
        status, _, body = request(self.port, "DELETE", "/v1/characters/my-face")
        self.assertEqual(status, 409)
        self.assertIn("1 session pose it", json.loads(body)["detail"])
        self.assertEqual(request(self.port, "DELETE", "/v1/sessions/" + sid)[0], 204)
        self.assertEqual(request(self.port, "DELETE", "/v1/characters/my-face")[0], 204)
        self.assertEqual(self.status("my-face")[0], 404)
        self.assertFalse(os.path.exists(os.path.join(self.data, "characters", "my-face.skfm")))
        self.assertEqual(request(self.port, "DELETE", "/v1/characters/my-face")[0], 404)
        self.assertEqual(request(self.port, "DELETE", "/v1/characters/" + CHAR)[0], 403)

    def test_without_waiting_and_serving_meanwhile(self):
        # 202 at once; the status moves on to ready while other requests are answered.
        status, h, body = self.upload("later", self.face, wait=False)
        self.assertEqual((status, json.loads(body)["status"], h["location"]),
                         (202, "importing", "/v1/characters/later"))
        worst, seen = 0.0, set()
        deadline = time.time() + 30
        while time.time() < deadline:
            t = time.time()
            self.assertEqual(request(self.port, "GET", "/healthz")[0], 200)
            worst = max(worst, time.time() - t)
            code, doc = self.status("later")
            seen.add(doc["status"])
            if doc["status"] == "ready":
                break
            # Not ready: 409 (unless it became ready since the status was read).
            posed = post_json(self.port, "/v1/characters/later/pose", SMILE)[0]
            if posed != 409:
                self.assertEqual((posed, self.status("later")[1]["status"]), (200, "ready"))
            time.sleep(0.02)
        self.assertEqual(doc["status"], "ready", seen)
        self.assertLess(worst, 0.25)  # training is on its own thread, not the loop's
        self.assertEqual(request(self.port, "DELETE", "/v1/characters/later")[0], 204)

    def test_needs_features_then_features_given(self):
        glb = grid_glb()
        status, h, body = self.upload("sheet", glb)
        doc = json.loads(body)
        self.assertEqual((status, doc["status"]), (202, "needs_features"), body)
        self.assertIn("features.tsv", doc["message"])
        self.assertEqual(self.status("sheet")[1]["status"], "needs_features")
        self.assertEqual(post_json(self.port, "/v1/characters/sheet/pose", SMILE)[0], 409)
        self.assertEqual(request(self.port, "GET", "/v1/characters/sheet/features.tsv")[0], 409)
        # A sheet is not a face: nothing proposed for it.
        self.assertIn("nor a face that aligns", doc["message"])
        self.assertEqual(request(self.port, "GET", "/v1/characters/sheet/proposal")[0], 404)
        # Features that don't fit: it waits for better ones, told why.
        bad = GRID_FEATURES.replace("\t30\t", "\t3000\t").encode()
        status, h, body = request(self.port, "PUT", "/v1/characters/sheet/features.tsv?wait=1", bad,
                                  {"Content-Type": "text/tab-separated-values"})
        doc = json.loads(body)
        self.assertEqual((status, doc["status"]), (202, "needs_features"), body)
        self.assertIn("3000", doc["message"])
        status, h, body = request(self.port, "PUT", "/v1/characters/sheet/features.tsv?wait=1",
                                  GRID_FEATURES.encode(), {"Content-Type": "text/tab-separated-values"})
        doc = json.loads(body)
        self.assertEqual((status, doc["status"], len(doc["feature_points"]), len(doc["poses"])),
                         (201, "ready", 9, 8), body)
        self.assertEqual(request(self.port, "GET", "/v1/characters/sheet/features.tsv")[2],
                         GRID_FEATURES.encode())
        # A pose on its FPs: the sheet's own training pose comes back.
        mesh = request(self.port, "GET", "/v1/characters/sheet/mesh?pose=key_3",
                       headers={"Accept": "application/octet-stream"})[2]
        self.assertEqual(len(raw_vertices(mesh)), GRID * GRID)
        # Now ready, features are not wanted again.
        self.assertEqual(request(self.port, "PUT", "/v1/characters/sheet/features.tsv",
                                 GRID_FEATURES.encode())[0], 409)
        self.assertEqual(request(self.port, "DELETE", "/v1/characters/sheet")[0], 204)

    def test_another_topology_gets_proposed_features(self):
        """A face no served character shares the topology of: its FPs are
        proposed from the bundled face that fits it best, with a confidence
        each, checked against where the artist put them; the proposal PUT
        back as it is trains the character, with contours derived on its
        own edges."""
        glb, perm = shuffled_face_glb(CHARACTERS)
        status, h, body = self.upload("own-head", glb)
        doc = json.loads(body)
        self.assertEqual((status, doc["status"]), (202, "needs_features"), body)
        self.assertRegex(doc["message"], r"proposed from ict-(generic|identity-b) \(fit")
        self.assertIn("/features.html?character=own-head", doc["message"])
        status, h, body = request(self.port, "GET", "/v1/characters/own-head/proposal")
        self.assertEqual((status, h["content-type"]), (200, "application/json"), body)
        prop = json.loads(body)
        self.assertEqual(len(prop["feature_points"]), 46)
        self.assertIn(prop["reference"], doc["message"])
        self.assertEqual(len(prop["mesh"]["positions"]), 3 * len(perm))
        self.assertLess(prop["fit_rms_cm"], 0.3)
        truth = {}
        with open(os.path.join(CHARACTERS, CHAR, "features.tsv")) as f:
            for line in list(f)[1:]:
                cols = line.split("\t")
                truth[cols[0]] = perm[int(cols[3])]
        pos = prop["mesh"]["positions"]
        errors = []
        for fp in prop["feature_points"]:
            self.assertTrue(0 <= fp["confidence"] <= 1, fp)
            self.assertEqual(fp["position"], pos[3 * fp["vertex"]:3 * fp["vertex"] + 3])
            want = pos[3 * truth[fp["id"]]:3 * truth[fp["id"]] + 3]
            errors.append(math.dist(want, fp["position"]))
        self.assertLess(sum(errors) / len(errors), 0.2)  # cm: 0.10 measured
        self.assertLess(max(errors), 0.8)                # 0.36 measured (a brow)
        status, h, table = request(self.port, "GET", "/v1/characters/own-head/features.tsv")
        self.assertEqual((status, h.get("x-sketchface-proposed")), (200, "1"))
        self.assertEqual(len(table.decode().splitlines()), 47)
        status, h, body = request(self.port, "PUT", "/v1/characters/own-head/features.tsv?wait=1",
                                  table, {"Content-Type": "text/tab-separated-values"})
        doc = json.loads(body)
        self.assertEqual((status, doc["status"]), (201, "ready"), body)
        status, h, contours = request(self.port, "GET", "/v1/characters/own-head/contours.tsv")
        self.assertEqual(status, 200)
        self.assertEqual(len(contours.decode().splitlines()), 1 + 6)  # every sketchable group
        self.assertEqual(post_json(self.port, "/v1/characters/own-head/pose", SMILE)[0], 200)
        self.assertEqual(request(self.port, "GET", "/v1/characters/own-head/proposal")[0], 404)
        self.assertEqual(sorted(f for f in os.listdir(os.path.join(self.data, "characters"))
                                if f.startswith("own-head")), ["own-head.skfm"])
        self.assertEqual(request(self.port, "DELETE", "/v1/characters/own-head")[0], 204)

    def test_texture_coordinates_reach_the_exports(self):
        """A glTF's TEXCOORD_0 comes back in the plain glTF pose, the
        animation glTF and the OBJ, vertex for vertex (so a textured face
        keeps its texture; the model file keeps them: tests/test_model.c)."""
        uvs = [((v % GRID) / (GRID - 1.0), 1.0 - (v // GRID) / (GRID - 1.0)) for v in range(GRID * GRID)]
        self.assertEqual(self.upload("textured", grid_glb(uvs=uvs))[0], 202)
        status, h, body = request(self.port, "PUT", "/v1/characters/textured/features.tsv?wait=1",
                                  GRID_FEATURES.encode(), {"Content-Type": "text/tab-separated-values"})
        self.assertEqual(status, 201, body)
        want = [c for t in uvs for c in t]
        for path in ("/v1/characters/textured/mesh?pose=key_2&gltf=plain",):
            status, h, glb = request(self.port, "GET", path, headers={"Accept": "model/gltf-binary"})
            self.assertEqual(status, 200, glb[:200])
            doc, binary = glb_parts(glb)
            attrs = doc["meshes"][0]["primitives"][0]["attributes"]
            got = glb_floats(doc, binary, attrs["TEXCOORD_0"])
            self.assertEqual(len(got), len(want))
            self.assertLess(max(abs(a - b) for a, b in zip(got, want)), 1e-6)
        keys = {"keyframes": [{"time": 0, "pose": "key_1"}, {"time": 1, "pose": "key_3"}]}
        status, h, glb = post_json(self.port, "/v1/characters/textured/animate?fps=4", keys,
                                   accept="model/gltf-binary")
        self.assertEqual(status, 200, glb[:200])
        doc, binary = glb_parts(glb)
        got = glb_floats(doc, binary, doc["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_0"])
        self.assertLess(max(abs(a - b) for a, b in zip(got, want)), 1e-6)
        status, h, obj = request(self.port, "GET", "/v1/characters/textured/mesh?pose=key_2",
                                 headers={"Accept": "model/obj"})
        lines = obj.decode().splitlines()
        vt = [tuple(float(x) for x in l.split()[1:]) for l in lines if l.startswith("vt ")]
        self.assertEqual(len(vt), GRID * GRID)
        self.assertLess(max(abs(a - u) + abs(b - (1 - v)) for (a, b), (u, v) in zip(vt, uvs)), 1e-5)
        self.assertTrue(all("/" in l for l in lines if l.startswith("f ")))
        self.assertEqual(request(self.port, "DELETE", "/v1/characters/textured")[0], 204)

    def test_refusals(self):
        cases = [
            (self.upload("x", self.face[:5000]), 400, "truncated"),
            (self.upload("x", b"not a glb at all"), 400, "glTF"),
            (self.upload("x", self.face, headers={"Content-Type": "application/json"}), 415, "gltf-binary"),
            (self.upload(".hidden", self.face), 400, "NAME"),
            (self.upload("a/b", self.face), 400, "NAME"),
            (request(self.port, "POST", "/v1/characters", self.face, {"Content-Type": self.GLB}), 400, "NAME"),
            (self.upload("flat", grid_glb(targets=False)), 422, "morph target"),
            (self.upload("few", grid_glb(n_poses=3)), 422, "pose"),
            (request(self.port, "PUT", "/v1/characters/%s/features.tsv" % CHAR, b"x"), 409, "needs_features"),
            (request(self.port, "PUT", "/v1/characters/%s/contours.tsv" % CHAR, b"x"), 405, ""),
        ]
        for (status, h, body), want, words in cases:
            self.assertEqual(status, want, body)
            self.assertIn(words, json.loads(body)["detail"], body)
        # Failed uploads are listed with their message, and may be sent again.
        self.assertEqual(self.status("flat")[1]["status"], "failed")
        failed = {f["id"]: f for f in json.loads(request(self.port, "GET", "/v1/characters")[2])["failed"]}
        self.assertIn("morph target", failed["flat"]["message"])
        self.assertEqual(request(self.port, "DELETE", "/v1/characters/flat")[0], 204)
        # Over --max-upload-bytes: 413 before the body is read, the pose limit untouched.
        sk = connect(self.port)
        sk.sendall(b"POST /v1/characters?id=big HTTP/1.1\r\nHost: 127.0.0.1\r\n"
                   b"Content-Type: model/gltf-binary\r\nContent-Length: 30000000\r\n\r\n")
        self.assertEqual(read_response(sk)[0], 413)
        sk.close()
        big_pose = json.dumps({"pad": "x" * 2000000}).encode()
        self.assertEqual(request(self.port, "POST", "/v1/characters/%s/pose" % CHAR, big_pose,
                                 {"Content-Type": "application/json"})[0], 413)

    def test_rig_ranges(self):
        """mesh.extras.targetRanges: the rig's own ranges bound ?weights=rig
        (and are listed as rig_ranges); bad ones are refused by name."""
        doc, binary = glb_parts(self.face)
        mesh = next(m for m in doc["meshes"] if m["primitives"][0].get("targets"))
        names = mesh["extras"]["targetNames"]
        _, up = pose_obj(1)
        _, down = pose_obj(2)
        mesh["extras"]["targetRanges"] = {up: [0, 2], down: [-1, 1]}
        self.assertEqual(self.upload("ranged", glb_from_parts(doc, binary))[0], 201)
        ranges = self.status("ranged")[1]["rig_ranges"]
        self.assertEqual((ranges[up], ranges[down], ranges[names[5]]), ([0, 2], [-1, 1], [0, 1]))
        neutral = dict(training_fps(0)[1])
        for index, scale, cid, want in ((1, 1.6, "ranged", 1.6), (1, 1.6, CHAR, 1.0),
                                        (2, -1.0, "ranged", -1.0), (2, -1.0, CHAR, 0.0)):
            fps = {k: [n + scale * (x - n) for n, x in zip(neutral[k], xyz)]
                   for k, xyz in training_fps(index)[1]}
            status, _, body = request(self.port, "POST", "/v1/characters/%s/pose?weights=rig" % cid,
                                      json.dumps({"feature_points": fps}).encode(),
                                      {"Content-Type": "application/json", "Accept": "application/json"})
            self.assertEqual(status, 200, body)
            w = json.loads(body)["rig_weights"][pose_obj(index)[1]]
            self.assertAlmostEqual(w, want, delta=0.05, msg=(cid, index))
        # The animation export carries them back to the rig.
        keys = [{"time": 0, "pose": up}, {"time": 1, "pose": down}]
        status, _, out = request(self.port, "POST", "/v1/characters/ranged/animate?fps=2&targets=rig",
                                 json.dumps({"keyframes": keys}).encode(),
                                 {"Content-Type": "application/json"})
        self.assertEqual(status, 200, out)
        extras = glb_parts(out)[0]["meshes"][0]["extras"]
        self.assertEqual(extras["targetRanges"][names.index(up)], [0, 2])
        self.assertEqual(request(self.port, "DELETE", "/v1/characters/ranged")[0], 204)
        for ranges, words in (([[0, 1]] * 3, "3 entries for 35"), ({"nobody": [0, 1]}, "'nobody'"),
                              ({up: [1, 0]}, "min must be below max"), ({up: [0]}, "[min, max] pair"),
                              ("wide", "neither a list nor an object")):
            mesh["extras"]["targetRanges"] = ranges
            status, _, body = self.upload("bad-ranges", glb_from_parts(doc, binary))
            self.assertEqual(status, 422, body)
            self.assertIn(words, json.loads(body)["detail"])
            self.assertEqual(request(self.port, "DELETE", "/v1/characters/bad-ranges")[0], 204)

    def test_survives_a_restart(self):
        self.assertEqual(self.upload("kept", self.face)[0], 201)
        self.assertEqual(self.upload("kept-sheet", grid_glb())[0], 202)
        other = Server("--data", self.data)  # the same folder, a second process reading it
        try:
            self.assertTrue(any("kept: loaded" in l and "(uploaded)" in l for l in other.log), other.log)
            code, doc = self.status("kept", other.http_port)
            self.assertEqual((code, doc["status"], doc["uploaded"]), (200, "ready", True))
            self.assertEqual(self.status("kept-sheet", other.http_port)[1]["status"], "needs_features")
            self.assertEqual(post_json(other.http_port, "/v1/characters/kept/pose", SMILE)[0], 200)
        finally:
            self.assertEqual(other.stop(), 0)
        for cid in ("kept", "kept-sheet"):
            self.assertEqual(request(self.port, "DELETE", "/v1/characters/" + cid)[0], 204)

    def test_who_may_upload(self):
        token = "s3cret-token-of-the-studio"
        srv = Server("--trusted-proxy", "127.0.0.1/32", "--admin-token", token)
        try:
            remote = {"X-Forwarded-For": "10.1.2.3"}
            status, _, body = self.upload("r", self.face, headers=remote, port=srv.http_port)
            self.assertEqual(status, 403)
            self.assertIn("admin-token", json.loads(body)["detail"])
            wrong = dict(remote, Authorization="Bearer not-the-token-at-all")
            self.assertEqual(self.upload("r", self.face, headers=wrong, port=srv.http_port)[0], 403)
            right = dict(remote, Authorization="Bearer " + token)
            self.assertEqual(self.upload("r", self.face, headers=right, port=srv.http_port)[0], 201)
            self.assertEqual(request(srv.http_port, "DELETE", "/v1/characters/r", headers=remote)[0], 403)
            # A client on this machine, through the proxy: allowed.
            self.assertEqual(request(srv.http_port, "DELETE", "/v1/characters/r",
                                     headers={"X-Forwarded-For": "127.0.0.1"})[0], 204)
        finally:
            self.assertEqual(srv.stop(), 0)


class ComputeThreadsTest(unittest.TestCase):
    """Posing off the loop (--threads N), and on it (--threads 0): many
    connections pipelining pose frames (binary port) and HTTP requests at
    once each get their own replies, in their order."""

    def check_pipelines(self, srv):
        index = {fid: i for i, (fid, _, _) in enumerate(features())}
        poses = [training_fps(i) for i in (3, 7, 11, 15)]
        payloads = [pose_payload(CHAR, fixed=[(index[f], x) for f, x in fps]) for _, fps in poses]
        socks = [connect(srv.binary_port) for _ in range(6)]
        for k, sock in enumerate(socks):  # each its own order of the poses
            sock.sendall(b"".join(frame(2, 100 * k + j, payloads[(j + k) % 4]) for j in range(8)))
        for k, sock in enumerate(socks):
            buf = b""
            for j in range(8):
                ftype, rid, payload, buf = read_frame(sock, buf)
                self.assertEqual((ftype, rid), (0x82, 100 * k + j))
                mesh = raw_vertices(parse_pose_reply(payload)["mesh"])
                self.assertLess(max_error(mesh, poses[(j + k) % 4][0]), 1e-3)
            sock.close()
        # HTTP keep-alive pipelining: JSON poses and a health check between them.
        sock = connect(srv.http_port)
        body = json.dumps(SMILE).encode()
        one = ("POST /v1/characters/%s/pose HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
               "Accept: application/json\r\nContent-Length: %d\r\n\r\n" % (CHAR, len(body))).encode() + body
        health = b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"
        sock.sendall(one + health + one + b"GET /nowhere HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
        buf = b""
        got = []
        for _ in range(4):
            status, h, data, buf = read_response(sock, buf)
            got.append((status, h["content-type"].split(";")[0]))
        self.assertEqual(got, [(200, "application/json"), (200, "application/json"),
                               (200, "application/json"), (404, "application/json")])
        sock.close()

    def test_threads(self):
        for threads in ("3", "0"):
            srv = Server("--threads", threads)
            try:
                self.assertIn("%s compute thread" % threads, "".join(srv.log))
                self.check_pipelines(srv)
                # A client that sends a pose and leaves at once: the server stays up.
                sock = connect(srv.binary_port)
                sock.sendall(frame(2, 1, pose_payload(CHAR, strokes=SMILE["strokes"])))
                sock.close()
                self.assertEqual(request(srv.http_port, "GET", "/healthz")[0], 200)
            finally:
                self.assertEqual(srv.stop(), 0)


class DracoWriterTest(unittest.TestCase):
    """The templated mesh writer (the default) against Draco's own encoder
    (--draco-encoder-only): the same bytes in every full-mesh reply - strokes
    over HTTP (Draco and glTF), training poses' FPs on the binary port, and
    ?pose= meshes - from the compute threads of both."""

    def test_same_bytes_as_dracos_encoder(self):
        ours, draco = Server("--threads", "2"), Server("--threads", "2", "--draco-encoder-only")
        try:
            path = "/v1/characters/%s/pose" % CHAR
            for query, accept in (("", None), ("?gltf=draco", "model/gltf-binary")):
                a, b = (post_json(s.http_port, path + query, SMILE, accept) for s in (ours, draco))
                self.assertEqual((a[0], b[0]), (200, 200))
                self.assertEqual(a[2], b[2])
            for name in ("neutral", "smile"):
                mesh = "/v1/characters/%s/mesh?pose=%s" % (CHAR, name)
                a, b = (request(s.http_port, "GET", mesh) for s in (ours, draco))
                self.assertEqual((a[0], a[1]["content-type"]), (200, "application/x-draco"))
                self.assertEqual(a[2], b[2])
            index = {fid: i for i, (fid, _, _) in enumerate(features())}
            payloads = [pose_payload(CHAR, fixed=[(index[f], x) for f, x in training_fps(i)[1]],
                                     mesh_format=1) for i in (2, 9, 20, 33)]
            meshes = []
            for s in (ours, draco):
                sock = connect(s.binary_port)
                sock.sendall(b"".join(frame(2, j, p) for j, p in enumerate(payloads)))
                buf, got = b"", []
                for _ in payloads:
                    ftype, _, payload, buf = read_frame(sock, buf)
                    self.assertEqual(ftype, 0x82)
                    reply = parse_pose_reply(payload)
                    self.assertEqual(reply["mesh_format"], 1)
                    got.append(reply["mesh"])
                sock.close()
                meshes.append(got)
            self.assertEqual(meshes[0], meshes[1])
        finally:
            self.assertEqual(ours.stop(), 0)
            self.assertEqual(draco.stop(), 0)


class TrustedProxyTest(unittest.TestCase):
    """--trusted-proxy: a load balancer's connections are not counted per
    address; each request or WebSocket through it counts for its client,
    the right-most X-Forwarded-For entry not itself a trusted proxy, which
    the access log names too."""

    def upgrade(self, sid, xff):
        sk = connect(self.srv.http_port)
        sk.sendall(ws_upgrade_request(sid, "X-Forwarded-For: %s\r\n" % xff))
        return sk, status_line(sk)

    def test_clients_behind_a_proxy(self):
        log = os.path.join(tempfile.mkdtemp(prefix="sketchface-log-", dir=SCRATCH), "access.log")
        self.srv = Server("--trusted-proxy", "127.0.0.1/32, ::1", "--max-connections-per-ip", "2",
                          "--access-log", log)
        socks = []
        try:
            # Four connections from the proxy's one address: none refused.
            for i in range(4):
                sk = connect(self.srv.http_port)
                socks.append(sk)
                status = request(self.srv.http_port, "GET", "/healthz", sock=sk,
                                 headers={"X-Forwarded-For": "10.0.0.%d" % i})[0]
                self.assertEqual(status, 200)
            # A client holds a place per WebSocket: its third is refused, another client's is not.
            sid = json.loads(request(self.srv.http_port, "POST", "/v1/sessions",
                                     json.dumps({"character": CHAR}).encode(),
                                     {"Content-Type": "application/json"})[2])["id"]
            codes = []
            for xff in ("10.9.9.9", "10.9.9.9", "10.9.9.9", "10.9.9.8"):
                sk, code = self.upgrade(sid, xff)
                socks.append(sk)
                codes.append(code)
            self.assertEqual(codes, [101, 101, 429, 101])
            # The client is the right-most entry no trusted proxy wrote.
            self.assertEqual(request(self.srv.http_port, "GET", "/healthz",
                                     headers={"X-Forwarded-For": "10.1.2.3, 127.0.0.1"})[0], 200)
        finally:
            for sk in socks:
                sk.close()
            self.assertEqual(self.srv.stop(), 0)
        with open(log) as f:
            text = f.read()
        peers = [line.split()[1] for line in text.splitlines()]
        self.assertIn("10.1.2.3", peers)  # not the proxy's 127.0.0.1
        self.assertIn("10.9.9.8", peers)
        self.assertEqual(peers.count("127.0.0.1"), 1)  # the session's POST, sent without one

    def test_bad_blocks_are_a_usage_error(self):
        run = subprocess.run([os.path.join(BUILD, "server", "sketchfaced"), "--trusted-proxy", "10.0.0.0/40"],
                             capture_output=True, text=True)
        self.assertEqual(run.returncode, 2)
        self.assertIn("prefix length", run.stderr)


class ProxyProtocolTest(unittest.TestCase):
    """--proxy-protocol: a connection from a trusted proxy begins with a
    PROXY header (v1 or v2, HAProxy's send-proxy), on both ports; its client
    address is counted, limited and logged as a direct client's; without a
    valid header the connection is closed unanswered."""

    V2 = b"\r\n\r\n\x00\r\nQUIT\n"

    def v2(self, addr, command=1):
        block = socket.inet_aton(addr) + socket.inet_aton("127.0.0.1") + struct.pack(">HH", 40000, 8081)
        return self.V2 + bytes([0x20 | command, 0x11]) + struct.pack(">H", len(block)) + block

    def test_both_versions_and_ports(self):
        log = os.path.join(tempfile.mkdtemp(prefix="sketchface-log-", dir=SCRATCH), "access.log")
        srv = Server("--trusted-proxy", "127.0.0.1/32", "--proxy-protocol", "all",
                     "--max-connections-per-ip", "2", "--access-log", log)
        socks = []
        try:
            v1 = b"PROXY TCP4 10.5.5.5 127.0.0.1 40000 8080\r\n"
            get = b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"
            sk = connect(srv.http_port)
            sk.sendall(v1 + get)
            self.assertEqual(read_response(sk)[0], 200)
            sk.close()
            # The header split over reads, then the request.
            sk = connect(srv.http_port)
            for piece in (v1[:9], v1[9:30], v1[30:] + get[:5], get[5:]):
                sk.sendall(piece)
                time.sleep(0.05)
            self.assertEqual(read_response(sk)[0], 200)
            sk.close()
            # Version 2 on the binary port: the character list.
            sk = connect(srv.binary_port)
            sk.sendall(self.v2("10.6.6.6") + frame(1, 7))
            ftype, rid, payload, _ = read_frame(sk)
            self.assertEqual((ftype, rid), (0x81, 7))
            sk.close()
            # LOCAL (the balancer's health check): served as the proxy.
            sk = connect(srv.http_port)
            sk.sendall(self.v2("0.0.0.0", command=0) + get)
            self.assertEqual(read_response(sk)[0], 200)
            sk.close()
            # The client's own limit: two connections of 10.7.7.7 open, the third 429.
            for i in range(3):
                sk = connect(srv.http_port)
                socks.append(sk)
                sk.sendall(b"PROXY TCP4 10.7.7.7 127.0.0.1 %d 8080\r\n" % (5000 + i))
            time.sleep(0.2)
            socks[2].sendall(get)
            self.assertEqual(read_response(socks[2])[0], 429)
            socks[0].sendall(get)
            self.assertEqual(read_response(socks[0])[0], 200)
            # No header, or a broken one: closed without a word.
            for bad in (get, b"PROXY TCP4 nonsense\r\n" + get, self.V2 + b"\x31\x11\x00\x0c" + bytes(12)):
                sk = connect(srv.http_port)
                sk.sendall(bad)
                self.assertEqual(sk.recv(100), b"")
                sk.close()
        finally:
            for sk in socks:
                sk.close()
            self.assertEqual(srv.stop(), 0)
        with open(log) as f:
            peers = [line.split()[1] for line in f.read().splitlines()]
        self.assertIn("10.5.5.5", peers)
        self.assertIn("10.7.7.7", peers)
        self.assertIn("127.0.0.1", peers)  # the LOCAL health check

    def test_one_port_only(self):
        # nginx proxies HTTP (X-Forwarded-For) and streams the binary port (PROXY).
        srv = Server("--trusted-proxy", "127.0.0.1/32", "--proxy-protocol", "binary")
        try:
            self.assertEqual(request(srv.http_port, "GET", "/healthz")[0], 200)
            sk = connect(srv.binary_port)
            sk.sendall(b"PROXY TCP4 10.5.5.5 127.0.0.1 40000 8081\r\n" + frame(1, 9))
            self.assertEqual(read_frame(sk)[:2], (0x81, 9))
            sk.close()
        finally:
            self.assertEqual(srv.stop(), 0)

    def test_usage(self):
        for args, words in ((["--proxy-protocol", "all"], "--trusted-proxy"),
                            (["--trusted-proxy", "127.0.0.1", "--proxy-protocol", "yes"], "http, binary or all")):
            out = subprocess.run([SERVER] + args, capture_output=True, text=True)
            self.assertEqual(out.returncode, 2)
            self.assertIn(words, out.stderr)


class ServerNameTest(unittest.TestCase):
    """DNS rebinding: a Host name the server was not told to answer gets 421
    (a page of evil.example resolving to 127.0.0.1 cannot use the API); IP
    addresses and localhost are always answered; --server-name adds names."""

    def status(self, srv, host):
        sock = connect(srv.http_port)
        sock.sendall(("GET /v1/characters HTTP/1.1\r\nHost: %s\r\n\r\n" % host).encode())
        status, _, body, _ = read_response(sock)
        sock.close()
        return status, body

    def test_names(self):
        srv = Server("--server-name", "faces.studio.lan, other.lan")
        try:
            for host in ("127.0.0.1:8080", "localhost", "LOCALHOST:1", "app.localhost", "10.1.2.3",
                         "[::1]:8080", "faces.studio.lan", "Faces.Studio.Lan:8080", "other.lan"):
                self.assertEqual(self.status(srv, host)[0], 200, host)
            for host in ("evil.example", "evil.example:8080", "faces.studio.lan.evil", "[::1",
                         "localhost.evil", "127.0.0.1.nip.io"):
                status, body = self.status(srv, host)
                self.assertEqual(status, 421, host)
                self.assertIn("--server-name", json.loads(body)["detail"])
        finally:
            self.assertEqual(srv.stop(), 0)


class LimitsTest(unittest.TestCase):
    """A server with tight limits: connection caps and the request timeout."""

    def test_connection_limits_and_timeout(self):
        srv = Server("--max-connections", "3", "--max-connections-per-ip", "2",
                     "--request-timeout-ms", "400", "--idle-timeout-ms", "60000")
        try:
            a, b = connect(srv.http_port), connect(srv.http_port)
            time.sleep(0.2)
            c = connect(srv.http_port)
            status, h, body, _ = read_response(c)
            self.assertEqual(status, 429)
            self.assertEqual(json.loads(body)["error"], "too many connections from this address")
            c.close()
            a.close()
            b.close()
            time.sleep(0.3)
            # 503 over the total limit: three from 127.0.0.1 and 127.0.0.2 (two addresses).
            conns = [connect(srv.http_port)]
            s2 = socket.socket()
            s2.bind(("127.0.0.2", 0))
            s2.connect(("127.0.0.1", srv.http_port))
            s3 = socket.socket()
            s3.bind(("127.0.0.3", 0))
            s3.connect(("127.0.0.1", srv.http_port))
            time.sleep(0.2)
            s4 = socket.socket()
            s4.bind(("127.0.0.4", 0))
            s4.connect(("127.0.0.1", srv.http_port))
            self.assertEqual(read_response(s4)[0], 503)
            for s in conns + [s2, s3, s4]:
                s.close()
            # A half-sent request times out with 408.
            slow = connect(srv.http_port)
            slow.sendall(b"GET /healthz HTTP/1.1\r\nHo")
            t0 = time.time()
            status, _, body, _ = read_response(slow)
            self.assertEqual(status, 408)
            self.assertLess(time.time() - t0, 3)
            slow.close()
        finally:
            self.assertEqual(srv.stop(), 0)

    def test_sigterm_finishes_in_flight_requests(self):
        srv = Server()
        body = json.dumps(SMILE).encode()
        sock = connect(srv.http_port)
        head = ("POST /v1/characters/%s/pose HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                "Content-Length: %d\r\n\r\n" % (CHAR, len(body))).encode()
        sock.sendall(head + body[:100])
        idle = connect(srv.http_port)
        time.sleep(0.2)
        srv.proc.send_signal(signal.SIGTERM)
        time.sleep(0.2)
        sock.sendall(body[100:])
        status, h, data, _ = read_response(sock)
        self.assertEqual((status, h["connection"]), (200, "close"))
        self.assertEqual(idle.recv(10), b"")  # idle connections are closed
        self.assertEqual(srv.proc.wait(timeout=20), 0)
        with self.assertRaises(OSError):
            connect(srv.http_port, timeout=2)
        sock.close()
        idle.close()


class SecurityTest(unittest.TestCase):
    """The cross-origin policy (SECURITY.md) and the refusal to serve as root."""

    ALLOWED = "http://tools.studio.lan"

    @classmethod
    def setUpClass(cls):
        cls.srv = Server("--cors-origin", "https://other.lan, " + cls.ALLOWED)
        cls.port = cls.srv.http_port

    @classmethod
    def tearDownClass(cls):
        cls.srv.stop()

    def test_same_origin_and_no_origin(self):
        host = "127.0.0.1:%d" % self.port
        for origin in (None, "http://" + host, "https://" + host):
            h = {"Host": host}
            if origin:
                h["Origin"] = origin
            status, headers, _ = request(self.port, "GET", "/v1/characters", headers=h)
            self.assertEqual(status, 200, origin)
            self.assertNotIn("access-control-allow-origin", headers)

    def test_listed_origin(self):
        status, h, _ = request(self.port, "GET", "/v1/characters", headers={"Origin": self.ALLOWED})
        self.assertEqual(status, 200)
        self.assertEqual(h["access-control-allow-origin"], self.ALLOWED)
        self.assertEqual(h["vary"], "Origin")
        self.assertIn("X-Sketchface-Component", h["access-control-expose-headers"])
        # A refusal carries it too, so the page can read the error.
        status, h, _ = request(self.port, "GET", "/v1/characters/nobody",
                               headers={"Origin": self.ALLOWED})
        self.assertEqual((status, h["access-control-allow-origin"]), (404, self.ALLOWED))

    def test_preflight(self):
        pre = {"Origin": self.ALLOWED, "Access-Control-Request-Method": "POST",
               "Access-Control-Request-Headers": "content-type"}
        status, h, body = request(self.port, "OPTIONS", "/v1/characters/%s/pose" % CHAR,
                                  headers=pre)
        self.assertEqual((status, body), (204, b""))
        self.assertEqual(h["access-control-allow-origin"], self.ALLOWED)
        self.assertIn("POST", h["access-control-allow-methods"])
        self.assertIn("Content-Type", h["access-control-allow-headers"])
        self.assertEqual(h["access-control-max-age"], "600")
        # OPTIONS that is not a preflight stays a method the route doesn't take.
        status, h, _ = request(self.port, "OPTIONS", "/v1/characters")
        self.assertEqual((status, h["allow"]), (405, "GET, HEAD, POST"))

    def test_other_origins_refused(self):
        for origin in ("http://evil.example", "null", "http://tools.studio.lan.evil.example",
                       "http://127.0.0.1:1", "https://other.lan/"):
            for method, path, hdrs in (
                    ("GET", "/v1/characters", {}),
                    ("OPTIONS", "/v1/characters/%s/pose" % CHAR,
                     {"Access-Control-Request-Method": "POST"}),
                    ("POST", "/v1/sessions", {"Content-Type": "text/plain"})):
                hdrs = dict(hdrs, Origin=origin)
                body = b'{"character": "%s"}' % CHAR.encode() if method == "POST" else None
                status, h, data = request(self.port, method, path, body, hdrs)
                self.assertEqual(status, 403, (origin, method))
                self.assertEqual(json.loads(data)["error"], "origin not allowed")
                self.assertNotIn("access-control-allow-origin", h)
        self.assertEqual(request(self.port, "GET", "/v1/sessions")[0], 200)
        self.assertEqual(json.loads(request(self.port, "GET", "/v1/sessions")[2])["sessions"], [])

    def test_websocket_from_another_origin_refused(self):
        status, _, body = post_json(self.port, "/v1/sessions", {"character": CHAR})
        self.assertEqual(status, 201)
        sid = json.loads(body)["id"]
        upgrade = {"Upgrade": "websocket", "Connection": "Upgrade",
                   "Sec-WebSocket-Key": "dGhlIHNhbXBsZSBub25jZQ==",
                   "Sec-WebSocket-Version": "13", "Origin": "http://evil.example"}
        status, _, data = request(self.port, "GET", "/v1/sessions/%s/ws" % sid, headers=upgrade)
        self.assertEqual((status, json.loads(data)["error"]), (403, "origin not allowed"))
        sock = connect(self.port)
        text = "GET /v1/sessions/%s/ws HTTP/1.1\r\nHost: localhost:1\r\n" % sid
        text += "".join("%s: %s\r\n" % kv for kv in dict(upgrade, Origin="http://localhost:1").items())
        sock.sendall((text + "\r\n").encode())
        self.assertTrue(sock.recv(64).startswith(b"HTTP/1.1 101 "))  # same origin: joined
        sock.close()
        self.assertEqual(request(self.port, "DELETE", "/v1/sessions/" + sid)[0], 204)

    @unittest.skipUnless(os.geteuid() == 0, "only root is refused")
    def test_root_refused_on_a_network_address(self):
        for listen in (["--listen", "0.0.0.0:0"],
                       ["--listen", "127.0.0.1:0", "--listen-binary", "[::]:0"]):
            p = subprocess.run([SERVER, "--characters", CHARACTERS] + listen,
                               capture_output=True, text=True, timeout=30)
            self.assertEqual(p.returncode, 2)
            self.assertIn("refusing to serve a network as root", p.stderr)
        self.assertIn("warning: running as root", "".join(self.srv.log))


if __name__ == "__main__":
    result = unittest.main(argv=[sys.argv[0], "-v"], exit=False).result
    failed = len(result.failures) + len(result.errors)
    print("%d passed, %d failed" % (result.testsRun - failed, failed))
    sys.exit(1 if failed else 0)
