/* The HTTP/1.1 transport: requests written by hand, responses parsed by
 * libhttp-parser (Content-Length, chunked, or until close). */
#include <ctype.h>
#include <http_parser.h>
#include <jansson.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "sfc_internal.h"

static void put_s(sfp_buf *b, const char *s)
{
    sfp_put_bytes(b, s, strlen(s));
}

void sfc_http_put_escaped(sfp_buf *b, const char *s)
{
    static const char hex[] = "0123456789ABCDEF";
    for (const unsigned char *p = (const unsigned char *)s; *p; p++) {
        if (isalnum(*p) || *p == '-' || *p == '.' || *p == '_' || *p == '~') {
            sfp_put_u8(b, *p);
        } else {
            unsigned char e[3] = {'%', (unsigned char)hex[*p >> 4], (unsigned char)hex[*p & 15]};
            sfp_put_bytes(b, e, 3);
        }
    }
}

void sfc_http_write_request(sfp_buf *b, const char *method, const char *path,
                            const char *host, const char *accept, const char *content_type,
                            const void *body, size_t body_len)
{
    put_s(b, method);
    put_s(b, " ");
    put_s(b, path);
    put_s(b, " HTTP/1.1\r\nHost: ");
    put_s(b, host);
    put_s(b, "\r\nUser-Agent: sketchface-client/0.1\r\nConnection: keep-alive\r\n");
    if (accept) {
        put_s(b, "Accept: ");
        put_s(b, accept);
        put_s(b, "\r\n");
    }
    if (body) {
        char len[48];
        snprintf(len, sizeof len, "Content-Length: %zu\r\n", body_len);
        if (content_type) {
            put_s(b, "Content-Type: ");
            put_s(b, content_type);
            put_s(b, "\r\n");
        }
        put_s(b, len);
    }
    put_s(b, "\r\n");
    if (body && body_len)
        sfp_put_bytes(b, body, body_len);
}

/* ---- response parsing ---- */

typedef struct parse_ctx {
    sfc_http_response *resp;
    size_t body_cap;
    char field[32];
    size_t field_len;
    int field_overflow;
    int in_content_type; /* the current header is Content-Type */
    size_t ct_len;
    int last_was_value;
    int complete;
    int too_large;
    int nomem;
} parse_ctx;

static int on_message_begin(http_parser *p)
{
    parse_ctx *x = p->data;
    x->resp->body_len = 0;
    x->resp->content_type[0] = '\0';
    x->ct_len = 0;
    x->field_len = 0;
    x->field_overflow = 0;
    x->in_content_type = 0;
    x->last_was_value = 0;
    return 0;
}

static int on_header_field(http_parser *p, const char *at, size_t n)
{
    parse_ctx *x = p->data;
    if (x->last_was_value) { /* a new header starts */
        x->field_len = 0;
        x->field_overflow = 0;
        x->in_content_type = 0;
        x->last_was_value = 0;
    }
    if (x->field_len + n >= sizeof x->field) {
        x->field_overflow = 1;
        return 0;
    }
    memcpy(x->field + x->field_len, at, n);
    x->field_len += n;
    return 0;
}

static int on_header_value(http_parser *p, const char *at, size_t n)
{
    parse_ctx *x = p->data;
    if (!x->last_was_value) {
        x->last_was_value = 1;
        x->field[x->field_len] = '\0';
        x->in_content_type = !x->field_overflow && strcasecmp(x->field, "content-type") == 0;
        if (x->in_content_type)
            x->ct_len = 0;
    }
    if (x->in_content_type) {
        char *ct = x->resp->content_type;
        for (size_t i = 0; i < n && x->ct_len + 1 < sizeof x->resp->content_type; i++)
            ct[x->ct_len++] = (char)tolower((unsigned char)at[i]);
        ct[x->ct_len] = '\0';
    }
    return 0;
}

static int on_body(http_parser *p, const char *at, size_t n)
{
    parse_ctx *x = p->data;
    sfc_http_response *r = x->resp;
    if (n > SFC_MAX_REPLY - r->body_len) {
        x->too_large = 1;
        return 1;
    }
    if (r->body_len + n + 1 > x->body_cap) {
        size_t cap = x->body_cap ? x->body_cap : 4096;
        while (cap < r->body_len + n + 1)
            cap *= 2;
        unsigned char *nb = realloc(r->body, cap);
        if (!nb) {
            x->nomem = 1;
            return 1;
        }
        r->body = nb;
        x->body_cap = cap;
    }
    memcpy(r->body + r->body_len, at, n);
    r->body_len += n;
    r->body[r->body_len] = '\0';
    return 0;
}

static int on_message_complete(http_parser *p)
{
    parse_ctx *x = p->data;
    if (p->status_code >= 100 && p->status_code < 200)
        return 0; /* an interim response (100 Continue): the real one follows */
    x->complete = 1;
    x->resp->status = p->status_code;
    x->resp->keep_alive = http_should_keep_alive(p);
    http_parser_pause(p, 1); /* stop at the end of this response */
    return 0;
}

