/* Characters brought in while the server runs: POST /v1/characters?id=NAME
 * with a glTF binary, PUT /v1/characters/{id}/features.tsv when its
 * topology is no served character's, DELETE /v1/characters/{id}, and the
 * FP tables to download (GET .../features.tsv, .../contours.tsv).
 *
 * The work runs on the server's background thread (character_upload.h), so
 * training never holds up posing; the loop publishes the result. Only the
 * loop changes the registry, which is why uploads are off with --loops. */
#include <http_parser.h>
#include <jansson.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>

#include "api.h"
#include "character_tables.h"
#include "character_upload.h"
#include "compute_pool.h"
#include "file_io.h"
#include "http_negotiate.h"
#include "http_request.h"
#include "media_types.h"
#include "pose_job.h"
#include "server.h"
#include "sessions.h"

typedef struct upload_job {
    sf_job job;       /* job.owner: the connection waiting (?wait=1), else NULL */
    sf_server *srv;
    sf_upload u;
} upload_job;

/* Equal strings, in time that does not depend on where they differ. */
static int same_secret(const char *a, const char *b)
{
    size_t na = strlen(a), nb = strlen(b);
    unsigned char diff = (unsigned char)(na != nb);
    for (size_t i = 0; i < na; i++)
        diff |= (unsigned char)(a[i] ^ b[i % (nb ? nb : 1)]);
    return diff == 0;
}

/* Who may change the characters: a client on this machine, or one that
 * presents --admin-token; else 403 (answered here) and 0. */
static int admin(sf_conn *c, sf_http_request *r)
{
    const char *token = c->srv->cfg.admin_token;
    const char *auth = sf_http_header_value(r, "authorization");
    if (sf_conn_client_is_loopback(c) ||
        (token && auth && strncasecmp(auth, "Bearer ", 7) == 0 && same_secret(auth + 7, token)))
        return 1;
    sf_http_respond_error(c, r, 403, "forbidden",
                          token ? "changing characters needs Authorization: Bearer with the "
                                  "server's --admin-token"
                                : "characters are changed from this machine only (or start the "
                                  "server with --admin-token)");
    return 0;
}

/* Uploads need loop 0's registry to themselves and a folder to keep them. */
static int uploads_on(sf_conn *c, sf_http_request *r)
{
    if (c->srv->cfg.loops > 1 || !c->srv->background || !c->srv->cfg.data_dir) {
        sf_http_respond_error(c, r, 503, "uploads are off",
                              "run sketchfaced without --loops to add characters while it runs");
        return 0;
    }
    return 1;
}

static void uploads_dir(const sf_server *s, char *out, size_t cap)
{
    snprintf(out, cap, "%s/characters", s->cfg.data_dir);
}

json_t *sf_api_status_json(const sf_character_status *st)
{
    return json_pack("{s:s, s:s, s:s, s:b}", "id", st->id, "status",
                     sf_character_state_name((sf_character_state)atomic_load(&st->state)),
                     "message", st->message, "uploaded", st->uploaded);
}

static void respond_status(sf_conn *c, sf_http_request *r, int status, const sf_character_status *st)
{
    char headers[200];
    snprintf(headers, sizeof headers, "Location: /v1/characters/%s\r\n", st->id);
    json_t *doc = sf_api_status_json(st);
    char *text = doc ? json_dumps(doc, JSON_COMPACT) : NULL;
    json_decref(doc);
    if (!text)
        sf_http_respond_error(c, r, 503, "out of memory", "");
    else
        sf_http_respond(c, r, status, SF_MEDIA_JSON, text, strlen(text), headers);
    free(text);
}

static void upload_run(sf_job *job) { sf_upload_run(&((upload_job *)job)->u); }

