/* /v1/sessions: create, list, read and delete shared sessions, join one
 * over WebSocket, and a session's keyframes as an animation. The sessions
 * themselves are sessions/sessions.c. */
#include "api.h"

#include <http_parser.h>
#include <jansson.h>
#include <string.h>

#include "http_negotiate.h"
#include "http_request.h"
#include "media_types.h"
#include "mesh_formats.h"
#include "pose_service.h"
#include "pose_json.h"
#include "server.h"
#include "sessions.h"

/* A client-proposed id: it goes into URLs and the database as is. */
static int session_id_valid(const char *id)
{
    size_t n = strlen(id);
    return n >= 1 && n <= 32 &&
           strspn(id, "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_-") == n;
}

/* POST /v1/sessions. The id is random, named after this server's
 * --instance-name where it has one (a proxy routes the session home by it:
 * deploy/nginx), unless the request proposes one in X-Sketchface-Session-Id
 * (a proxy hashing ids it chose itself; the bundled nginx config drops it). */
static void create_session(sf_conn *c, sf_http_request *r)
{
    sf_sessions *all = c->srv->sessions;
    const char *proposed = sf_http_header_value(r, "x-sketchface-session-id");
    json_error_t je;
    json_t *doc = json_loadb((const char *)r->body, r->body_len, SF_JSON_DECODE_FLAGS, &je);
    const char *character = doc ? json_string_value(json_object_get(doc, "character")) : NULL;
    const sf_entry *e = character ? sf_registry_find(c->srv->registry, character, strlen(character))
                                  : NULL;
    sf_session *s;
    sf_error err = {0};
    if (!character) {
        sf_http_respond_error(c, r, 400, "bad request", "the body must be {\"character\": ID}");
    } else if (!e) {
        sf_http_respond_error(c, r, 404, "unknown character",
                              "GET /v1/characters lists the characters");
    } else if (proposed && !session_id_valid(proposed)) {
        sf_http_respond_error(c, r, 400, "bad session id",
                              "X-Sketchface-Session-Id must be 1-32 of A-Z a-z 0-9 _ -");
    } else if (proposed && sf_sessions_find(all, proposed, strlen(proposed))) {
        sf_http_respond_error(c, r, 409, "session exists", "propose another X-Sketchface-Session-Id");
    } else if (sf_sessions_count(all) >= c->srv->cfg.max_sessions) {
        sf_http_respond_error(c, r, 503, "too many sessions", "delete one, or raise --max-sessions");
    } else if (sf_sessions_create(all, e, proposed, &s, &err) != SF_OK) {
        sf_http_respond_error(c, r, err.code == SF_ERR_NOMEM ? 503 : 500,
                              "cannot create a session", err.message);
    } else {
        char ws[SF_SESSION_ID_CAP + 32];
        snprintf(ws, sizeof ws, "/v1/sessions/%s/ws", sf_session_id(s));
        sf_http_respond_json(c, r, 201, json_pack("{s:s, s:s, s:s}", "id", sf_session_id(s),
                                                  "character", e->id, "ws", ws));
    }
    json_decref(doc);
}

static void list_sessions(sf_conn *c, sf_http_request *r)
{
    const sf_sessions *all = c->srv->sessions;
    json_t *list = json_array();
    for (int i = 0; i < sf_sessions_count(all); i++) {
        const sf_session *s = sf_sessions_at(all, i);
        json_array_append_new(list, json_pack("{s:s, s:s, s:I, s:i}", "id", sf_session_id(s),
                                              "character", sf_session_entry(s)->id, "seq",
                                              (json_int_t)sf_session_seq(s), "participants",
                                              sf_session_n_participants(s)));
    }
    sf_http_respond_json(c, r, 200, json_pack("{s:o}", "sessions", list));
}

static void delete_session(sf_conn *c, sf_http_request *r, sf_session *s)
{
    sf_error err = {0};
    if (sf_sessions_delete(c->srv->sessions, s, &err) != SF_OK)
        sf_http_respond_error(c, r, 500, "cannot delete the session", err.message);
    else
        sf_http_respond(c, r, 204, SF_MEDIA_JSON, NULL, 0, NULL);
}

/* GET /v1/sessions/{id}/ws[?name=NAME&mesh=stream|weights] */
static void join(sf_conn *c, sf_http_request *r, sf_session *s)
{
    if (sf_session_n_participants(s) >= c->srv->cfg.max_participants) {
        sf_http_respond_error(c, r, 503, "session full", "raise --max-participants");
        return;
    }
    int stream = sf_api_mesh_stream(c, r, 1, 1); /* SF_SESSION_MESH_* */
    if (stream < 0)
        return;
    char name[64] = "";
    if (sf_http_query_param(r, "name", name, sizeof name) < 0)
        name[0] = 0; /* a malformed name: a guest */
    int status = sf_session_join(c, r, s, stream, name);
    if (status == 503)
        sf_http_respond_error(c, r, 503, "out of memory", "");
    else if (status)
        sf_http_respond_error(c, r, status, status == 426 ? "upgrade required" : "bad handshake",
                              "a WebSocket upgrade (version 13) is expected here");
}

