/* The public calls: connection lifetime, one retry on a stale connection,
 * and each request over either transport. */
#include <stdlib.h>
#include <string.h>

#include "sfc_internal.h"

sfc_client *sfc_connect(const char *addr, int port, sfc_transport transport,
                        int timeout_ms, sfc_error *err)
{
    if (transport != SFC_HTTP && transport != SFC_BINARY) {
        sfc_fail(err, SFC_ERR_INVALID, "unknown transport %d", (int)transport);
        return NULL;
    }
    sfc_client *c = calloc(1, sizeof *c);
    if (!c) {
        sfc_fail(err, SFC_ERR_NOMEM, "out of memory");
        return NULL;
    }
    c->fd = -1;
    c->transport = transport;
    c->next_id = 1;
    sfc_set_timeout(c, timeout_ms);
    if (sfc_parse_address(addr, port, &c->addr, &c->addr_len, c->host, err) != SFC_OK ||
        sfc_sock_connect(c, sfc_now_ms() + c->timeout_ms, err) != SFC_OK) {
        free(c);
        return NULL;
    }
    return c;
}

void sfc_close(sfc_client *c)
{
    if (!c)
        return;
    sfc_sock_close(c);
    free(c);
}

void sfc_set_timeout(sfc_client *c, int timeout_ms)
{
    c->timeout_ms = timeout_ms > 0 ? timeout_ms : SFC_DEFAULT_TIMEOUT_MS;
}

sfc_transport sfc_client_transport(const sfc_client *c)
{
    return c->transport;
}

/* One exchange on the connection; ctx carries the request and the result. */
typedef sfc_code (*exchange_fn)(sfc_client *c, void *ctx, int64_t deadline, sfc_error *err);

static sfc_code run(sfc_client *c, exchange_fn f, void *ctx, sfc_error *err)
{
    int64_t deadline = sfc_now_ms() + c->timeout_ms;
    for (int attempt = 0;; attempt++) {
        sfc_code rc;
        if (c->fd < 0 && (rc = sfc_sock_connect(c, deadline, err)) != SFC_OK)
            return rc;
        int reused = c->reused;
        c->got_reply_bytes = 0;
        rc = f(c, ctx, deadline, err);
        if (rc == SFC_OK || rc == SFC_ERR_SERVER)
            return rc; /* the reply was read whole: the connection is in step */
        sfc_sock_close(c);
        /* A kept-alive connection the server had already closed: retry once
         * on a fresh one (every request is free of side effects). */
        if (rc == SFC_ERR_IO && reused && !c->got_reply_bytes && attempt == 0)
            continue;
        return rc;
    }
}

static uint32_t next_id(sfc_client *c)
{
    uint32_t id = c->next_id++;
    if (c->next_id == 0)
        c->next_id = 1;
    return id;
}

static sfc_code check_buf(const sfp_buf *b, sfc_error *err)
{
    return b->failed ? sfc_fail(err, SFC_ERR_NOMEM, "out of memory for the request") : SFC_OK;
}

/* ---- character list ---- */

static sfc_code list_exchange(sfc_client *c, void *ctx, int64_t deadline, sfc_error *err)
{
    sfc_characters *out = ctx;
    sfp_buf b = {0};
    sfc_code rc;
    if (c->transport == SFC_BINARY) {
        uint32_t id = next_id(c);
        sfp_frame_end(&b, sfp_frame_begin(&b, SFP_LIST_CHARACTERS, id));
        unsigned char *payload;
        size_t n;
        if ((rc = check_buf(&b, err)) != SFC_OK ||
            (rc = sfc_binary_call(c, &b, id, SFP_CHARACTERS, &payload, &n, deadline, err)) !=
                SFC_OK)
            goto done;
        sfp_characters pc;
        sfp_status st = sfp_decode_characters(payload, n, &pc);
        if (st != SFP_OK) {
            rc = sfc_fail(err, SFC_ERR_PROTOCOL, "character list: %s", sfp_status_message(st));
        } else {
            rc = sfc_characters_from_proto(&pc, out, err);
            sfp_characters_free(&pc);
        }
        free(payload);
    } else {
        sfc_http_write_request(&b, "GET", "/v1/characters", c->host, "application/json", NULL,
                               NULL, 0);
        sfc_http_response r;
        if ((rc = check_buf(&b, err)) != SFC_OK ||
            (rc = sfc_http_call(c, &b, &r, deadline, err)) != SFC_OK)
            goto done;
        if (r.status != 200)
            rc = sfc_http_error(&r, err);
        else
            rc = sfc_characters_from_json((const char *)r.body, r.body_len, out, err);
        sfc_http_response_free(&r);
    }
done:
    sfp_buf_free(&b);
    return rc;
}

