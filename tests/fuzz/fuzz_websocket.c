/* WebSocket message handling without a socket: each input joins a fresh
 * session of the tiny character through the real upgrade
 * (GET /v1/sessions/{id}/ws), then is the client's byte stream of frames
 * (masked, as clients must): wslay's server context reads them through our
 * callbacks (websocket.c) and whole messages reach the session's edit
 * handling (sessions.c: JSON edits, binary pose frames, undo/redo,
 * keyframes, commits to SQLite). The session is deleted afterwards. */
#include <jansson.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fuzz_common.h"
#include "http_session.h"

FUZZ_INITIALIZE_WITH_SERVER

/* POST /v1/sessions for the tiny character: its id into id. */
static int create_session(char *id, size_t cap)
{
    static const char req[] = "POST /v1/sessions HTTP/1.1\r\nHost: f\r\n"
                              "Content-Type: application/json\r\nContent-Length: 21\r\n\r\n"
                              "{\"character\":\"tiny\"}\n";
    sfp_buf reply = fuzz_http_exchange(req, sizeof req - 1);
    sfp_put_u8(&reply, 0);
    const char *body = reply.data ? strstr((const char *)reply.data, "\r\n\r\n") : NULL;
    json_t *doc = body ? json_loads(body + 4, 0, NULL) : NULL;
    const char *s = json_string_value(json_object_get(doc, "id"));
    int ok = s && strlen(s) < cap;
    if (ok)
        strcpy(id, s);
    json_decref(doc);
    sfp_buf_free(&reply);
    return ok;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char id[64];
    if (!create_session(id, sizeof id)) {
        fprintf(stderr, "fuzz_websocket: cannot create a session\n");
        abort();
    }
    sf_conn *c = sf_conn_new_detached(fuzz_server(), &fuzz_http_service);
    if (!c)
        abort();
    char upgrade[256];
    int n = snprintf(upgrade, sizeof upgrade,
                     "GET /v1/sessions/%s/ws?name=fuzz HTTP/1.1\r\nHost: f\r\n"
                     "Upgrade: websocket\r\nConnection: Upgrade\r\n"
                     "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                     "Sec-WebSocket-Version: 13\r\n\r\n", id);
    sfp_buf out = {0};
    if (!sf_conn_pump(c, upgrade, (size_t)n, &out) || c->proto == &sf_http_proto) {
        fprintf(stderr, "fuzz_websocket: the upgrade was refused\n");
        abort();
    }
    sf_conn_pump(c, data, size, &out);
    fuzz_end_input(c, &out);
    return 0;
}
