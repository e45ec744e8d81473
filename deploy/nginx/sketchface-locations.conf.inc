# sketchface routing, server{} level (see sketchface-maps.conf.inc). Needs the
# upstreams sketchface_any (every backend, least connections),
# sketchface_sessions (hash $sf_affinity consistent: ids without a home) and
# one per backend, with the map $sf_session_upstream from each backend's
# --instance-name to its upstream (default sketchface_sessions).

# The server refuses bodies over 1 MiB (--max-body-bytes) with its own 413;
# nginx lets that much through and no more.
client_max_body_size 1m;

proxy_http_version 1.1;
proxy_set_header Host $host;
proxy_set_header X-Forwarded-For $proxy_add_x_forwarded_for;
proxy_set_header X-Forwarded-Proto $scheme;
proxy_set_header Upgrade $http_upgrade;
proxy_set_header Connection $sf_connection;
# A client can't choose a session's id (nor so its home): the header is dropped.
proxy_set_header X-Sketchface-Session-Id "";
proxy_connect_timeout 5s;
# The server pings WebSocket clients every 20 s, so a live session is never
# idle this long; plain requests answer in milliseconds.
proxy_read_timeout 75s;
proxy_send_timeout 75s;
# Pose replies are small; stream them rather than spool to disk.
proxy_buffering off;
proxy_request_buffering on;

# Creating a session: any backend that answers, which names the session
# after itself. Listing: the sessions of the one backend reached.
location = /v1/sessions {
    proxy_pass http://sketchface_any;
}

# A session's requests (REST, WebSocket, animation) go to its home: its
# state, participants and SQLite rows live in that one process. Its home
# down: 503 and Retry-After, never another backend's 404.
location /v1/sessions/ {
    proxy_pass http://$sf_session_upstream;
    error_page 502 504 = @sf_session_down;
}

location @sf_session_down {
    default_type application/json;
    add_header Retry-After 5 always;
    return 503 '{"error":"session\'s server is down","detail":"the server that holds this session ($sf_home) does not answer: retry shortly; no acknowledged edit is lost"}\n';
}

# Everything else is stateless (characters, meshes, posing, static files):
# any backend answers it, and a request a dying backend never answered is
# given to the next one (posing is a pure function of the request).
location / {
    proxy_pass http://sketchface_any;
    proxy_next_upstream error timeout non_idempotent;
}
