#include "http_session.h"

#include <ctype.h>
#include <http_parser.h>
#include <jansson.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "access_log.h"
#include "http_framing.h"
#include "media_types.h"
#include "server.h"

/* Per-connection parsing state. The request line and headers are copied
 * into one buffer sized by the header limit, so a request can't make it
 * grow; the body has its own buffer, bounded by the body limit. */
typedef struct http_session {
    http_parser parser;
    char *head;                 /* target and headers, NUL-separated */
    size_t head_len, head_cap;
    size_t name_off[SF_HTTP_MAX_HEADERS], value_off[SF_HTTP_MAX_HEADERS];
    int n_headers;
    enum { IN_TARGET, IN_NAME, IN_VALUE } part;
    sf_http_framing framing;    /* RFC 9112 framing checked ahead of the parser */
    sfp_buf body;
    size_t body_limit;          /* this request's (the handler's say, else max_body_bytes) */
    int in_message;
    int early_status;           /* a limit refused the request while parsing */
    const char *early_detail;
    sf_http_request req;
} http_session;

static int on_message_begin(http_parser *p);
static int on_url(http_parser *p, const char *at, size_t len);
static int on_header_field(http_parser *p, const char *at, size_t len);
static int on_header_value(http_parser *p, const char *at, size_t len);
static int on_headers_complete(http_parser *p);
static int on_body(http_parser *p, const char *at, size_t len);
static int on_message_complete(http_parser *p);

static const http_parser_settings settings = {
    .on_message_begin = on_message_begin,
    .on_url = on_url,
    .on_header_field = on_header_field,
    .on_header_value = on_header_value,
    .on_headers_complete = on_headers_complete,
    .on_body = on_body,
    .on_message_complete = on_message_complete,
};

static sf_conn *conn_of(http_parser *p) { return p->data; }
static http_session *session_of(http_parser *p) { return conn_of(p)->session; }

static int refuse(http_session *h, int status, const char *detail)
{
    h->early_status = status;
    h->early_detail = detail;
    return -1; /* stops the parser with HPE_CB_*; feed() replies */
}

/* Append to the head buffer; lower-case for header names. */
static int head_append(http_session *h, const char *at, size_t len, int lower)
{
    /* 2 bytes per header are reserved for the NULs between parts. */
    if (h->head_len + len + 2 > h->head_cap)
        return refuse(h, 431, "the request line and headers exceed the header limit");
    for (size_t i = 0; i < len; i++)
        h->head[h->head_len++] = lower ? (char)tolower((unsigned char)at[i]) : at[i];
    return 0;
}

static void head_terminate(http_session *h) { h->head[h->head_len++] = 0; }

static int on_message_begin(http_parser *p)
{
    sf_conn *c = conn_of(p);
    http_session *h = session_of(p);
    h->head_len = 0;
    h->n_headers = 0;
    h->part = IN_TARGET;
    h->body.len = 0;
    if (h->body.cap > c->srv->cfg.max_body_bytes) /* an upload's: not kept for the next */
        sfp_buf_free(&h->body);
    h->in_message = 1;
    memset(&h->req, 0, sizeof h->req);
    h->req.started = sf_monotonic_seconds();
    c->request_started_ms = sf_loop_now_ms(c->srv->loop);
    if (!c->request_started_ms)
        c->request_started_ms = 1;
    return 0;
}

static int on_url(http_parser *p, const char *at, size_t len)
{
    return head_append(session_of(p), at, len, 0);
}

/* RFC 9110's token characters: what a field name may hold. */
static int is_token_char(unsigned char ch)
{
    return ch > 0x20 && ch < 0x7f && !strchr("\"(),/:;<=>?@[\\]{}", ch);
}

static int on_header_field(http_parser *p, const char *at, size_t len)
{
    http_session *h = session_of(p);
    for (size_t i = 0; i < len; i++)
        if (!is_token_char((unsigned char)at[i]))
            return refuse(h, 400, "a header field name holds a character it may not (RFC 9110)");
    if (h->part != IN_NAME) {
        head_terminate(h); /* the target or the previous value */
        if (h->n_headers == SF_HTTP_MAX_HEADERS)
            return refuse(h, 431, "too many header fields");
        h->name_off[h->n_headers] = h->head_len;
        h->value_off[h->n_headers] = 0;
        h->n_headers++;
        h->part = IN_NAME;
    }
    return head_append(h, at, len, 1);
}

