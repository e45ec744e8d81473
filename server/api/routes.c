/* The HTTP API: which handler answers which method and path. */
#include "routes.h"

#include <http_parser.h>
#include <jansson.h>
#include <stdio.h>
#include <string.h>

#include "api.h"
#include "http_cors.h"
#include "http_request.h"
#include "registry.h"
#include "server.h"
#include "static_files.h"

static int is_get(const sf_http_request *r)
{
    return r->method == HTTP_GET || r->method == HTTP_HEAD;
}

static int path_is(const sf_http_request *r, const char *p)
{
    return r->path_len == strlen(p) && memcmp(r->path, p, r->path_len) == 0;
}

static int action_is(const char *action, const char *end, const char *name)
{
    return action && (size_t)(end - action) == strlen(name) && memcmp(action, name, strlen(name)) == 0;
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
    int animate = action_is(action, end, "animate"), basis = action_is(action, end, "basis.glb");
    const char *table = action_is(action, end, "features.tsv")   ? "features.tsv"
                        : action_is(action, end, "contours.tsv") ? "contours.tsv"
                        : action_is(action, end, "proposal")     ? "proposal"
                                                                 : NULL;
    r->route = animate || action_is(action, end, "pose")        ? SF_ROUTE_POSE
               : basis || action_is(action, end, "mesh")          ? SF_ROUTE_MESH
               : action && !table                                ? SF_ROUTE_OTHER
                                                                 : SF_ROUTE_CHARACTERS;
    if (r->route == SF_ROUTE_OTHER) {
        sf_http_respond_error(c, r, 404, "not found",
                              "routes under a character: /mesh, /pose, /animate, /basis.glb, "
                              "/features.tsv, /contours.tsv, /proposal");
        return;
    }
    if (idl <= 0) {
        sf_http_respond_error(c, r, 404, "unknown character",
                              "GET /v1/characters lists the characters");
        return;
    }
    if (!action) {
        sf_api_character(c, r, decoded);
        return;
    }
    const sf_entry *e = sf_registry_find(c->srv->registry, decoded, (size_t)idl);
    if (table) {
        sf_api_character_tables(c, r, decoded, e, table);
        return;
    }
    const char *allow = r->route == SF_ROUTE_POSE ? "POST" : "GET, HEAD";
    if (r->route == SF_ROUTE_POSE ? r->method != HTTP_POST : !is_get(r)) {
        sf_http_method_not_allowed(c, r, allow);
        return;
    }
    const sf_character_status *st =
        e ? NULL : sf_registry_status(c->srv->registry, decoded, (size_t)idl);
    if (st && atomic_load(&st->state) == SF_CHARACTER_FAILED) {
        sf_http_respond_error(c, r, 503, "character failed to load", st->message);
        return;
    }
    if (st) {
        char why[160];
        snprintf(why, sizeof why, "its status is %s: GET /v1/characters/%s says when it is ready",
                 sf_character_state_name((sf_character_state)atomic_load(&st->state)), st->id);
        sf_http_respond_error(c, r, 409, "character not ready", why);
        return;
    }
    if (!e) {
        sf_http_respond_error(c, r, 404, "unknown character",
                              "GET /v1/characters lists the characters");
        return;
    }
    if (animate)
        sf_api_animate(c, r, e, NULL);
    else if (r->route == SF_ROUTE_POSE)
        sf_api_pose(c, r, e->id, strlen(e->id));
    else if (basis)
        sf_api_basis(c, r, e);
    else
        sf_api_mesh(c, r, e);
}

static void route(sf_conn *c, sf_http_request *r)
{
    static const char prefix[] = "/v1/characters/";
    if (sf_http_cors(c, r))
        return;
    if (path_is(r, "/healthz")) {
        r->route = SF_ROUTE_HEALTHZ;
        if (!is_get(r))
            sf_http_method_not_allowed(c, r, "GET, HEAD");
        else
            sf_api_healthz(c, r);
    } else if (path_is(r, "/metrics")) {
        r->route = SF_ROUTE_METRICS;
        if (!is_get(r))
            sf_http_method_not_allowed(c, r, "GET, HEAD");
        else
            sf_api_metrics(c, r);
    } else if (path_is(r, "/v1/characters")) {
        r->route = SF_ROUTE_CHARACTERS;
        if (r->method == HTTP_POST)
            sf_api_upload(c, r);
        else if (!is_get(r))
            sf_http_method_not_allowed(c, r, "GET, HEAD, POST");
        else
            sf_api_characters(c, r);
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
            sf_api_sessions(c, r);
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
            sf_http_static_file(c, r);
    }
}

const sf_http_handler sf_api_handler = {.on_req = route, .body_limit = sf_api_body_limit};
