"""nginx in front of sketchfaced backends, for tests/deploy (standard library).

Runs the real nginx unprivileged-style: a generated config in a temporary
folder that includes the production routing files deploy/nginx/*.conf.inc,
pid, logs and temp paths in that folder, free loopback ports, a self-signed
certificate made with openssl for the TLS listener.
"""
import os
import pwd
import shutil
import socket
import subprocess
import tempfile
import time

ROUTING = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "deploy", "nginx")
# Debian's libnginx-mod-stream: the binary port through nginx's stream proxy.
STREAM_MODULE = "/usr/lib/nginx/modules/ngx_stream_module.so"


def free_port():
    """A port the kernel just handed out (nginx can't take port 0)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_port(port, proc, seconds=10):
    deadline = time.time() + seconds
    while time.time() < deadline:
        if proc.poll() is not None:
            return False
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            return True
        except OSError:
            time.sleep(0.05)
    return False


class Nginx:
    """nginx on 127.0.0.1: plain HTTP on .port, TLS on .tls_port (cert at .cert),
    and given binary_backends (and the stream module) their binary port
    streamed on .binary_port with proxy_protocol on, as
    deploy/nginx/sketchface-stream.conf has it (else .binary_port is None)."""

    def __init__(self, backends, binary_backends=(), homes=None):
        self.dir = tempfile.mkdtemp(prefix="sketchface-nginx-")
        self.cert = os.path.join(self.dir, "cert.pem")
        key = os.path.join(self.dir, "key.pem")
        subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2",
                        "-subj", "/CN=localhost", "-addext", "subjectAltName=IP:127.0.0.1",
                        "-keyout", key, "-out", self.cert],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        servers = "".join("        server 127.0.0.1:%d;\n" % p for p in backends)
        # Each backend's own upstream and the map from its --instance-name
        # (homes: name -> HTTP port), as deploy/nginx/sketchface.conf has them.
        homes = homes or {}
        home_upstreams = "".join("    upstream sketchface_home_%s {\n        server 127.0.0.1:%d;\n"
                                 "        keepalive 8;\n    }\n" % (n, p) for n, p in homes.items())
        home_map = "".join("        %s sketchface_home_%s;\n" % (n, n) for n in homes)
        # As root nginx would switch its workers to nobody, who can't read
        # this 0700 folder: keep them as the current user.
        user = "user %s;\n" % pwd.getpwuid(os.geteuid()).pw_name if os.geteuid() == 0 else ""
        for attempt in range(5):  # a free port can be taken before nginx binds it
            self.port, self.tls_port = free_port(), free_port()
            d = self.dir
            stream = modules = ""
            self.binary_port = None
            if binary_backends and os.path.exists(STREAM_MODULE):
                self.binary_port = free_port()
                listed = "".join("        server 127.0.0.1:%d;\n" % p for p in binary_backends)
                stream = f"""stream {{
    upstream sketchface_binary {{
        least_conn;
{listed}    }}
    server {{
        listen 127.0.0.1:{self.binary_port};
        proxy_pass sketchface_binary;
        proxy_protocol on;
    }}
}}
"""
                modules = "load_module %s;\n" % STREAM_MODULE
            conf = f"""{modules}{user}worker_processes 1;
pid {d}/nginx.pid;
error_log {d}/error.log warn;
events {{ worker_connections 4096; }}
http {{
    access_log {d}/access.log;
    client_body_temp_path {d}/client_body;
    proxy_temp_path {d}/proxy;
    fastcgi_temp_path {d}/fastcgi;
    uwsgi_temp_path {d}/uwsgi;
    scgi_temp_path {d}/scgi;
    include {ROUTING}/sketchface-maps.conf.inc;
{home_upstreams}    map $sf_home $sf_session_upstream {{
{home_map}        default sketchface_sessions;
    }}
    upstream sketchface_sessions {{
        hash $sf_affinity consistent;
{servers}        keepalive 8;
    }}
    upstream sketchface_any {{
        least_conn;
{servers}        keepalive 8;
    }}
    server {{
        listen 127.0.0.1:{self.port};
        listen 127.0.0.1:{self.tls_port} ssl;
        ssl_certificate {self.cert};
        ssl_certificate_key {key};
        include {ROUTING}/sketchface-locations.conf.inc;
    }}
}}
{stream}"""
            with open(os.path.join(d, "nginx.conf"), "w") as f:
                f.write(conf)
            self.proc = subprocess.Popen(
                ["nginx", "-p", d, "-c", os.path.join(d, "nginx.conf"), "-e",
                 os.path.join(d, "error.log"), "-g", "daemon off;"],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            if wait_port(self.port, self.proc) and wait_port(self.tls_port, self.proc):
                return
            self.stop()
        raise RuntimeError("nginx did not start: " + self.error_log())

    def error_log(self):
        try:
            with open(os.path.join(self.dir, "error.log")) as f:
                return f.read()
        except OSError:
            return ""

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()

    def cleanup(self):
        self.stop()
        shutil.rmtree(self.dir, ignore_errors=True)