static int on_header_value(http_parser *p, const char *at, size_t len)
{
    http_session *h = session_of(p);
    if (h->part != IN_VALUE) {
        head_terminate(h);
        h->value_off[h->n_headers - 1] = h->head_len;
        h->part = IN_VALUE;
    }
    return head_append(h, at, len, 0);
}

const char *sf_http_header_value(const sf_http_request *r, const char *name)
{
    for (int i = 0; i < r->n_headers; i++)
        if (strcmp(r->headers[i].name, name) == 0)
            return r->headers[i].value;
    return NULL;
}

static int on_headers_complete(http_parser *p)
{
    sf_conn *c = conn_of(p);
    http_session *h = session_of(p);
    head_terminate(h);
    sf_http_request *r = &h->req;
    r->method = p->method;
    r->method_name = http_method_str(p->method);
    r->head = p->method == HTTP_HEAD;
    r->http_1_1 = p->http_major > 1 || (p->http_major == 1 && p->http_minor >= 1);
    r->target = h->head;
    r->target_len = strlen(h->head);
    r->n_headers = h->n_headers;
    for (int i = 0; i < h->n_headers; i++) {
        r->headers[i].name = h->head + h->name_off[i];
        /* A field without a value callback has an empty value. */
        r->headers[i].value = h->value_off[i] ? h->head + h->value_off[i] : "";
    }
    /* Exactly one Host (RFC 9112 §3.2): none in HTTP/1.1, or two, is refused. */
    int hosts = 0;
    for (int i = 0; i < r->n_headers; i++)
        hosts += strcmp(r->headers[i].name, "host") == 0;
    if (hosts > 1 || (hosts == 0 && p->http_major == 1 && p->http_minor >= 1))
        return refuse(h, 400, hosts ? "more than one Host header"
                                    : "an HTTP/1.1 request needs a Host header");
    /* DNS rebinding: a page of another name that resolves to this server
     * must not reach it (a proxy in front validates names itself). */
    const char *host = sf_http_header_value(r, "host");
    if (host && !c->proxied && !sf_host_allowed(&c->srv->cfg, host))
        return refuse(h, 421, "this server does not answer to that Host name: start it with "
                              "--server-name NAME (IP addresses and localhost are always answered)");
    /* Through a trusted proxy: the client is X-Forwarded-For's, counted per request. */
    if (sf_conn_client_begin(c, sf_http_header_value(r, "x-forwarded-for")) == 429)
        return refuse(h, 429, "too many requests from this address");
    struct http_parser_url u;
    http_parser_url_init(&u);
    if (http_parser_parse_url(r->target, r->target_len, p->method == HTTP_CONNECT, &u) != 0 ||
        !(u.field_set & (1u << UF_PATH)))
        return refuse(h, 400, "the request target is not a valid path");
    r->path = r->target + u.field_data[UF_PATH].off;
    r->path_len = u.field_data[UF_PATH].len;
    if (u.field_set & (1u << UF_QUERY)) {
        r->query = r->target + u.field_data[UF_QUERY].off;
        r->query_len = u.field_data[UF_QUERY].len;
    }
    const sf_http_handler *handler = c->proto_ctx;
    const size_t limit = h->body_limit =
        handler->body_limit ? handler->body_limit(c, r) : c->srv->cfg.max_body_bytes;
    int chunked = (p->flags & F_CHUNKED) != 0;
    int has_length = (p->flags & F_CONTENTLENGTH) != 0;
    if (has_length && p->content_length > limit)
        return refuse(h, 413, "the request body exceeds the body limit");
    if ((p->method == HTTP_POST || p->method == HTTP_PUT) && !chunked && !has_length)
        return refuse(h, 411, "a request body needs a Content-Length");
    /* curl and others wait for this before sending a body. */
    const char *expect = sf_http_header_value(r, "expect");
    if (expect && strcasecmp(expect, "100-continue") == 0 && (chunked || p->content_length > 0)) {
        static const char cont[] = "HTTP/1.1 100 Continue\r\n\r\n";
        sfp_put_bytes(&c->out, cont, sizeof cont - 1);
    }
    sf_http_framing_body(&h->framing, chunked);
    return 0;
}