/* The session's current mesh, as its participants see it (a pose's region
 * coefficients included: posing its FPs again would not give it), in the
 * mesh route's types; ?gltf=plain as there. */
static void session_mesh(sf_conn *c, sf_http_request *r, const sf_session *s)
{
    static const char *const offers[] = {SF_MEDIA_DRACO, SF_MEDIA_RAW, SF_MEDIA_OBJ, SF_MEDIA_GLB};
    int f = sf_http_negotiate(sf_http_header_value(r, "accept"), offers, 4);
    if (f < 0) {
        sf_http_respond_error(c, r, 406, "not acceptable",
                              "meshes come as application/x-draco, application/octet-stream, "
                              "model/obj or model/gltf-binary");
        return;
    }
    int plain = sf_api_gltf_plain(c, r, f == SF_MESH_FORMAT_GLB);
    if (plain < 0)
        return;
    sfp_buf mesh = {0};
    sf_error err = {0};
    if (sf_mesh_encode(sf_session_entry(s), sf_session_vertices(s),
                       plain ? SF_MESH_FORMAT_GLB_PLAIN : (sf_mesh_format)f, &mesh, &err) != SF_OK)
        sf_http_respond_error(c, r, sf_status_of(err.code), "mesh encoding failed", err.message);
    else
        sf_http_respond(c, r, 200, offers[f], mesh.data, mesh.len, "Vary: Accept\r\n");
    sfp_buf_free(&mesh);
}

/* The session's keyframes as an animation (api_animate.c). */
static void session_animation(sf_conn *c, sf_http_request *r, const sf_session *s)
{
    sf_keyframes k;
    sf_error err = {0};
    if (sf_session_n_keyframes(s) == 0) {
        sf_http_respond_error(c, r, 404, "no keyframes", "add keyframes to the session first");
        return;
    }
    if (sf_session_keyframes(s, &k, &err) != SF_OK) {
        sf_http_respond_error(c, r, 503, "out of memory", err.message);
        return;
    }
    sf_api_animate(c, r, sf_session_entry(s), &k);
    sf_keyframes_free(&k);
}

void sf_api_sessions(sf_conn *c, sf_http_request *r)
{
    sf_sessions *all = c->srv->sessions;
    static const char prefix[] = "/v1/sessions";
    const char *rest = r->path + sizeof prefix - 1, *end = r->path + r->path_len;
    r->route = SF_ROUTE_SESSIONS;
    if (rest == end) {
        if (r->method == HTTP_POST)
            create_session(c, r);
        else if (r->method == HTTP_GET || r->method == HTTP_HEAD)
            list_sessions(c, r);
        else
            sf_http_method_not_allowed(c, r, "GET, HEAD, POST");
        return;
    }
    if (*rest != '/') {
        sf_http_respond_error(c, r, 404, "not found", "no such route");
        return;
    }
    const char *id = rest + 1, *slash = memchr(id, '/', (size_t)(end - id));
    sf_session *s = sf_sessions_find(all, id, (size_t)((slash ? slash : end) - id));
    const char *action = slash ? slash + 1 : NULL;
    size_t action_len = action ? (size_t)(end - action) : 0;
    if (!s) {
        if (sf_sessions_unreadable(all, id, (size_t)((slash ? slash : end) - id)))
            sf_http_respond_error(c, r, 503, "session not restored",
                                  "its stored state could not be read at start (see the server "
                                  "log); the other sessions serve");
        else
            sf_http_respond_error(c, r, 404, "unknown session", "POST /v1/sessions creates one");
    } else if (!action) {
        if (r->method == HTTP_DELETE)
            delete_session(c, r, s);
        else if (r->method == HTTP_GET || r->method == HTTP_HEAD)
            sf_http_respond_json(c, r, 200, sf_session_json(s));
        else
            sf_http_method_not_allowed(c, r, "GET, HEAD, DELETE");
    } else if (action_len == 2 && !memcmp(action, "ws", 2) && r->method == HTTP_GET) {
        join(c, r, s);
    } else if (action_len == 5 && !memcmp(action, "poses", 5) &&
               (r->method == HTTP_GET || r->method == HTTP_HEAD)) {
        sf_http_respond_json(c, r, 200, sf_session_poses_json(s));
    } else if (action_len == 4 && !memcmp(action, "mesh", 4) &&
               (r->method == HTTP_GET || r->method == HTTP_HEAD)) {
        session_mesh(c, r, s);
    } else if (((action_len == 9 && !memcmp(action, "animation", 9)) ||
                (action_len == 13 && !memcmp(action, "animation.glb", 13))) &&
               (r->method == HTTP_GET || r->method == HTTP_HEAD)) {
        session_animation(c, r, s);
    } else {
        sf_http_respond_error(c, r, 404, "not found",
                              "routes of a session: /ws (WebSocket), /mesh, /animation, "
                              "/animation.glb");
    }
}