sfc_code sfc_list_characters(sfc_client *c, sfc_characters *out, sfc_error *err)
{
    memset(out, 0, sizeof *out);
    return run(c, list_exchange, out, err);
}

/* ---- posing ---- */

typedef struct pose_ctx {
    const char *character;
    const sfp_pose_request *req;
    uint16_t flags;
    sfc_pose_result *out;
} pose_ctx;

static sfc_code decode_pose_reply(unsigned char *payload, size_t n, uint8_t version,
                                  sfc_pose_result *out, sfc_error *err)
{
    sfp_status st = sfp_decode_pose_reply_version(payload, n, version, &out->reply);
    if (st != SFP_OK) {
        memset(&out->reply, 0, sizeof out->reply);
        return sfc_fail(err, SFC_ERR_PROTOCOL, "pose reply: %s", sfp_status_message(st));
    }
    return SFC_OK;
}

static sfc_code pose_exchange(sfc_client *c, void *ctx, int64_t deadline, sfc_error *err)
{
    pose_ctx *x = ctx;
    sfp_pose_request req = *x->req;
    sfp_buf b = {0}, frame = {0};
    sfc_code rc;
    uint32_t id = next_id(c);
    if (c->transport == SFC_BINARY) {
        req.character.s = x->character;
        req.character.len = (uint16_t)strlen(x->character);
        sfp_encode_pose_request(&b, id, &req);
        sfp_frame_set_flags(&b, 0, x->flags);
        unsigned char *payload;
        size_t n;
        if ((rc = check_buf(&b, err)) != SFC_OK ||
            (rc = sfc_binary_call(c, &b, id, SFP_POSE_REPLY, &payload, &n, deadline, err)) !=
                SFC_OK)
            goto done;
        if ((rc = decode_pose_reply(payload, n, c->reply_version, x->out, err)) == SFC_OK)
            x->out->payload_ = payload;
        else
            free(payload);
    } else {
        req.character.s = ""; /* the URL names it */
        req.character.len = 0;
        sfp_encode_pose_request(&frame, id, &req);
        sfp_frame_set_flags(&frame, 0, x->flags);
        sfp_buf path = {0};
        sfp_put_bytes(&path, "/v1/characters/", 15);
        sfc_http_put_escaped(&path, x->character);
        sfp_put_bytes(&path, "/pose", 6); /* with the NUL */
        if ((rc = check_buf(&path, err)) == SFC_OK && (rc = check_buf(&frame, err)) == SFC_OK)
            sfc_http_write_request(&b, "POST", (const char *)path.data, c->host,
                                   "application/x-sketchface", "application/x-sketchface",
                                   frame.data, frame.len);
        sfp_buf_free(&path);
        if (rc != SFC_OK)
            goto done;
        sfc_http_response r;
        if ((rc = check_buf(&b, err)) != SFC_OK ||
            (rc = sfc_http_call(c, &b, &r, deadline, err)) != SFC_OK)
            goto done;
        sfp_header h;
        if (r.status != 200) {
            rc = sfc_http_error(&r, err);
        } else if (sfp_header_decode(r.body, r.body_len, SFC_MAX_REPLY, &h) != SFP_OK ||
                   h.length != r.body_len - SFP_HEADER_SIZE) {
            rc = sfc_fail(err, SFC_ERR_PROTOCOL,
                          "pose reply: the %zu-byte body is not one protocol frame (%s)",
                          r.body_len, r.content_type[0] ? r.content_type : "no content type");
        } else if (h.type == SFP_ERROR) {
            rc = sfc_http_error(&r, err);
        } else if (h.type != SFP_POSE_REPLY) {
            rc = sfc_fail(err, SFC_ERR_PROTOCOL, "pose reply: a frame of type 0x%02x", h.type);
        } else if ((rc = decode_pose_reply(r.body + SFP_HEADER_SIZE, h.length, h.version, x->out,
                                           err)) == SFC_OK) {
            x->out->payload_ = r.body;
            r.body = NULL;
        }
        sfc_http_response_free(&r);
    }
done:
    sfp_buf_free(&b);
    sfp_buf_free(&frame);
    return rc;
}