static int on_body(http_parser *p, const char *at, size_t len)
{
    http_session *h = session_of(p);
    if (h->body.len + len > h->body_limit)
        return refuse(h, 413, "the request body exceeds the body limit");
    sfp_put_bytes(&h->body, at, len);
    return h->body.failed ? refuse(h, 503, "out of memory for the request body") : 0;
}

static int on_message_complete(http_parser *p)
{
    sf_conn *c = conn_of(p);
    http_session *h = session_of(p);
    sf_http_request *r = &h->req;
    r->body = h->body.data;
    r->body_len = h->body.len;
    r->keep_alive = http_should_keep_alive(p) && !c->srv->draining;
    const sf_http_handler *handler = c->proto_ctx;
    handler->on_req(c, r);
    h->in_message = 0;
    c->request_started_ms = 0;
    sf_http_framing_start(&h->framing); /* the next message from the byte after this one */
    if (!r->keep_alive && !c->next_proto && !c->job) /* a job's reply closes it */
        sf_conn_close_after_write(c);
    /* Stop after each request: feed() decides whether to go on. */
    http_parser_pause(p, 1);
    return 0;
}

sf_http_request *sf_http_current_request(sf_conn *c)
{
    return &((http_session *)c->session)->req;
}

static int http_init(sf_conn *c)
{
    http_session *h = calloc(1, sizeof *h);
    if (!h)
        return -1;
    h->head_cap = c->srv->cfg.max_header_bytes + 2 * SF_HTTP_MAX_HEADERS + 2;
    if (!(h->head = malloc(h->head_cap))) {
        free(h);
        return -1;
    }
    http_parser_init(&h->parser, HTTP_REQUEST);
    h->parser.data = c;
    c->session = h;
    return 0;
}

static void http_free(sf_conn *c)
{
    http_session *h = c->session;
    sfp_buf_free(&h->body);
    free(h->head);
    free(h);
}

/* Answer the request being received with an error and close: the rest of
 * the byte stream can't be trusted (or won't come in time). */
static void abort_request(sf_conn *c, http_session *h, int status, const char *error,
                          const char *detail)
{
    sf_http_request *r = &h->req;
    if (!h->in_message || !r->method_name) {
        memset(r, 0, sizeof *r);
        r->started = sf_monotonic_seconds();
    }
    if (!r->method_name)
        r->method_name = "-";
    r->route = SF_ROUTE_OTHER;
    r->keep_alive = 0;
    sf_http_respond_error(c, r, status, error, detail);
    h->in_message = 0;
    c->request_started_ms = 0;
    sf_conn_close_after_write(c);
}

/* A request that can't be parsed or breaks a limit: reply and close,
 * since the rest of the byte stream can't be trusted. */
static void reply_parse_error(sf_conn *c, http_session *h)
{
    enum http_errno e = HTTP_PARSER_ERRNO(&h->parser);
    int status = h->early_status ? h->early_status : 400;
    const char *detail = h->early_status ? h->early_detail : http_errno_description(e);
    if (e == HPE_HEADER_OVERFLOW)
        status = 431;
    const char *error = status == 413 ? "request body too large"
                        : status == 431 ? "request header fields too large"
                        : status == 411 ? "length required"
                        : status == 503 ? "server overloaded"
                                        : "malformed HTTP request";
    abort_request(c, h, status, error, detail);
}

static void http_feed(sf_conn *c)
{
    http_session *h = c->session;
    while (!c->close_after_write && !c->job && c->in_off < c->in.len) {
        if (sf_conn_output_full(c)) {
            c->read_paused = 1; /* resumed once the client reads its replies */
            return;
        }
        size_t avail = c->in.len - c->in_off;
        int status;
        const char *why;
        size_t room = h->body_limit > h->body.len ? h->body_limit - h->body.len : 0;
        size_t checked = sf_http_framing_check(&h->framing, c->in.data + c->in_off, avail, room,
                                               &status, &why);
        if (status) {
            abort_request(c, h, status,
                          status == 413 ? "request body too large" : "malformed HTTP request", why);
            return;
        }
        if (checked == 0)
            return; /* nothing the parser may have yet */
        size_t n = http_parser_execute(&h->parser, &settings, (const char *)c->in.data + c->in_off,
                                       checked);
        sf_http_framing_consumed(&h->framing, n);
        c->in_off += n;
        if (c->next_proto)
            return; /* upgraded: what follows is not HTTP */
        enum http_errno e = HTTP_PARSER_ERRNO(&h->parser);
        if (e == HPE_PAUSED) {
            http_parser_pause(&h->parser, 0);
            continue;
        }
        if (e != HPE_OK) {
            reply_parse_error(c, h);
            return;
        }
    }
    /* A client that closes mid-request gets no reply: there is no request. */
}

