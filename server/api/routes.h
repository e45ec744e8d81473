/* The HTTP API: which handler answers which method and path. */
#ifndef SF_HTTP_ROUTES_H
#define SF_HTTP_ROUTES_H

#include "http_session.h"

/* Answer r on c (always queues exactly one response). */
void sf_http_route(sf_conn *c, sf_http_request *r);

/* Handlers living in their own files. */
void sf_api_pose(sf_conn *c, sf_http_request *r, const char *id, size_t id_len);
void sf_static_file(sf_conn *c, sf_http_request *r);

/* An animation of e's keyframes k (NULL: parsed from r's JSON body) at
 * ?fps=N (default 24): glTF (default) or JSON frames, as Accept asks. */
struct sf_entry;
struct sf_keyframes;
void sf_api_animate(sf_conn *c, sf_http_request *r, const struct sf_entry *e,
                    const struct sf_keyframes *k);

/* The value of key in r's query string (decoded into out). 1 found, 0
 * absent, -1 malformed. */
int sf_http_query_param(const sf_http_request *r, const char *key, char *out, size_t cap);

/* The mesh= query switch of mesh and pose routes: 1 for mesh=stream (a pose
 * stream frame, which needs a Draco reply: is_draco), 0 for none or
 * mesh=full; -1 after answering 400 (an unknown value) or 406 (stream but
 * Accept chose another type). */
int sf_http_mesh_stream(sf_conn *c, sf_http_request *r, int is_draco);

/* Percent-decode src (n bytes) into dst (cap bytes, NUL-terminated); '+'
 * means a space in query strings only. Returns the length, or -1 on a bad
 * escape, an encoded NUL or overflow. */
int sf_url_decode(const char *src, size_t n, char *dst, size_t cap, int plus_is_space);

#endif