static sfc_code check_character(const char *character, sfc_error *err)
{
    if (!character || !*character)
        return sfc_fail(err, SFC_ERR_INVALID, "no character given");
    if (strlen(character) > 255)
        return sfc_fail(err, SFC_ERR_INVALID, "character id over 255 bytes");
    return SFC_OK;
}

sfc_code sfc_pose(sfc_client *c, const char *character, const sfp_pose_request *req,
                  sfc_pose_result *out, sfc_error *err)
{
    return sfc_pose_flags(c, character, req, 0, out, err);
}

sfc_code sfc_pose_flags(sfc_client *c, const char *character, const sfp_pose_request *req,
                        uint16_t flags, sfc_pose_result *out, sfc_error *err)
{
    memset(out, 0, sizeof *out);
    if (!req)
        return sfc_fail(err, SFC_ERR_INVALID, "no request given");
    char from_req[256];
    if (!character && req->character.s) {
        if (req->character.len >= sizeof from_req)
            return sfc_fail(err, SFC_ERR_INVALID, "character id over 255 bytes");
        memcpy(from_req, req->character.s, req->character.len);
        from_req[req->character.len] = '\0';
        character = from_req;
    }
    sfc_code rc = check_character(character, err);
    if (rc != SFC_OK)
        return rc;
    if ((req->n_strokes && !req->strokes) || (req->n_fixed && !req->fixed))
        return sfc_fail(err, SFC_ERR_INVALID, "request counts strokes or FPs it does not hold");
    for (int s = 0; s < req->n_strokes; s++)
        if (req->strokes[s].n && !req->strokes[s].uv)
            return sfc_fail(err, SFC_ERR_INVALID, "stroke %d has no points", s);
    pose_ctx x = {character, req, flags, out};
    return run(c, pose_exchange, &x, err);
}

void sfc_pose_result_free(sfc_pose_result *r)
{
    if (!r)
        return;
    if (r->payload_)
        sfp_pose_reply_free(&r->reply);
    free(r->payload_);
    memset(r, 0, sizeof *r);
}

/* ---- training meshes ---- */

typedef struct mesh_ctx {
    const char *character, *pose;
    sfp_mesh_format format;
    sfc_mesh_result *out;
} mesh_ctx;