static int http_idle(const sf_conn *c)
{
    const http_session *h = c->session;
    return !h->in_message && !c->job && c->in_off == c->in.len;
}

static void http_timeout(sf_conn *c)
{
    abort_request(c, c->session, 408, "request timeout", "the request was not received in time");
}

static const char *http_reason(int status)
{
    switch (status) {
    case 101: return "Switching Protocols";
    case 200: return "OK";
    case 201: return "Created";
    case 204: return "No Content";
    case 301: return "Moved Permanently";
    case 304: return "Not Modified";
    case 400: return "Bad Request";
    case 403: return "Forbidden";
    case 404: return "Not Found";
    case 405: return "Method Not Allowed";
    case 406: return "Not Acceptable";
    case 408: return "Request Timeout";
    case 409: return "Conflict";
    case 411: return "Length Required";
    case 413: return "Payload Too Large";
    case 415: return "Unsupported Media Type";
    case 421: return "Misdirected Request";
    case 422: return "Unprocessable Entity";
    case 426: return "Upgrade Required";
    case 429: return "Too Many Requests";
    case 431: return "Request Header Fields Too Large";
    case 500: return "Internal Server Error";
    case 503: return "Service Unavailable";
    default: return "Unknown";
    }
}

static void http_refuse(int status, const char *error, sfp_buf *out)
{
    char body[160], head[256];
    int bl = snprintf(body, sizeof body, "{\"error\":\"%s\",\"detail\":\"retry later\"}\n", error);
    int hl = snprintf(head, sizeof head,
                      "HTTP/1.1 %d %s\r\nContent-Type: application/json\r\nContent-Length: %d\r\n"
                      "Retry-After: 1\r\nConnection: close\r\n\r\n",
                      status, http_reason(status), bl);
    sfp_put_bytes(out, head, (size_t)hl);
    sfp_put_bytes(out, body, (size_t)bl);
}

const sf_conn_proto sf_http_proto = {
    .name = "http",
    .init = http_init,
    .feed = http_feed,
    .idle = http_idle,
    .timeout = http_timeout,
    .free = http_free,
    .refuse = http_refuse,
};

/* The status line and headers; framing: "Content-Length: N" or
 * "Transfer-Encoding: chunked" (or nothing: to the close). */
static void put_head(sf_conn *c, const sf_http_request *r, int status, const char *content_type,
                     const char *framing, int keep, const char *extra_headers)
{
    char head[2048];
    const char *instance = c->srv->cfg.instance_name;
    int n = snprintf(head, sizeof head,
                     "HTTP/1.1 %d %s\r\nServer: sketchface\r\n%s%s%sContent-Type: %s\r\n"
                     "%s%sConnection: %s\r\n%s%s\r\n",
                     status, http_reason(status), instance ? "X-Sketchface-Instance: " : "",
                     instance ? instance : "", instance ? "\r\n" : "", content_type, framing,
                     *framing ? "\r\n" : "", keep ? "keep-alive" : "close",
                     extra_headers ? extra_headers : "", r->cors);
    if (n < 0 || (size_t)n >= sizeof head)
        n = snprintf(head, sizeof head, "HTTP/1.1 500 Internal Server Error\r\n"
                                        "Content-Length: 0\r\nConnection: close\r\n\r\n");
    sfp_put_bytes(&c->out, head, (size_t)n);
}

/* The request is answered: its metrics and access log line. */
static void answered(sf_conn *c, const sf_http_request *r, int status, size_t body_len)
{
    double seconds = sf_monotonic_seconds() - r->started;
    sf_metrics_request(&c->srv->metrics, r->route, status, seconds);
    sf_access_log(c, r->method_name ? r->method_name : "-", r->target ? r->target : "-",
                  r->target ? r->target_len : 1, status, body_len, seconds);
    sf_conn_client_end(c); /* (a WebSocket keeps its place) */
}

