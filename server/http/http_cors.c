#include "http_cors.h"

#include <http_parser.h>
#include <stdio.h>
#include <string.h>
#include <strings.h>

#include "media_types.h"
#include "server.h"

#define CORS_METHODS "GET, HEAD, POST, PUT, DELETE"
#define CORS_HEADERS "Content-Type, Accept, Authorization"
/* An origin is scheme://host[:port]; anything longer is not one we know. */
#define MAX_ORIGIN 200

int sf_cors_origin_listed(const char *list, const char *origin, size_t len)
{
    for (const char *p = list; p && *p;) {
        while (*p == ' ' || *p == ',')
            p++;
        const char *end = p;
        while (*end && *end != ',')
            end++;
        const char *last = end;
        while (last > p && last[-1] == ' ')
            last--;
        size_t n = (size_t)(last - p);
        if ((n == 1 && *p == '*') || (n == len && n && memcmp(p, origin, n) == 0))
            return 1;
        p = end;
    }
    return 0;
}

/* Origin = "http://" or "https://" followed by exactly the Host header. */
static int same_origin(const char *origin, const char *host)
{
    if (!host || !*host)
        return 0;
    const char *rest = strncmp(origin, "http://", 7) == 0    ? origin + 7
                       : strncmp(origin, "https://", 8) == 0 ? origin + 8
                                                             : NULL;
    return rest && strcasecmp(rest, host) == 0;
}

int sf_http_cors(sf_conn *c, sf_http_request *r)
{
    r->cors[0] = 0;
    const char *origin = sf_http_header_value(r, "origin");
    int preflight = r->method == HTTP_OPTIONS &&
                    sf_http_header_value(r, "access-control-request-method") != NULL;
    if (!origin)
        return 0;
    size_t len = strlen(origin);
    int printable = len <= MAX_ORIGIN;
    for (size_t i = 0; printable && i < len; i++)
        printable = (unsigned char)origin[i] > 0x20 && origin[i] != 0x7f; /* it is echoed */
    int listed = printable && sf_cors_origin_listed(c->srv->cfg.cors_origins, origin, len);
    if (!listed && !same_origin(origin, sf_http_header_value(r, "host"))) {
        r->route = SF_ROUTE_OTHER;
        sf_http_respond_error(c, r, 403, "origin not allowed",
                              "this server serves its own pages and the origins given to "
                              "--cors-origin");
        return 1;
    }
    if (listed)
        snprintf(r->cors, sizeof r->cors,
                 "Access-Control-Allow-Origin: %s\r\nVary: Origin\r\n"
                 "Access-Control-Expose-Headers: X-Sketchface-Component\r\n", origin);
    if (!preflight)
        return 0;
    r->route = SF_ROUTE_OTHER;
    sf_http_respond(c, r, 204, SF_MEDIA_JSON, NULL, 0,
                    "Access-Control-Allow-Methods: " CORS_METHODS "\r\n"
                    "Access-Control-Allow-Headers: " CORS_HEADERS "\r\n"
                    "Access-Control-Max-Age: 600\r\n");
    return 1;
}
