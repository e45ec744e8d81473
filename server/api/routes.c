#include "routes.h"

#include <http_parser.h>
#include <jansson.h>
#include <stdlib.h>
#include <string.h>

#include "http_cors.h"
#include "http_negotiate.h"
#include "mesh_formats.h"
#include "pose_frames.h"
#include "server.h"
#include "sessions.h"

static int hexval(char ch)
{
    return ch >= '0' && ch <= '9' ? ch - '0'
           : ch >= 'a' && ch <= 'f' ? ch - 'a' + 10
           : ch >= 'A' && ch <= 'F' ? ch - 'A' + 10 : -1;
}

int sf_url_decode(const char *src, size_t n, char *dst, size_t cap, int plus_is_space)
{
    size_t o = 0;
    for (size_t i = 0; i < n; i++) {
        int ch = (unsigned char)src[i];
        if (ch == '%') {
            if (i + 2 >= n) /* needs two hex digits */
                return -1;
            int hi = hexval(src[i + 1]), lo = hexval(src[i + 2]);
            if (hi < 0 || lo < 0 || (hi | lo) == 0)
                return -1;
            ch = hi * 16 + lo;
            i += 2;
        } else if (ch == '+' && plus_is_space) {
            ch = ' ';
        }
        if (o + 1 >= cap)
            return -1;
        dst[o++] = (char)ch;
    }
    dst[o] = 0;
    return (int)o;
}

int sf_http_query_param(const sf_http_request *r, const char *key, char *out, size_t cap)
{
    if (!r->query) /* NULL + 0 is undefined: no query, no parameter */
        return 0;
    size_t kl = strlen(key);
    for (const char *p = r->query, *end = r->query + r->query_len; p < end;) {
        const char *amp = memchr(p, '&', (size_t)(end - p));
        const char *stop = amp ? amp : end;
        if ((size_t)(stop - p) > kl && memcmp(p, key, kl) == 0 && p[kl] == '=')
            return sf_url_decode(p + kl + 1, (size_t)(stop - p - kl - 1), out, cap, 1) < 0 ? -1 : 1;
        p = stop + 1;
    }
    return 0;
}

int sf_http_mesh_stream(sf_conn *c, sf_http_request *r, int is_draco)
{
    char v[16];
    int found = sf_http_query_param(r, "mesh", v, sizeof v);
    if (found == 0 || (found > 0 && strcmp(v, "full") == 0))
        return 0;
    if (found < 0 || strcmp(v, "stream") != 0) {
        sf_http_respond_error(c, r, 400, "bad query", "mesh= takes full or stream");
        return -1;
    }
    if (!is_draco) {
        sf_http_respond_error(c, r, 406, "not acceptable",
                              "mesh=stream replies are application/x-draco (a point cloud)");
        return -1;
    }
    return 1;
}

static json_t *character_json(const sf_entry *e)
{
    const sf_character *c = &e->model.character;
    json_t *fps = json_array(), *poses = json_array();
    for (int f = 0; f < c->n_features; f++) {
        const sf_feature *ft = &c->features[f];
        json_array_append_new(fps, json_pack("{s:s, s:s, s:s, s:b, s:b}", "id", ft->id, "name",
                                             ft->name, "group", c->groups[ft->group].name,
                                             "sketchable", ft->sketchable, "boundary",
                                             ft->boundary));
    }
    for (int p = 0; p < c->n_poses; p++)
        json_array_append_new(poses, json_string(c->pose_names[p]));
    return json_pack("{s:s, s:i, s:i, s:o, s:o}", "id", e->id, "vertices", c->n_vertices, "faces",
                     c->n_faces, "feature_points", fps, "poses", poses);
}

static void get_characters(sf_conn *c, sf_http_request *r)
{
    const sf_registry *reg = &c->srv->registry;
    json_t *list = json_array();
    for (int i = 0; i < reg->n; i++)
        json_array_append_new(list, character_json(&reg->entries[i]));
    sf_http_respond_json(c, r, 200, json_pack("{s:o}", "characters", list));
}

static const char *const mesh_offers[] = {"application/x-draco", "application/octet-stream",
                                          "model/obj", "model/gltf-binary"};

static void get_mesh(sf_conn *c, sf_http_request *r, const sf_entry *e)
{
    char pose_name[128];
    int found = sf_http_query_param(r, "pose", pose_name, sizeof pose_name);
    if (found < 0) {
        sf_http_respond_error(c, r, 400, "bad query", "pose=NAME must be URL-encoded");
        return;
    }
    int pose = found ? sf_entry_pose_index(e, pose_name, strlen(pose_name)) : 0;
    if (pose < 0) {
        sf_http_respond_error(c, r, 404, "unknown pose",
                              "GET /v1/characters lists each character's poses");
        return;
    }
    int f = sf_http_negotiate(sf_http_header_value(r, "accept"), mesh_offers, 4);
    if (f < 0) {
        sf_http_respond_error(c, r, 406, "not acceptable",
                              "meshes come as application/x-draco, application/octet-stream, "
                              "model/obj or model/gltf-binary");
        return;
    }
    int stream = sf_http_mesh_stream(c, r, f == SF_MESH_FORMAT_DRACO);
    if (stream < 0)
        return;
    sf_error err = {0};
    sfp_buf mesh = {0};
    if (sf_training_pose_encode(e, pose, stream ? SF_MESH_FORMAT_DRACO_STREAM_RAW : (sf_mesh_format)f,
                                &mesh, &err) != SF_OK)
        sf_http_respond_error(c, r, sf_status_of(err.code), "mesh encoding failed", err.message);
    else
        sf_http_respond(c, r, 200, mesh_offers[f], mesh.data, mesh.len,
                        stream ? "Vary: Accept\r\nX-Sketchface-Mesh: stream\r\n"
                               : "Vary: Accept\r\n");
    sfp_buf_free(&mesh);
}

