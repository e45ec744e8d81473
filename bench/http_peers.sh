# Sourced by bench/ceilings.sh. Item 2b/2c: nginx (one worker, unprivileged,
# a generated config in a temp dir on a free loopback port) answering
# `return 200` against our GET /healthz, and serving a static file the size of
# our Draco pose reply against our pose replies; same wrk settings.
start_nginx() {
  local dir=$tmp/nginx
  mkdir -p "$dir/static" "$dir/tmp"
  head -1 "$requests" | curl -s -H 'Content-Type: application/json' -H 'Accept: application/x-draco' \
    --data-binary @- -o "$dir/static/reply.drc" "http://127.0.0.1:$s_http/v1/characters/ict-generic/pose"
  local run=()
  if [ "$(id -u)" = 0 ]; then # never as root: the workers and master run as nobody
    chmod 755 "$tmp"
    chown -R nobody:nogroup "$dir"
    run=(setpriv --reuid=nobody --regid=nogroup --clear-groups)
  fi
  for _ in 1 2 3; do # the free port may be taken by someone else meanwhile: retry
    nginx_port=$(free_port)
    cat >"$dir/nginx.conf" <<CONF
worker_processes 1;
daemon off;
pid $dir/nginx.pid;
error_log $dir/error.log;
events { worker_connections 1024; }
http {
    access_log off;
    client_body_temp_path $dir/tmp/body;
    proxy_temp_path $dir/tmp/proxy;
    fastcgi_temp_path $dir/tmp/fastcgi;
    uwsgi_temp_path $dir/tmp/uwsgi;
    scgi_temp_path $dir/tmp/scgi;
    keepalive_requests 1000000;
    server {
        listen 127.0.0.1:$nginx_port;
        location = /healthz { default_type application/json; return 200 '{"status": "ok"}'; }
        location /static/ { root $dir; default_type application/x-draco; }
    }
}
CONF
    "${run[@]}" nginx -p "$dir" -c "$dir/nginx.conf" -e "$dir/error.log" 2>>"$dir/stderr" &
    nginx_pid=$!
    bench_pids+=("$nginx_pid")
    for _ in $(seq 50); do
      curl -s -o /dev/null "http://127.0.0.1:$nginx_port/healthz" && return 0
      kill -0 $nginx_pid 2>/dev/null || break
      sleep 0.1
    done
    kill $nginx_pid 2>/dev/null; wait $nginx_pid 2>/dev/null
  done
  echo "bench: nginx did not start:" >&2; cat "$dir/error.log" "$dir/stderr" >&2 2>/dev/null
  return 1
}

http_peers() {
  if ! command -v nginx >/dev/null || ! command -v wrk >/dev/null; then
    echo "nginx or wrk not installed (deploy/install-deps.sh installs them): no peer rows"
    emit '{"section":"peers","available":false}'
    return 0
  fi
  start_nginx || { emit '{"section":"peers","available":false}'; return 0; }
  local size
  size=$(stat -c %s "$tmp/nginx/static/reply.drc")
  emit "{\"section\":\"peers\",\"label\":\"static-file\",\"bytes\":$size}"
  for c in "${pose_connections[@]}"; do
    wrk_row peers nginx-return-200 "$c" "http://127.0.0.1:$nginx_port/healthz"
    wrk_row peers sketchfaced-healthz "$c" "http://127.0.0.1:$s_http/healthz"
    wrk_row peers nginx-static-reply "$c" "http://127.0.0.1:$nginx_port/static/reply.drc"
  done
  kill $nginx_pid 2>/dev/null; wait $nginx_pid 2>/dev/null || true
}