/* On the loop: publish what the job made, and answer whoever waits. */
static void upload_done(sf_job *job)
{
    upload_job *j = (upload_job *)job;
    sf_upload *u = &j->u;
    sf_registry *reg = j->srv->registry;
    sf_conn *c = job->owner;
    sf_character_status *st = u->status;
    st->busy = 0;
    const sf_entry *served = NULL;
    if (u->outcome == SF_CHARACTER_READY) {
        sf_error err = {0};
        if (sf_registry_add(reg, u->entry, &err) == SF_OK) {
            served = u->entry;
            u->entry = NULL; /* the registry's now */
            st = NULL;       /* dropped with its status */
            fprintf(stderr, "sketchfaced: %s: uploaded and trained in %.2f s%s%s\n", served->id,
                    u->seconds, u->fps_from[0] ? ", feature points from " : "", u->fps_from);
        } else {
            sf_registry_set_status(reg, u->id, SF_CHARACTER_FAILED, 1, err.message);
        }
    } else if (u->outcome == SF_CHARACTER_NEEDS_FEATURES || u->has_features) {
        /* Features that did not fit leave it waiting for better ones. */
        if (u->has_features) {
            char path[4096];
            snprintf(path, sizeof path, "%s/%s.features.tsv", u->dir, u->id);
            remove(path);
        }
        sf_registry_set_status(reg, u->id, SF_CHARACTER_NEEDS_FEATURES, 1, u->err.message);
    } else {
        sf_registry_set_status(reg, u->id, SF_CHARACTER_FAILED, 1, u->err.message);
        fprintf(stderr, "sketchfaced: %s: upload failed: %s\n", u->id, u->err.message);
    }
    if (c) {
        c->job = NULL;
        sf_http_request *r = sf_http_current_request(c);
        if (served)
            sf_http_respond_json(c, r, 201, sf_api_character_json(served));
        else if ((st = sf_registry_status(reg, u->id, strlen(u->id))) &&
                 atomic_load(&st->state) == SF_CHARACTER_NEEDS_FEATURES)
            respond_status(c, r, 202, st);
        else
            sf_http_respond_error(c, r, 422, "character import failed", u->err.message);
    }
    sf_upload_clear(u);
    free(j);
    if (c)
        sf_conn_progress(c);
}

/* A job for id on the background thread, its status busy in state; with
 * wait the connection gets the outcome, else 202 now. */
static void start(sf_conn *c, sf_http_request *r, const char *id, unsigned char *glb, size_t n,
                  int has_features, int wait)
{
    sf_registry *reg = c->srv->registry;
    upload_job *j = calloc(1, sizeof *j);
    sf_character_status *st =
        j ? sf_registry_set_status(reg, id, has_features ? SF_CHARACTER_TRAINING
                                                         : SF_CHARACTER_IMPORTING,
                                   1, "")
          : NULL;
    if (j && st)
        j->u.known = calloc((size_t)reg->n + 1, sizeof *j->u.known);
    if (!j || !st || !j->u.known) {
        free(glb);
        if (j)
            free(j->u.known);
        free(j);
        sf_http_respond_error(c, r, 503, "out of memory", "");
        return;
    }
    st->busy = 1;
    j->srv = c->srv;
    sf_upload *u = &j->u;
    snprintf(u->id, sizeof u->id, "%s", id);
    uploads_dir(c->srv, u->dir, sizeof u->dir);
    u->glb = glb;
    u->glb_len = n;
    u->has_features = has_features;
    u->registry = reg;
    u->status = st;
    for (int i = 0; i < reg->n; i++)
        u->known[u->n_known++] = sf_entry_hold(reg->entries[i]);
    j->job.run = upload_run;
    j->job.done = upload_done;
    if (wait) {
        sf_conn_job_submit_to(c, c->srv->background, &j->job);
    } else {
        respond_status(c, r, 202, st);
        sf_pool_submit(c->srv->background, &j->job);
    }
}

/* ?wait=1: answer when the character is ready (201) or not (202, 422). */
static int wait_param(sf_conn *c, sf_http_request *r, int *wait)
{
    char v[8];
    int found = sf_http_query_param(r, "wait", v, sizeof v);
    *wait = found > 0 && strcmp(v, "1") == 0;
    if (found < 0 || (found > 0 && strcmp(v, "1") != 0 && strcmp(v, "0") != 0)) {
        sf_http_respond_error(c, r, 400, "bad query", "wait= takes 0 or 1");
        return 0;
    }
    return 1;
}

/* Whether id may take a new upload: not served, not a bundled folder's
 * failure, not being worked on. Else answered here. */
static int id_free(sf_conn *c, sf_http_request *r, const char *id)
{
    const sf_registry *reg = c->srv->registry;
    const sf_character_status *st = sf_registry_status(reg, id, strlen(id));
    if (sf_registry_find(reg, id, strlen(id)) || (st && !st->uploaded)) {
        sf_http_respond_error(c, r, 409, "character exists",
                              "that id is taken: DELETE /v1/characters/{id} first (uploaded "
                              "characters only), or pick another");
        return 0;
    }
    if (st && st->busy) {
        sf_http_respond_error(c, r, 409, "upload in progress",
                              "GET /v1/characters/{id} says when it is done");
        return 0;
    }
    return 1;
}