static void get_metrics(sf_conn *c, sf_http_request *r)
{
    sfp_buf text = {0};
    sf_metrics_render(&c->srv->metrics, &text);
    if (text.failed)
        sf_http_respond_error(c, r, 503, "out of memory", "");
    else
        sf_http_respond(c, r, 200, "text/plain; version=0.0.4", text.data, text.len, NULL);
    sfp_buf_free(&text);
}

static int is_get(const sf_http_request *r)
{
    return r->method == HTTP_GET || r->method == HTTP_HEAD;
}

static int path_is(const sf_http_request *r, const char *p)
{
    return r->path_len == strlen(p) && memcmp(r->path, p, r->path_len) == 0;
}

/* /v1/characters/{id}[/{action}] */
static void character_routes(sf_conn *c, sf_http_request *r)
{
    static const char prefix[] = "/v1/characters/";
    const char *id = r->path + sizeof prefix - 1;
    const char *end = r->path + r->path_len;
    const char *slash = memchr(id, '/', (size_t)(end - id));
    const char *action = slash ? slash + 1 : NULL;
    char decoded[128];
    int idl = sf_url_decode(id, (size_t)((slash ? slash : end) - id), decoded, sizeof decoded, 0);
    int animate = action && (size_t)(end - action) == 7 && memcmp(action, "animate", 7) == 0;
    r->route = animate || (action && (size_t)(end - action) == 4 && memcmp(action, "pose", 4) == 0)
                   ? SF_ROUTE_POSE
               : action && (size_t)(end - action) == 4 && memcmp(action, "mesh", 4) == 0
                   ? SF_ROUTE_MESH
               : action ? SF_ROUTE_OTHER : SF_ROUTE_CHARACTERS;
    if (r->route == SF_ROUTE_OTHER) {
        sf_http_respond_error(c, r, 404, "not found", "routes under a character: /mesh, /pose, /animate");
        return;
    }
    const char *allow = r->route == SF_ROUTE_POSE ? "POST" : "GET, HEAD";
    if (r->route == SF_ROUTE_POSE ? r->method != HTTP_POST : !is_get(r)) {
        sf_http_method_not_allowed(c, r, allow);
        return;
    }
    const sf_entry *e = idl > 0 ? sf_registry_find(&c->srv->registry, decoded, (size_t)idl) : NULL;
    if (!e) {
        sf_http_respond_error(c, r, 404, "unknown character",
                              "GET /v1/characters lists the characters");
        return;
    }
    if (animate)
        sf_api_animate(c, r, e, NULL);
    else if (r->route == SF_ROUTE_POSE)
        sf_api_pose(c, r, e->id, strlen(e->id));
    else if (r->route == SF_ROUTE_MESH)
        get_mesh(c, r, e);
    else
        sf_http_respond_json(c, r, 200, character_json(e));
}

void sf_http_route(sf_conn *c, sf_http_request *r)
{
    static const char prefix[] = "/v1/characters/";
    if (sf_http_cors(c, r))
        return;
    if (path_is(r, "/healthz")) {
        r->route = SF_ROUTE_HEALTHZ;
        if (!is_get(r))
            sf_http_method_not_allowed(c, r, "GET, HEAD");
        else if (c->srv->draining)
            sf_http_respond_error(c, r, 503, "draining", "the server is shutting down");
        else {
            json_t *doc = json_pack("{s:s, s:i, s:s*}", "status", "ok", "characters",
                                    c->srv->registry.n, "instance", c->srv->cfg.instance_name);
            if (doc && c->srv->cfg.loops > 1) /* which loop answered (--loops) */
                json_object_set_new(doc, "loop", json_integer(c->srv->loop_index));
            sf_http_respond_json(c, r, 200, doc);
        }
    } else if (path_is(r, "/metrics")) {
        r->route = SF_ROUTE_METRICS;
        if (!is_get(r))
            sf_http_method_not_allowed(c, r, "GET, HEAD");
        else
            get_metrics(c, r);
    } else if (path_is(r, "/v1/characters")) {
        r->route = SF_ROUTE_CHARACTERS;
        if (!is_get(r))
            sf_http_method_not_allowed(c, r, "GET, HEAD");
        else
            get_characters(c, r);
    } else if (r->path_len > sizeof prefix - 1 &&
               memcmp(r->path, prefix, sizeof prefix - 1) == 0) {
        character_routes(c, r);
    } else if (r->path_len >= 12 && memcmp(r->path, "/v1/sessions", 12) == 0 &&
               (r->path_len == 12 || r->path[12] == '/')) {
        if (c->srv->cfg.loops > 1) {
            r->route = SF_ROUTE_SESSIONS;
            sf_http_respond_error(c, r, 503, "shared sessions are off in --loops mode",
                                  "the kernel spreads connections over the loops, and a session's "
                                  "clients must share one: run sketchfaced without --loops");
        } else {
            sf_http_sessions(c, r);
        }
    } else if (r->path_len >= 3 && memcmp(r->path, "/v1", 3) == 0 &&
               (r->path_len == 3 || r->path[3] == '/')) {
        r->route = SF_ROUTE_OTHER;
        sf_http_respond_error(c, r, 404, "not found",
                              "API routes: /v1/characters, /v1/characters/{id}/mesh, "
                              "/v1/characters/{id}/pose");
    } else {
        r->route = SF_ROUTE_STATIC;
        if (!is_get(r))
            sf_http_method_not_allowed(c, r, "GET, HEAD");
        else
            sf_static_file(c, r);
    }
}
