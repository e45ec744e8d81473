/* HTTP/1.1 on a connection: libhttp-parser turns bytes into requests
 * (keep-alive and pipelining included), limits are enforced while parsing,
 * and each complete request is answered in order by the connection's
 * handler (the listener's sf_http_handler: api/routes.c in sketchfaced). */
#ifndef SF_HTTP_SESSION_H
#define SF_HTTP_SESSION_H

#include <stddef.h>

#include "connection.h"
#include "metrics.h"

#define SF_HTTP_MAX_HEADERS 64

extern const sf_conn_proto sf_http_proto;

typedef struct sf_http_header {
    const char *name;  /* lower-case */
    const char *value;
} sf_http_header;

typedef struct sf_http_request {
    int method;                 /* enum http_method */
    const char *method_name;
    const char *target;         /* the request target as received */
    size_t target_len;
    const char *path, *query;   /* parts of target (query NULL when absent) */
    size_t path_len, query_len;
    int n_headers;
    sf_http_header headers[SF_HTTP_MAX_HEADERS];
    const unsigned char *body;
    size_t body_len;
    int keep_alive;
    int head;                   /* HEAD: headers only */
    int http_1_1;               /* HTTP/1.1 or later: a streamed reply may be chunked */
    size_t streamed;            /* body bytes of a streamed reply so far (sf_http_stream_*) */
    int stream_status;          /* and its status */
    double started;             /* monotonic seconds at the first byte */
    sf_route route;             /* set by the router, for metrics */
    char cors[320];             /* CORS headers every reply carries (http_cors.h) */
} sf_http_request;

/* What answers each complete request, like h2o's on_req: an HTTP
 * listener's context (sf_service.ctx). It queues exactly one response
 * (or hands the request to a job, pose_job.h, that will). */
typedef struct sf_http_handler {
    void (*on_req)(sf_conn *c, sf_http_request *r);
    /* The body limit of a request whose head (method, path, headers) is in;
     * NULL: cfg.max_body_bytes for every request. */
    size_t (*body_limit)(const sf_conn *c, const sf_http_request *r);
} sf_http_handler;

/* The request last received on c: the one a job (pose_job.h) answers; it
 * stays intact until the next request is parsed, which waits for the job. */
sf_http_request *sf_http_current_request(sf_conn *c);

/* The value of a header (name in lower case), or NULL. */
const char *sf_http_header_value(const sf_http_request *r, const char *name);

/* Queue a complete response. extra_headers: "Name: value\r\n" lines or NULL. */
void sf_http_respond(sf_conn *c, const sf_http_request *r, int status, const char *content_type,
                     const void *body, size_t body_len, const char *extra_headers);

/* A reply whose body is made in parts (an animation, streamed as its frames
 * are encoded): the head now, then each part, then the end. Chunked to an
 * HTTP/1.1 client; to an HTTP/1.0 one, the body runs to the close. end
 * with ok 0 (a part failed after the 200 went out) closes the connection
 * without the last chunk, so the client sees the body cut, not complete. */
void sf_http_stream_begin(sf_conn *c, sf_http_request *r, int status, const char *content_type,
                          const char *extra_headers);
void sf_http_stream_write(sf_conn *c, sf_http_request *r, const void *data, size_t len);
void sf_http_stream_end(sf_conn *c, sf_http_request *r, int ok);

/* Queue {"error": error, "detail": detail} with status. */
void sf_http_respond_error(sf_conn *c, const sf_http_request *r, int status, const char *error,
                           const char *detail);

/* Queue the JSON document doc (this takes its reference; NULL, as from a
 * failed json_pack, gives 503). */
struct json_t;
void sf_http_respond_json(sf_conn *c, const sf_http_request *r, int status, struct json_t *doc);

/* 405 with the Allow header, e.g. allow "GET, HEAD". */
void sf_http_method_not_allowed(sf_conn *c, const sf_http_request *r, const char *allow);

#endif