void sf_api_upload(sf_conn *c, sf_http_request *r)
{
    char id[SF_NAME_LEN + 8];
    int wait;
    if (!uploads_on(c, r) || !admin(c, r) || !wait_param(c, r, &wait))
        return;
    int found = sf_http_query_param(r, "id", id, sizeof id);
    if (found <= 0 || !sf_upload_id_valid(id)) {
        sf_http_respond_error(c, r, 400, "bad character id",
                              "POST /v1/characters?id=NAME: NAME 1-63 of A-Z a-z 0-9 . _ -, "
                              "not starting with '.'");
        return;
    }
    const char *type = sf_http_header_value(r, "content-type");
    if (!type || !sf_http_media_is(type, SF_MEDIA_GLB)) {
        sf_http_respond_error(c, r, 415, "unsupported media type",
                              "send the character as a glTF binary (model/gltf-binary): the "
                              "mesh the neutral, each morph target an example pose");
        return;
    }
    /* The container's header, checked now: a wrong file is told at once. */
    const unsigned char *b = r->body;
    uint32_t version = r->body_len >= 12 ? b[4] | b[5] << 8 | (uint32_t)b[6] << 16 | (uint32_t)b[7] << 24 : 0;
    uint32_t length = r->body_len >= 12 ? b[8] | b[9] << 8 | (uint32_t)b[10] << 16 | (uint32_t)b[11] << 24 : 0;
    if (r->body_len < 12 || memcmp(b, "glTF", 4) != 0 || version != 2 || length != r->body_len) {
        sf_http_respond_error(c, r, 400, "not a glTF binary",
                              r->body_len >= 12 && !memcmp(b, "glTF", 4) && length != r->body_len
                                  ? "its header's length is not the body's: truncated?"
                                  : "the body must be a glTF 2.0 binary (.glb)");
        return;
    }
    if (!id_free(c, r, id))
        return;
    unsigned char *glb = malloc(r->body_len);
    if (!glb) {
        sf_http_respond_error(c, r, 503, "out of memory", "");
        return;
    }
    memcpy(glb, r->body, r->body_len);
    char dir[2048];
    uploads_dir(c->srv, dir, sizeof dir);
    sf_upload_remove_files(dir, id); /* a failed earlier upload's leftovers */
    start(c, r, id, glb, r->body_len, 0, wait);
}

/* PUT /v1/characters/{id}/features.tsv: the FPs of an upload waiting for them. */
static void put_features(sf_conn *c, sf_http_request *r, const char *id)
{
    int wait;
    if (!uploads_on(c, r) || !admin(c, r) || !wait_param(c, r, &wait))
        return;
    sf_character_status *st = sf_registry_status(c->srv->registry, id, strlen(id));
    if (!st || atomic_load(&st->state) != SF_CHARACTER_NEEDS_FEATURES || st->busy) {
        sf_http_respond_error(c, r, 409, "no features wanted",
                              "only an upload whose status is needs_features takes a "
                              "features.tsv");
        return;
    }
    char path[4096];
    snprintf(path, sizeof path, "%s/characters/%s.features.tsv", c->srv->cfg.data_dir, id);
    sf_error err = {0};
    if (sf_file_write_atomic(path, r->body, r->body_len, &err) != SF_OK) {
        sf_http_respond_error(c, r, 507, "cannot store the features", err.message);
        return;
    }
    start(c, r, id, NULL, 0, 1, wait);
}

static void delete_character(sf_conn *c, sf_http_request *r, const char *id)
{
    if (!uploads_on(c, r) || !admin(c, r))
        return;
    sf_registry *reg = c->srv->registry;
    const sf_entry *e = sf_registry_find(reg, id, strlen(id));
    const sf_character_status *st = e ? NULL : sf_registry_status(reg, id, strlen(id));
    if (!e && !st) {
        sf_http_respond_error(c, r, 404, "unknown character", "GET /v1/characters lists them");
        return;
    }
    if (e ? !e->uploaded : !st->uploaded) {
        sf_http_respond_error(c, r, 403, "a bundled character",
                              "characters from --characters or --models are not deleted "
                              "through the API: remove their folder or file");
        return;
    }
    if (st && st->busy) {
        sf_http_respond_error(c, r, 409, "upload in progress",
                              "delete it once GET /v1/characters/{id} says ready or failed");
        return;
    }
    int in_use = 0;
    for (int i = 0; e && c->srv->sessions && i < sf_sessions_count(c->srv->sessions); i++)
        in_use += sf_session_entry(sf_sessions_at(c->srv->sessions, i)) == e;
    if (in_use) {
        char why[160];
        snprintf(why, sizeof why, "%d session%s pose it: DELETE /v1/sessions/{id} first", in_use,
                 in_use == 1 ? "" : "s");
        sf_http_respond_error(c, r, 409, "character in use", why);
        return;
    }
    char dir[2048];
    uploads_dir(c->srv, dir, sizeof dir);
    sf_upload_remove_files(dir, id);
    if (e)
        sf_registry_remove(reg, id); /* its jobs in flight finish with it */
    else
        sf_registry_drop_status(reg, id);
    fprintf(stderr, "sketchfaced: %s: deleted\n", id);
    sf_http_respond(c, r, 204, SF_MEDIA_JSON, NULL, 0, NULL);
}