void sf_http_respond(sf_conn *c, const sf_http_request *r, int status, const char *content_type,
                     const void *body, size_t body_len, const char *extra_headers)
{
    int keep = r->keep_alive && !c->srv->draining;
    char length[40];
    snprintf(length, sizeof length, "Content-Length: %zu", body_len);
    put_head(c, r, status, content_type, length, keep, extra_headers);
    if (!r->head && body_len)
        sfp_put_bytes(&c->out, body, body_len);
    if (!keep)
        sf_conn_close_after_write(c);
    answered(c, r, status, body_len);
}

void sf_http_stream_begin(sf_conn *c, sf_http_request *r, int status, const char *content_type,
                          const char *extra_headers)
{
    int keep = r->keep_alive && !c->srv->draining && r->http_1_1;
    r->keep_alive = keep;
    r->streamed = 0;
    r->stream_status = status;
    put_head(c, r, status, content_type,
             r->head ? "" : r->http_1_1 ? "Transfer-Encoding: chunked" : "", keep, extra_headers);
}

void sf_http_stream_write(sf_conn *c, sf_http_request *r, const void *data, size_t len)
{
    if (r->head || !len)
        return;
    r->streamed += len;
    if (r->http_1_1) {
        char size[24];
        int n = snprintf(size, sizeof size, "%zx\r\n", len);
        sfp_put_bytes(&c->out, size, (size_t)n);
    }
    sfp_put_bytes(&c->out, data, len);
    if (r->http_1_1)
        sfp_put_bytes(&c->out, "\r\n", 2);
}

void sf_http_stream_end(sf_conn *c, sf_http_request *r, int ok)
{
    if (ok && r->http_1_1 && !r->head)
        sfp_put_bytes(&c->out, "0\r\n\r\n", 5);
    if (!ok || !r->keep_alive)
        sf_conn_close_after_write(c);
    answered(c, r, r->stream_status, r->streamed);
}

/* JSON string contents with quotes, backslashes and control bytes escaped. */
static size_t json_escape(char *out, size_t cap, const char *s)
{
    size_t n = 0;
    for (; s && *s && n + 7 < cap; s++) {
        unsigned char ch = (unsigned char)*s;
        if (ch == '"' || ch == '\\') {
            out[n++] = '\\';
            out[n++] = (char)ch;
        } else if (ch < 0x20) {
            n += (size_t)snprintf(out + n, cap - n, "\\u%04x", ch);
        } else {
            out[n++] = (char)ch;
        }
    }
    out[n] = 0;
    return n;
}

static void respond_error(sf_conn *c, const sf_http_request *r, int status, const char *error,
                          const char *detail, const char *extra_headers)
{
    char e[256], d[1200], body[1600];
    json_escape(e, sizeof e, error);
    json_escape(d, sizeof d, detail ? detail : "");
    int n = snprintf(body, sizeof body, "{\"error\":\"%s\",\"detail\":\"%s\"}\n", e, d);
    sf_http_respond(c, r, status, SF_MEDIA_JSON, body, (size_t)n, extra_headers);
}

void sf_http_respond_error(sf_conn *c, const sf_http_request *r, int status, const char *error,
                           const char *detail)
{
    respond_error(c, r, status, error, detail,
                  status == 503 || status == 429 ? "Retry-After: 1\r\n" : NULL);
}

void sf_http_method_not_allowed(sf_conn *c, const sf_http_request *r, const char *allow)
{
    char hdr[64], detail[96];
    snprintf(hdr, sizeof hdr, "Allow: %s\r\n", allow);
    snprintf(detail, sizeof detail, "%s is not allowed here; use %s", r->method_name, allow);
    respond_error(c, r, 405, "method not allowed", detail, hdr);
}

void sf_http_respond_json(sf_conn *c, const sf_http_request *r, int status, json_t *doc)
{
    char *text = doc ? json_dumps(doc, JSON_COMPACT | JSON_REAL_PRECISION(7)) : NULL;
    json_decref(doc);
    if (!text) {
        sf_http_respond_error(c, r, 503, "out of memory", "");
        return;
    }
    size_t n = strlen(text);
    text[n] = '\n'; /* over the NUL: the body doesn't need one */
    sf_http_respond(c, r, status, SF_MEDIA_JSON, text, n + 1, NULL);
    free(text);
}