static sfc_code mesh_exchange(sfc_client *c, void *ctx, int64_t deadline, sfc_error *err)
{
    mesh_ctx *x = ctx;
    sfc_mesh_result *out = x->out;
    sfp_buf b = {0};
    sfc_code rc;
    if (c->transport == SFC_BINARY) {
        uint32_t id = next_id(c);
        sfp_mesh_request mr = {.character = {x->character, (uint16_t)strlen(x->character)},
                               .pose = {x->pose, (uint16_t)strlen(x->pose)},
                               .mesh_format = (uint8_t)x->format};
        sfp_encode_mesh_request(&b, id, &mr);
        unsigned char *payload;
        size_t n;
        if ((rc = check_buf(&b, err)) != SFC_OK ||
            (rc = sfc_binary_call(c, &b, id, SFP_MESH_REPLY, &payload, &n, deadline, err)) !=
                SFC_OK)
            goto done;
        sfp_mesh_reply m;
        sfp_status st = sfp_decode_mesh_reply(payload, n, &m);
        if (st != SFP_OK) {
            rc = sfc_fail(err, SFC_ERR_PROTOCOL, "mesh reply: %s", sfp_status_message(st));
        } else if (m.mesh_format != x->format) {
            rc = sfc_fail(err, SFC_ERR_PROTOCOL, "mesh reply in format %u, asked for %u",
                          m.mesh_format, (unsigned)x->format);
        } else {
            out->format = (sfp_mesh_format)m.mesh_format;
            out->n_vertices = m.n_vertices;
            out->size = m.mesh_size;
            memmove(payload, m.mesh, m.mesh_size);
            out->data = payload;
            payload = NULL;
        }
        free(payload);
    } else {
        sfp_buf path = {0};
        sfp_put_bytes(&path, "/v1/characters/", 15);
        sfc_http_put_escaped(&path, x->character);
        sfp_put_bytes(&path, "/mesh", 5);
        if (*x->pose) {
            sfp_put_bytes(&path, "?pose=", 6);
            sfc_http_put_escaped(&path, x->pose);
        }
        sfp_put_u8(&path, 0);
        if ((rc = check_buf(&path, err)) != SFC_OK) {
            sfp_buf_free(&path);
            goto done;
        }
        const char *type =
            x->format == SFP_MESH_RAW ? "application/octet-stream" : "application/x-draco";
        sfc_http_write_request(&b, "GET", (const char *)path.data, c->host, type, NULL, NULL, 0);
        sfp_buf_free(&path);
        sfc_http_response r;
        if ((rc = check_buf(&b, err)) != SFC_OK ||
            (rc = sfc_http_call(c, &b, &r, deadline, err)) != SFC_OK)
            goto done;
        if (r.status != 200) {
            rc = sfc_http_error(&r, err);
        } else if (r.content_type[0] && strcmp(r.content_type, type) != 0) {
            rc = sfc_fail(err, SFC_ERR_PROTOCOL, "mesh reply is %s, asked for %s",
                          r.content_type, type);
        } else if (r.body_len == 0) {
            rc = sfc_fail(err, SFC_ERR_PROTOCOL, "mesh reply with an empty body");
        } else if (x->format == SFP_MESH_RAW && r.body_len % 12 != 0) {
            rc = sfc_fail(err, SFC_ERR_PROTOCOL,
                          "raw mesh of %zu bytes is not a whole number of vertices", r.body_len);
        } else {
            out->format = x->format;
            out->n_vertices = x->format == SFP_MESH_RAW ? (uint32_t)(r.body_len / 12) : 0;
            out->size = r.body_len;
            out->data = r.body;
            r.body = NULL;
        }
        sfc_http_response_free(&r);
    }
done:
    sfp_buf_free(&b);
    return rc;
}

sfc_code sfc_mesh(sfc_client *c, const char *character, const char *pose,
                  sfp_mesh_format format, sfc_mesh_result *out, sfc_error *err)
{
    memset(out, 0, sizeof *out);
    sfc_code rc = check_character(character, err);
    if (rc != SFC_OK)
        return rc;
    if (format != SFP_MESH_DRACO && format != SFP_MESH_RAW)
        return sfc_fail(err, SFC_ERR_INVALID, "a mesh is sent as Draco or raw");
    if (pose && strlen(pose) > 255)
        return sfc_fail(err, SFC_ERR_INVALID, "pose name over 255 bytes");
    mesh_ctx x = {character, pose ? pose : "", format, out};
    return run(c, mesh_exchange, &x, err);
}

void sfc_mesh_result_free(sfc_mesh_result *m)
{
    if (!m)
        return;
    free(m->data);
    memset(m, 0, sizeof *m);
}
