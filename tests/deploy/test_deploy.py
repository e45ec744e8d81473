#!/usr/bin/env python3
"""Scale-out behind nginx: two real sketchfaced processes and the real nginx.

usage: test_deploy.py BUILD_DIR CHARACTERS_DIR

nginx runs the production routing (deploy/nginx/*.conf.inc) over plain HTTP
and TLS: a session created through nginx lands on one backend, its two
WebSocket clients (ws:// and wss://) reach that backend and see each other's
edits, many sessions spread over both backends and each stays on its own,
stateless posing is answered by either backend with the same result. Also
the systemd unit (systemd-analyze verify) and the Dockerfile's shape.
"""
import http.client
import json
import os
import re
import shutil
import socket
import ssl
import subprocess
import sys
import tempfile
import threading
import time
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, HERE)
import test_server as ts  # noqa: E402  (argv: BUILD_DIR CHARACTERS_DIR)
from test_sessions import WS  # noqa: E402
from nginx_proxy import Nginx, free_port  # noqa: E402
from one_character import one_character, shared_models  # noqa: E402

DEPLOY = os.path.join(os.path.dirname(os.path.dirname(HERE)), "deploy")
INSTANCE = "x-sketchface-instance"


def read(path):
    with open(path) as f:
        return f.read()


class DeployTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.dirs = [tempfile.mkdtemp(prefix="sketchface-data-") for _ in range(2)]
        cls.chars = one_character(ts.CHARACTERS)
        cls.dirs.append(cls.chars)
        cls.backends = {}
        for name, data in zip(("alpha", "beta"), cls.dirs):  # beta loads alpha's cached models
            cls.backends[name] = ts.Server("--data", data, "--instance-name", name,
                                           "--characters", cls.chars,
                                           "--models", shared_models(ts.BUILD),
                                           "--trusted-proxy", "127.0.0.1/32",
                                           "--proxy-protocol", "binary",
                                           "--max-participants", "400")
        cls.nginx = Nginx([s.http_port for s in cls.backends.values()],
                          [s.binary_port for s in cls.backends.values()],
                          homes={n: s.http_port for n, s in cls.backends.items()})
        cls.tls = ssl.create_default_context(cafile=cls.nginx.cert)

    @classmethod
    def tearDownClass(cls):
        cls.nginx.cleanup()
        for s in cls.backends.values():
            s.stop()
        for d in cls.dirs:
            shutil.rmtree(d, ignore_errors=True)

    def call(self, method, path, doc=None, headers=None, tls=False):
        """One request through nginx: (status, headers, JSON or bytes)."""
        if tls:
            conn = http.client.HTTPSConnection("127.0.0.1", self.nginx.tls_port, timeout=20,
                                               context=self.tls)
        else:
            conn = http.client.HTTPConnection("127.0.0.1", self.nginx.port, timeout=20)
        h = dict(headers or {})
        body = None
        if doc is not None:
            body = json.dumps(doc).encode()
            h["Content-Type"] = "application/json"
        conn.request(method, path, body, h)
        resp = conn.getresponse()
        data = resp.read()
        conn.close()
        hdrs = {k.lower(): v for k, v in resp.getheaders()}
        if hdrs.get("content-type") == "application/json" and data:
            data = json.loads(data)
        return resp.status, hdrs, data

    def join(self, sid, name, tls):
        sock = socket.create_connection(("127.0.0.1", self.nginx.tls_port if tls else self.nginx.port),
                                        timeout=20)
        if tls:
            sock = self.tls.wrap_socket(sock, server_hostname="127.0.0.1")
        ws = WS(None, "/v1/sessions/%s/ws?name=%s" % (sid, name), sock=sock)
        self.assertEqual(ws.status, 101, ws.head)
        m = re.search(r"(?im)^x-sketchface-instance: *(\S+)", ws.head)
        return ws, m and m.group(1)

    def test_session_affinity_and_shared_edits(self):
        status, h, doc = self.call("POST", "/v1/sessions", {"character": ts.CHAR}, tls=True)
        self.assertEqual(status, 201, doc)
        sid, home = doc["id"], h[INSTANCE]
        self.assertRegex(sid, r"^(alpha|beta)\.[0-9a-f]{24}$")
        self.assertEqual(sid.split(".")[0], home)  # named after the backend that holds it
        a, home_a = self.join(sid, "alice", tls=True)
        b, home_b = self.join(sid, "bob", tls=False)
        self.assertEqual((home_a, home_b), (home, home))
        a.recv_state()
        b.recv_state()
        a.send_json({"type": "stroke", "ref": "a1", "view": "front", "strokes": ts.SMILE["strokes"]})
        b.send_json({"type": "keyframe_add", "ref": "b1", "time": 0.5})
        seen = {}
        for name, ws in (("a", a), ("b", b)):
            states = []
            while len(states) < 2:
                m = ws.recv_json(("state", "ack", "error"))
                self.assertNotEqual(m["type"], "error", m)
                if m["type"] == "state":
                    ws.recv()  # its pose frame
                    states.append((m["seq"], m["edit"], len(m["keyframes"])))
            seen[name] = states
        self.assertEqual(seen["a"], seen["b"])
        self.assertEqual([s[0] for s in seen["a"]], [1, 2])
        a.close()
        b.close()
        # Every later request of the session reaches the same backend ...
        for tls in (False, True, False, True):
            status, h, doc = self.call("GET", "/v1/sessions/" + sid, tls=tls)
            self.assertEqual((status, h[INSTANCE], doc["seq"], len(doc["keyframes"])), (200, home, 2, 1))
        status, h, glb = self.call("GET", "/v1/sessions/%s/animation.glb" % sid)
        self.assertEqual((status, h[INSTANCE], glb[:4]), (200, home, b"glTF"))
        # ... and the other one does not have it.
        other = next(s for n, s in self.backends.items() if n != home)
        self.assertEqual(ts.request(other.http_port, "GET", "/v1/sessions/" + sid)[0], 404)
        self.assertEqual(self.call("DELETE", "/v1/sessions/" + sid)[0], 204)

    def test_300_websockets_through_nginx(self):
        """Behind nginx every connection comes from nginx's address: with
        --trusted-proxy the backend counts clients by X-Forwarded-For, so 320
        WebSocket clients (80 from each of four addresses) all join one
        session; without it the 257th got 429 (the per-address limit)."""
        status, h, doc = self.call("POST", "/v1/sessions", {"character": ts.CHAR})
        self.assertEqual(status, 201, doc)
        socks, codes = [], []  # codes: filled once every upgrade is sent
        try:
            for i in range(320):
                sk = socket.create_connection(("127.0.0.1", self.nginx.port), timeout=20,
                                              source_address=("127.0.0.%d" % (2 + i % 4), 0))
                socks.append(sk)
                sk.sendall(ts.ws_upgrade_request(doc["id"]))
            codes = [ts.status_line(sk) for sk in socks]
        finally:
            for sk in socks:
                sk.close()
        self.assertEqual(codes.count(101), 320, sorted(set(codes)))

    def test_sessions_spread_and_stay(self):
        homes = {}
        for _ in range(16):
            status, h, doc = self.call("POST", "/v1/sessions", {"character": ts.CHAR})
            self.assertEqual(status, 201, doc)
            homes[doc["id"]] = h[INSTANCE]
        # Created by the backend with the fewest connections: both get some.
        self.assertEqual(set(homes.values()), {"alpha", "beta"})
        self.assertTrue(all(sid.startswith(home + ".") for sid, home in homes.items()))
        for sid, home in homes.items():
            status, h, _ = self.call("GET", "/v1/sessions/" + sid)
            self.assertEqual((status, h[INSTANCE]), (200, home))
            self.assertEqual(self.call("DELETE", "/v1/sessions/" + sid)[1][INSTANCE], home)

    def test_client_cannot_choose_the_id_through_nginx(self):
        status, _, doc = self.call("POST", "/v1/sessions", {"character": ts.CHAR},
                                   headers={"X-Sketchface-Session-Id": "mine"})
        self.assertEqual(status, 201)
        self.assertNotEqual(doc["id"], "mine")
        self.assertEqual(self.call("DELETE", "/v1/sessions/" + doc["id"])[0], 204)

    def test_proposed_id_on_a_backend(self):
        port = self.backends["alpha"].http_port

        def create(sid):
            return ts.request(port, "POST", "/v1/sessions", json.dumps({"character": ts.CHAR}).encode(),
                              {"Content-Type": "application/json", "X-Sketchface-Session-Id": sid})

        status, _, body = create("take-1_A")
        self.assertEqual((status, json.loads(body)["id"]), (201, "take-1_A"))
        status, _, body = create("take-1_A")
        self.assertEqual((status, json.loads(body)["error"]), (409, "session exists"))
        for bad in ("", "a/b", "x" * 33, "sp ace", "%2e%2e"):
            self.assertEqual(create(bad)[0], 400, bad)
        self.assertEqual(ts.request(port, "DELETE", "/v1/sessions/take-1_A")[0], 204)

    def test_stateless_posing_through_either_backend(self):
        answers = {}
        for i in range(8):
            status, h, doc = self.call("POST", "/v1/characters/%s/pose" % ts.CHAR, ts.SMILE,
                                       headers={"Accept": "application/json"}, tls=bool(i % 2))
            self.assertEqual(status, 200, doc)
            answers.setdefault(h[INSTANCE], []).append([f["xyz"] for f in doc["feature_points"]])
        self.assertEqual(set(answers), {"alpha", "beta"})
        self.assertEqual(answers["alpha"][0], answers["beta"][0])
        status, h, doc = self.call("GET", "/healthz")
        self.assertEqual((status, doc["instance"]), (200, h[INSTANCE]))
        # A body over nginx's client_max_body_size: refused there, not spooled.
        status, _, _ = self.call("POST", "/v1/characters/%s/pose" % ts.CHAR,
                                 {"pad": "x" * (2 << 20)})
        self.assertEqual(status, 413)

    def test_binary_port_through_nginx_stream(self):
        """The binary port streamed by nginx with proxy_protocol on (its
        PROXY header read by backends run with --proxy-protocol binary):
        pose frames on six connections are answered, the training pose's
        mesh within 1e-3 cm; a trusted peer without the header is closed
        unanswered."""
        if self.nginx.binary_port is None:
            self.skipTest("no nginx stream module (Debian: libnginx-mod-stream)")
        index = {fid: i for i, (fid, _, _) in enumerate(ts.features())}
        verts, fps = ts.training_fps(5)
        payload = ts.pose_payload(ts.CHAR, fixed=[(index[f], x) for f, x in fps])
        for k in range(6):
            sock = socket.create_connection(("127.0.0.1", self.nginx.binary_port), timeout=20)
            sock.sendall(ts.frame(2, k, payload))
            ftype, rid, reply, _ = ts.read_frame(sock)
            self.assertEqual((ftype, rid), (0x82, k))
            mesh = ts.raw_vertices(ts.parse_pose_reply(reply)["mesh"])
            self.assertLess(ts.max_error(mesh, verts), 1e-3)
            sock.close()
        direct = socket.create_connection(("127.0.0.1", self.backends["alpha"].binary_port), timeout=20)
        direct.sendall(ts.frame(1, 1))
        self.assertEqual(direct.recv(100), b"")
        direct.close()

    def test_an_id_without_a_home_keeps_the_hash(self):
        # Ids of the earlier scheme (no home) are routed by the consistent
        # hash of the id, as before: the backend the hash picks answers.
        status, h, _ = self.call("GET", "/v1/sessions/0123456789abcdef0123456789abcdef")
        self.assertEqual(status, 404)
        self.assertIn(h[INSTANCE], ("alpha", "beta"))

    def test_systemd_unit(self):
        unit = os.path.join(DEPLOY, "sketchfaced.service")
        text = read(unit)
        for want in ("DynamicUser=yes", "ProtectSystem=strict", "NoNewPrivileges=yes",
                     "StateDirectory=sketchface", "--data ${STATE_DIRECTORY}"):
            self.assertIn(want, text)
        analyze = shutil.which("systemd-analyze")
        if not analyze:
            self.skipTest("no systemd-analyze")
        # verify needs the ExecStart binary to exist: point a copy at ours.
        with tempfile.TemporaryDirectory() as d:
            copy = os.path.join(d, "sketchfaced.service")
            with open(copy, "w") as f:
                f.write(text.replace("/usr/local/bin/sketchfaced", os.path.abspath(ts.SERVER)))
            r = subprocess.run([analyze, "verify", copy], capture_output=True, text=True)
            problems = [line for line in (r.stdout + r.stderr).splitlines()
                        if "sketchfaced.service" in line]
            self.assertEqual(problems, [], r.stdout + r.stderr)

    def test_production_config_passes_nginx_t(self):
        """deploy/nginx/sketchface.conf as installed (its includes, its
        upstreams and home map) is one nginx accepts: `nginx -t`."""
        nginx_dir = os.path.join(DEPLOY, "nginx")
        text = read(os.path.join(nginx_dir, "sketchface.conf"))
        key = os.path.join(self.nginx.dir, "key.pem")
        text = (text.replace("/etc/nginx/conf.d/", nginx_dir + "/")
                .replace("/etc/ssl/certs/sketchface.pem", self.nginx.cert)
                .replace("/etc/ssl/private/sketchface.key", key))
        with tempfile.TemporaryDirectory() as d:
            with open(os.path.join(d, "sketchface.conf"), "w") as f:
                f.write(text)
            main = os.path.join(d, "nginx.conf")
            with open(main, "w") as f:
                f.write("pid %s/nginx.pid;\nerror_log %s/error.log;\nevents {}\n"
                        "http { include %s/sketchface.conf; }\n" % (d, d, d))
            r = subprocess.run(["nginx", "-t", "-p", d, "-c", main, "-e", d + "/error.log"],
                               capture_output=True, text=True)
            self.assertEqual(r.returncode, 0, r.stdout + r.stderr)

    def test_dockerfile_shape(self):
        text = read(os.path.join(DEPLOY, "Dockerfile"))
        froms = re.findall(r"(?m)^FROM\s+(\S+)", text)
        self.assertGreaterEqual(len(froms), 2)  # multi-stage
        self.assertTrue(all(f.startswith("debian:bookworm") for f in froms), froms)
        self.assertRegex(text, r"(?m)^USER\s+(?!root|0\b)\S+")
        self.assertIn("meson", text)
        self.assertIn("web/build.sh", text)  # the browser client's vendored modules
        self.assertRegex(text, r"(?m)^HEALTHCHECK")
        # Every library the build needs (install-deps.sh's -dev packages, but
        # the tests' and the fuzz build's) is installed in the build stage.
        deps = read(os.path.join(DEPLOY, "install-deps.sh"))
        needed = set(re.findall(r"\blib[a-z0-9.+-]+-dev\b", deps)) - {"libcmocka-dev", "libclang-rt-14-dev"}
        build_stage = text.split("\nFROM ")[1]
        missing = sorted(p for p in needed if not re.search(r"\b%s\b" % re.escape(p), build_stage))
        self.assertEqual(missing, [], "the Dockerfile's build stage lacks these")