/* GET .../features.tsv or .../contours.tsv of a served character. */
static void get_table(sf_conn *c, sf_http_request *r, const sf_entry *e, int contours)
{
    char *text = NULL;
    size_t n = 0;
    FILE *f = open_memstream(&text, &n);
    int ok = f && (contours ? sf_character_write_contours(&e->model.character, f)
                            : sf_character_write_features(&e->model.character, f)) == 0;
    ok = f && fclose(f) == 0 && ok;
    if (ok)
        sf_http_respond(c, r, 200, "text/tab-separated-values; charset=utf-8", text, n, NULL);
    else
        sf_http_respond_error(c, r, 503, "out of memory", "");
    free(text);
}

/* The stored proposal of an upload waiting for its FPs (character_upload.c):
 * 1 if it was sent. */
static int send_proposal(sf_conn *c, sf_http_request *r, const char *id, int json)
{
    char dir[2048], path[4096];
    uploads_dir(c->srv, dir, sizeof dir);
    snprintf(path, sizeof path, "%s/%s%s", dir, id, json ? ".proposal.json" : ".proposed.tsv");
    size_t n;
    sf_error err = {0};
    unsigned char *text = sf_file_read_all(path, &n, &err);
    if (!text)
        return 0;
    sf_http_respond(c, r, 200, json ? SF_MEDIA_JSON : "text/tab-separated-values; charset=utf-8",
                    text, n, json ? NULL : "X-Sketchface-Proposed: 1\r\n");
    free(text);
    return 1;
}

void sf_api_character_tables(sf_conn *c, sf_http_request *r, const char *id, const sf_entry *e,
                             const char *table)
{
    int contours = strcmp(table, "contours.tsv") == 0, proposal = !strcmp(table, "proposal");
    const sf_character_status *st = e ? NULL : sf_registry_status(c->srv->registry, id, strlen(id));
    int waiting = st && atomic_load(&st->state) == SF_CHARACTER_NEEDS_FEATURES && !st->busy;
    if (r->method == HTTP_PUT && !contours && !proposal) {
        put_features(c, r, id);
    } else if (r->method != HTTP_GET && r->method != HTTP_HEAD) {
        sf_http_method_not_allowed(c, r, contours || proposal ? "GET, HEAD" : "GET, HEAD, PUT");
    } else if (proposal) { /* the JSON to check them by */
        if (!waiting || !send_proposal(c, r, id, 1))
            sf_http_respond_error(c, r, 404, "no proposal",
                                  "only an upload waiting for its feature points "
                                  "(needs_features) whose face aligns with a served one has "
                                  "proposed ones");
    } else if (waiting && !contours && send_proposal(c, r, id, 0)) {
        /* its FPs as proposed: a features.tsv to PUT back as it is or edited */
    } else if (!e) {
        if (st)
            respond_status(c, r, 409, st);
        else
            sf_http_respond_error(c, r, 404, "unknown character", "GET /v1/characters lists them");
    } else {
        get_table(c, r, e, contours);
    }
}

void sf_api_character(sf_conn *c, sf_http_request *r, const char *id)
{
    if (r->method == HTTP_DELETE) {
        delete_character(c, r, id);
        return;
    }
    if (r->method != HTTP_GET && r->method != HTTP_HEAD) {
        sf_http_method_not_allowed(c, r, "GET, HEAD, DELETE");
        return;
    }
    const sf_registry *reg = c->srv->registry;
    const sf_entry *e = sf_registry_find(reg, id, strlen(id));
    const sf_character_status *st = e ? NULL : sf_registry_status(reg, id, strlen(id));
    if (e) {
        sf_http_respond_json(c, r, 200, sf_api_character_json(e));
    } else if (st && atomic_load(&st->state) == SF_CHARACTER_FAILED) {
        json_t *doc = sf_api_status_json(st);
        json_object_set_new(doc, "error", json_string("character failed to load"));
        json_object_set_new(doc, "detail", json_string(st->message));
        sf_http_respond_json(c, r, 503, doc);
    } else if (st) {
        sf_http_respond_json(c, r, 200, sf_api_status_json(st));
    } else {
        sf_http_respond_error(c, r, 404, "unknown character", "GET /v1/characters lists them");
    }
}

size_t sf_api_body_limit(const sf_conn *c, const sf_http_request *r)
{
    static const char path[] = "/v1/characters";
    int upload = r->method == HTTP_POST && r->path_len == sizeof path - 1 &&
                 memcmp(r->path, path, sizeof path - 1) == 0;
    return upload ? c->srv->cfg.max_upload_bytes : c->srv->cfg.max_body_bytes;
}
