#include "server_config.h"

#include <arpa/inet.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#ifndef SKETCHFACE_CHARACTERS_DIR
#define SKETCHFACE_CHARACTERS_DIR "characters"
#endif
#ifndef SKETCHFACE_WEB_DIR
#define SKETCHFACE_WEB_DIR "web"
#endif

void sf_server_config_default(sf_server_config *c)
{
    *c = (sf_server_config){
        .listen = "127.0.0.1:8080",
        .characters_dir = SKETCHFACE_CHARACTERS_DIR,
        .web_dir = SKETCHFACE_WEB_DIR,
        .access_log = "-",
        .max_connections = 1024,
        .max_connections_per_ip = 256,
        .max_header_bytes = 16 << 10,
        .max_body_bytes = 1 << 20,
        .max_upload_bytes = 64 << 20,
        .max_frame_bytes = 1 << 20,
        .max_output_bytes = 8 << 20,
        .request_timeout_ms = 10000,
        .idle_timeout_ms = 60000,
        .write_timeout_ms = 30000,
        .drain_timeout_ms = 10000,
        .max_sessions = 1000,
        .max_participants = 64,
        .max_session_bytes = 64LL << 20,
        .threads = -1,
        .loops = 1,
    };
}

int sf_trusted_proxies_parse(sf_server_config *c, const char *spec, char *why, size_t cap)
{
    c->n_trusted_proxies = 0;
    char buf[1024];
    snprintf(buf, sizeof buf, "%s", spec);
    for (char *save = NULL, *tok = strtok_r(buf, ", ", &save); tok; tok = strtok_r(NULL, ", ", &save)) {
        if (c->n_trusted_proxies == SF_MAX_TRUSTED_PROXIES) {
            snprintf(why, cap, "at most %d address blocks", SF_MAX_TRUSTED_PROXIES);
            return -1;
        }
        sf_cidr *b = &c->trusted_proxies[c->n_trusted_proxies];
        char *slash = strchr(tok, '/');
        if (slash)
            *slash = 0;
        b->len = strchr(tok, ':') ? 16 : 4;
        if (inet_pton(b->len == 16 ? AF_INET6 : AF_INET, tok, b->addr) != 1) {
            snprintf(why, cap, "'%.64s' is not an IPv4 or IPv6 address", tok);
            return -1;
        }
        char *end = NULL;
        long bits = slash ? strtol(slash + 1, &end, 10) : 8L * b->len;
        if (slash && (!*(slash + 1) || *end || bits < 0 || bits > 8L * b->len)) {
            snprintf(why, cap, "'%.64s' is not a prefix length for that address", slash + 1);
            return -1;
        }
        b->bits = (int)bits;
        c->n_trusted_proxies++;
    }
    if (!c->n_trusted_proxies) {
        snprintf(why, cap, "no address block given");
        return -1;
    }
    return 0;
}

int sf_trusted_proxy(const sf_server_config *c, const unsigned char *addr, int len)
{
    for (int i = 0; i < c->n_trusted_proxies; i++) {
        const sf_cidr *b = &c->trusted_proxies[i];
        if (b->len != len)
            continue;
        int full = b->bits / 8, rest = b->bits % 8;
        if (memcmp(b->addr, addr, (size_t)full) == 0 &&
            (!rest || ((b->addr[full] ^ addr[full]) & (0xff << (8 - rest)) & 0xff) == 0))
            return 1;
    }
    return 0;
}

int sf_host_allowed(const sf_server_config *c, const char *host)
{
    char name[256];
    size_t n = strlen(host);
    if (n >= sizeof name)
        return 0;
    if (host[0] == '[') { /* an IPv6 literal, perhaps with a port */
        const char *end = strchr(host, ']');
        if (!end)
            return 0;
        snprintf(name, sizeof name, "%.*s", (int)(end - host - 1), host + 1);
        unsigned char a[16];
        return inet_pton(AF_INET6, name, a) == 1;
    }
    snprintf(name, sizeof name, "%s", host);
    char *colon = strrchr(name, ':');
    if (colon && colon[1] && strspn(colon + 1, "0123456789") == strlen(colon + 1))
        *colon = 0;
    size_t len = strlen(name);
    while (len && name[len - 1] == '.') /* "localhost." is localhost */
        name[--len] = 0;
    unsigned char a[16];
    if (inet_pton(AF_INET, name, a) == 1 || strcasecmp(name, "localhost") == 0 ||
        (len > 10 && strcasecmp(name + len - 10, ".localhost") == 0))
        return 1;
    for (const char *p = c->server_names; p && *p;) {
        const char *end = strchr(p, ',');
        size_t k = end ? (size_t)(end - p) : strlen(p);
        while (k && *p == ' ')
            p++, k--;
        while (k && p[k - 1] == ' ')
            k--;
        if ((k == 1 && *p == '*') || (k == len && strncasecmp(p, name, len) == 0))
            return 1;
        p = end ? end + 1 : p + k;
        if (!end)
            break;
    }
    return 0;
}
