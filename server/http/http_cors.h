/* The cross-origin policy (SECURITY.md): a request carrying an Origin
 * header is served only when that origin is the server's own (the Host it
 * was asked for, over http or https) or one of --cors-origin's; any other
 * origin gets 403, WebSocket upgrades included (browsers don't apply CORS
 * to WebSockets, so this is what stops another site's page from joining a
 * session). CORS preflights (OPTIONS with Access-Control-Request-Method)
 * of allowed origins get 204 with the methods and headers we take. */
#ifndef SF_HTTP_CORS_H
#define SF_HTTP_CORS_H

#include "http_session.h"

/* Check r's origin before routing: 1 if r was answered (403 or the
 * preflight's 204), else 0, having set r->cors to the headers its reply
 * must carry (empty without an Origin). */
int sf_http_cors(sf_conn *c, sf_http_request *r);

/* 1 if origin (len bytes) is one of the comma-separated list (spaces
 * around entries ignored; "*" allows any). */
int sf_cors_origin_listed(const char *list, const char *origin, size_t len);

#endif
