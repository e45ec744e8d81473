# sketchface routing, http{} level: included by sketchface.conf (production)
# and by the generated config of tests/deploy/test_deploy.py.
#
# A session's home. Each backend runs with its own --instance-name and
# names every session it creates after itself: "<instance>.<24 hex>". Every
# request of a session carries the id in its path, /v1/sessions/{id}/..., so
# nginx sends it to that one backend ($sf_session_upstream, a map the
# deployment writes: home -> upstream of that backend alone), and when that
# backend is down answers 503 "session's server is down" (retry) instead of
# letting another backend say 404 (the session is in the home's database).
map $uri $sf_home {
    # quoted: the braces of {24} would end the block
    "~^/v1/sessions/([A-Za-z0-9._-]+)\.[0-9a-f]{24}(/|$)"  $1;
    default                                                "";
}

# Sessions whose id names no home (made by backends without --instance-name,
# or by the hash scheme of earlier releases) keep the consistent hash of
# their id (upstream sketchface_sessions).
map $uri $sf_affinity {
    ~^/v1/sessions/([^/]+)  $1;
    default                 $request_id;
}

# WebSocket upgrades pass Upgrade/Connection through; other requests send
# an empty Connection so upstream connections stay alive (keepalive below).
map $http_upgrade $sf_connection {
    default  upgrade;
    ""       "";
}