class BackendDeathTest(unittest.TestCase):
    """Issue 20, item 5: a backend killed with -9 under load. Its sessions
    answer 503 "session's server is down" through nginx (never another
    backend's 404), sessions created meanwhile land on the survivor and are
    named after it, posing goes on, and once the backend is back on its
    port every acknowledged edit of every session is reachable through
    nginx, each session on its own backend."""

    def test_kill_9_under_load(self):
        data = {n: tempfile.mkdtemp(prefix="sketchface-data-") for n in ("alpha", "beta")}
        chars = one_character(ts.CHARACTERS)
        ports = {n: free_port() for n in data}

        def start(name):
            return ts.Server("--data", data[name], "--instance-name", name, "--characters", chars,
                             "--models", shared_models(ts.BUILD), "--trusted-proxy", "127.0.0.1/32",
                             "--listen", "127.0.0.1:%d" % ports[name])

        backends = {n: start(n) for n in data}
        nginx = Nginx([ports[n] for n in data], homes=ports)
        stop, load_errors, load_ok = threading.Event(), [], [0]

        def load():  # stateless posing through nginx all along
            while not stop.is_set():
                try:
                    c = http.client.HTTPConnection("127.0.0.1", nginx.port, timeout=20)
                    c.request("POST", "/v1/characters/%s/pose" % ts.CHAR, json.dumps(ts.SMILE),
                              {"Content-Type": "application/json"})
                    r = c.getresponse()
                    r.read()
                    c.close()
                    if r.status == 200:
                        load_ok[0] += 1
                    else:
                        load_errors.append(r.status)
                except OSError as e:
                    load_errors.append(repr(e))

        def call(method, path, doc=None):
            c = http.client.HTTPConnection("127.0.0.1", nginx.port, timeout=20)
            c.request(method, path, json.dumps(doc) if doc is not None else None,
                      {"Content-Type": "application/json"} if doc is not None else {})
            r = c.getresponse()
            body = r.read()
            c.close()
            return r.status, {k.lower(): v for k, v in r.getheaders()}, body

        acked = {}  # session id -> the seq of its last acknowledged edit

        def edit_session(sid, n):
            sock = socket.create_connection(("127.0.0.1", nginx.port), timeout=20)
            ws = WS(None, "/v1/sessions/%s/ws" % sid, sock=sock)
            self.assertEqual(ws.status, 101, ws.head)
            ws.recv_state()
            for i in range(n):
                ws.send_json({"type": "keyframe_add", "ref": "k%d" % i, "time": 0.25 * (i + 1)})
                m = ws.recv_json(("ack", "error"))
                self.assertEqual(m["type"], "ack", m)
                acked[sid] = m["seq"]
            ws.close()

        def create():
            status, h, body = call("POST", "/v1/sessions", {"character": ts.CHAR})
            self.assertEqual(status, 201, body)
            return json.loads(body)["id"], h[INSTANCE]

        loader = threading.Thread(target=load, daemon=True)
        try:
            before = [create() for _ in range(6)]
            self.assertEqual({h for _, h in before}, {"alpha", "beta"})
            for sid, _ in before:
                edit_session(sid, 3)
            loader.start()
            time.sleep(0.5)
            backends["alpha"].proc.kill()  # kill -9, edits and poses in flight
            backends["alpha"].proc.wait()
            # The outage: alpha's sessions say their server is down; beta's serve.
            for sid, home in before:
                status, h, body = call("GET", "/v1/sessions/" + sid)
                if home == "alpha":
                    self.assertEqual(status, 503, body)
                    self.assertIn("session's server is down", json.loads(body)["error"])
                    self.assertEqual(h.get("retry-after"), "5")
                else:
                    self.assertEqual((status, json.loads(body)["seq"]), (200, acked[sid]))
            during = [create() for _ in range(4)]
            self.assertEqual({h for _, h in during}, {"beta"})
            self.assertTrue(all(sid.startswith("beta.") for sid, _ in during))
            for sid, _ in during:
                edit_session(sid, 2)
            backends["alpha"] = start("alpha")  # back on its port, its database as it was
            time.sleep(0.5)
            stop.set()
            loader.join(timeout=30)
            # Every acknowledged edit of every session, each through its home.
            for sid, home in before + during:
                status, h, body = call("GET", "/v1/sessions/" + sid)
                self.assertEqual((status, h[INSTANCE]), (200, home), body)
                self.assertEqual(json.loads(body)["seq"], acked[sid], sid)
            self.assertGreater(load_ok[0], 10)
            # Posing never failed: a pose the dead backend never answered went to the other.
            self.assertEqual(load_errors, [])
        finally:
            stop.set()
            nginx.cleanup()
            for s in backends.values():
                s.stop()
            for d in list(data.values()) + [chars]:
                shutil.rmtree(d, ignore_errors=True)


if __name__ == "__main__":
    unittest.main(argv=sys.argv[:1], verbosity=2)
