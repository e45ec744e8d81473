# sketchface routing, http{} level: included by sketchface.conf (production)
# and by the generated config of tests/deploy/test_deploy.py.
#
# Affinity key. Every request of a session carries its id in the path,
# /v1/sessions/{id}/..., and the key is that id. POST /v1/sessions has no id
# yet: its key is $request_id (32 random hex digits nginx makes per request),
# and the same value goes to the backend as X-Sketchface-Session-Id, which
# the backend takes as the new session's id. So the backend that creates a
# session is the one `hash $sf_affinity consistent` sends its id to later.
map $uri $sf_affinity {
    ~^/v1/sessions/([^/]+)  $1;
    default                 $request_id;
}

# The proposed id: only on creation. An empty value makes nginx drop the
# header, so a client can't choose an id that hashes to another backend.
map "$request_method $uri" $sf_proposed_id {
    "POST /v1/sessions"  $request_id;
    default              "";
}

# WebSocket upgrades pass Upgrade/Connection through; other requests send
# an empty Connection so upstream connections stay alive (keepalive below).
map $http_upgrade $sf_connection {
    default  upgrade;
    ""       "";
}