static const http_parser_settings settings = {
    .on_message_begin = on_message_begin,
    .on_header_field = on_header_field,
    .on_header_value = on_header_value,
    .on_body = on_body,
    .on_message_complete = on_message_complete,
};

void sfc_http_response_free(sfc_http_response *r)
{
    free(r->body);
    memset(r, 0, sizeof *r);
}

sfc_code sfc_http_call(sfc_client *c, const sfp_buf *request, sfc_http_response *resp,
                       int64_t deadline, sfc_error *err)
{
    memset(resp, 0, sizeof *resp);
    sfc_code rc = sfc_sock_send(c, request->data, request->len, deadline, err);
    if (rc != SFC_OK)
        return rc;
    http_parser parser;
    http_parser_init(&parser, HTTP_RESPONSE);
    parse_ctx x = {.resp = resp};
    parser.data = &x;
    char buf[16384];
    int extra = 0; /* bytes after the response: the stream is out of step */
    size_t prefix = 0;
    for (int first = 1; !x.complete; first = 0) {
        size_t got;
        if ((rc = sfc_sock_recv(c, buf, sizeof buf, &got, deadline, err)) != SFC_OK)
            goto fail;
        /* http_parser is built lenient: check the status line's "HTTP/" here. */
        for (size_t i = 0; i < got && prefix < 5; i++, prefix++)
            if (buf[i] != "HTTP/"[prefix]) {
                if (first && got >= 4 && memcmp(buf, "SKFP", 4) == 0)
                    rc = sfc_fail(err, SFC_ERR_PROTOCOL, "%s answered with a binary protocol "
                                  "frame: it is the binary port, not the HTTP one", c->host);
                else
                    rc = sfc_fail(err, SFC_ERR_PROTOCOL, "malformed HTTP response: no status line");
                goto fail;
            }
        size_t used = http_parser_execute(&parser, &settings, buf, got);
        enum http_errno e = HTTP_PARSER_ERRNO(&parser);
        if (x.complete) {
            extra = used < got;
            break;
        }
        if (x.too_large) {
            rc = sfc_fail(err, SFC_ERR_PROTOCOL, "response body over %u bytes", SFC_MAX_REPLY);
            goto fail;
        }
        if (x.nomem) {
            rc = sfc_fail(err, SFC_ERR_NOMEM, "out of memory for the response body");
            goto fail;
        }
        if (e != HPE_OK) {
            rc = sfc_fail(err, SFC_ERR_PROTOCOL, "malformed HTTP response: %s",
                          http_errno_description(e));
            goto fail;
        }
        if (got == 0) { /* end of stream; http_parser was told (length 0) */
            if (x.complete)
                break;
            rc = sfc_fail(err, SFC_ERR_IO, "%s closed the connection%s", c->host,
                          c->got_reply_bytes ? " inside a response" : "");
            goto fail;
        }
    }
    char *semi = strchr(resp->content_type, ';');
    if (semi)
        *semi = '\0';
    for (size_t n = strlen(resp->content_type); n > 0 && isspace((unsigned char)resp->content_type[n - 1]);)
        resp->content_type[--n] = '\0';
    if (!resp->body && !(resp->body = calloc(1, 1))) {
        rc = sfc_fail(err, SFC_ERR_NOMEM, "out of memory");
        goto fail;
    }
    c->reused = 1;
    if (!resp->keep_alive || extra)
        sfc_sock_close(c);
    return SFC_OK;
fail:
    sfc_http_response_free(resp);
    return rc;
}

sfc_code sfc_http_error(const sfc_http_response *r, sfc_error *err)
{
    const char *ct = r->content_type;
    if (strncmp(ct, "application/x-sketchface", 24) == 0) {
        sfp_header h;
        sfp_error_msg m;
        if (sfp_header_decode(r->body, r->body_len, SFC_MAX_REPLY, &h) == SFP_OK &&
            h.type == SFP_ERROR && h.length == r->body_len - SFP_HEADER_SIZE &&
            sfp_decode_error(r->body + SFP_HEADER_SIZE, h.length, &m) == SFP_OK)
            return sfc_server_error(err, r->status, m.error.s, m.error.len, m.detail.s,
                                    m.detail.len);
    } else if (strncmp(ct, "application/json", 16) == 0) {
        json_t *root = json_loadb((const char *)r->body, r->body_len, 0, NULL);
        const char *e = json_string_value(json_object_get(root, "error"));
        const char *d = json_string_value(json_object_get(root, "detail"));
        if (e || d) {
            sfc_code rc = sfc_server_error(err, r->status, e, e ? strlen(e) : 0, d,
                                           d ? strlen(d) : 0);
            json_decref(root);
            return rc;
        }
        json_decref(root);
    }
    /* Anything else (not the sketchface server?): keep a little of the body. */
    size_t n = r->body_len < 200 ? r->body_len : 200;
    while (n > 0 && isspace(r->body[n - 1]))
        n--;
    const char *e = "HTTP error without a sketchface error body";
    return sfc_server_error(err, r->status, e, strlen(e), (const char *)r->body, n);
}
