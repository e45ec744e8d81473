# sketchface routing, server{} level (see sketchface-maps.conf.inc). Needs the
# upstreams sketchface_sessions (hash $sf_affinity consistent) and
# sketchface_any (every backend, least connections).

# The server refuses bodies over 1 MiB (--max-body-bytes) with its own 413;
# nginx lets that much through and no more.
client_max_body_size 1m;

proxy_http_version 1.1;
proxy_set_header Host $host;
proxy_set_header X-Forwarded-For $proxy_add_x_forwarded_for;
proxy_set_header X-Forwarded-Proto $scheme;
proxy_set_header Upgrade $http_upgrade;
proxy_set_header Connection $sf_connection;
proxy_set_header X-Sketchface-Session-Id $sf_proposed_id;
proxy_connect_timeout 5s;
# The server pings WebSocket clients every 20 s, so a live session is never
# idle this long; plain requests answer in milliseconds.
proxy_read_timeout 75s;
proxy_send_timeout 75s;
# Pose replies are small; stream them rather than spool to disk.
proxy_buffering off;
proxy_request_buffering on;

# Shared sessions (REST, WebSocket, animation): one backend per session id,
# since a session's state, participants and SQLite rows live in one process.
location /v1/sessions {
    proxy_pass http://sketchface_sessions;
}

# Everything else is stateless (characters, meshes, posing, static files):
# any backend answers it.
location / {
    proxy_pass http://sketchface_any;
}
