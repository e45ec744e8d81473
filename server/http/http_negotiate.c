#include "http_negotiate.h"

#include <ctype.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

static const char *skip_space(const char *s)
{
    while (*s == ' ' || *s == '\t')
        s++;
    return s;
}

/* Does the media range [r, r+rl) match type? */
static int range_matches(const char *r, size_t rl, const char *type)
{
    if (rl == 3 && memcmp(r, "*/*", 3) == 0)
        return 1;
    if (rl >= 2 && r[rl - 1] == '*' && r[rl - 2] == '/')
        return strncasecmp(r, type, rl - 1) == 0;
    return strlen(type) == rl && strncasecmp(r, type, rl) == 0;
}

/* q of one element's parameters ";q=0.5;..." (1 when absent). */
static double quality(const char *p, const char *end)
{
    while (p < end) {
        p = skip_space(p + (*p == ';'));
        if ((p[0] == 'q' || p[0] == 'Q') && p[1] == '=') {
            double q = strtod(p + 2, NULL);
            return q < 0 ? 0 : q > 1 ? 1 : q;
        }
        const char *next = memchr(p, ';', (size_t)(end - p));
        p = next ? next : end;
    }
    return 1;
}

int sf_http_negotiate(const char *accept, const char *const *offers, int n_offers)
{
    if (!accept || !*skip_space(accept))
        return 0;
    int best = -1;
    double best_q = 0;
    for (int o = 0; o < n_offers; o++) {
        /* The most specific range that matches decides this offer's q. */
        double q = -1;
        size_t q_specificity = 0;
        for (const char *e = accept; *e;) {
            e = skip_space(e);
            const char *end = strchr(e, ',');
            if (!end)
                end = e + strlen(e);
            const char *semi = memchr(e, ';', (size_t)(end - e));
            const char *rend = semi ? semi : end;
            while (rend > e && isspace((unsigned char)rend[-1]))
                rend--;
            size_t rl = (size_t)(rend - e);
            if (rl && range_matches(e, rl, offers[o])) {
                size_t spec = rl == 3 && e[0] == '*' ? 1 : e[rl - 1] == '*' ? 2 : 3;
                if (spec > q_specificity) {
                    q_specificity = spec;
                    q = quality(rend, end);
                }
            }
            e = *end ? end + 1 : end;
        }
        if (q > best_q) {
            best_q = q;
            best = o;
        }
    }
    return best;
}

int sf_http_media_is(const char *content_type, const char *type)
{
    if (!content_type)
        return 0;
    const char *s = skip_space(content_type);
    size_t n = strlen(type);
    if (strncasecmp(s, type, n) != 0)
        return 0;
    s = skip_space(s + n);
    return *s == 0 || *s == ';';
}
