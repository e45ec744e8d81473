/* Reading a parsed request: the query string and percent-decoding. */
#ifndef SF_HTTP_REQUEST_H
#define SF_HTTP_REQUEST_H

#include <stddef.h>

#include "http_session.h"

/* The value of key in r's query string (decoded into out). 1 found, 0
 * absent, -1 malformed. */
int sf_http_query_param(const sf_http_request *r, const char *key, char *out, size_t cap);

/* Percent-decode src (n bytes) into dst (cap bytes, NUL-terminated); '+'
 * means a space in query strings only. Returns the length, or -1 on a bad
 * escape, an encoded NUL or overflow. */
int sf_url_decode(const char *src, size_t n, char *dst, size_t cap, int plus_is_space);

#endif
