#include "http_request.h"

#include <string.h>

static int hexval(char ch)
{
    return ch >= '0' && ch <= '9' ? ch - '0'
           : ch >= 'a' && ch <= 'f' ? ch - 'a' + 10
           : ch >= 'A' && ch <= 'F' ? ch - 'A' + 10 : -1;
}

int sf_url_decode(const char *src, size_t n, char *dst, size_t cap, int plus_is_space)
{
    size_t o = 0;
    for (size_t i = 0; i < n; i++) {
        int ch = (unsigned char)src[i];
        if (ch == '%') {
            if (i + 2 >= n) /* needs two hex digits */
                return -1;
            int hi = hexval(src[i + 1]), lo = hexval(src[i + 2]);
            if (hi < 0 || lo < 0 || (hi | lo) == 0)
                return -1;
            ch = hi * 16 + lo;
            i += 2;
        } else if (ch == '+' && plus_is_space) {
            ch = ' ';
        }
        if (o + 1 >= cap)
            return -1;
        dst[o++] = (char)ch;
    }
    dst[o] = 0;
    return (int)o;
}

int sf_http_query_param(const sf_http_request *r, const char *key, char *out, size_t cap)
{
    if (!r->query) /* NULL + 0 is undefined: no query, no parameter */
        return 0;
    size_t kl = strlen(key);
    for (const char *p = r->query, *end = r->query + r->query_len; p < end;) {
        const char *amp = memchr(p, '&', (size_t)(end - p));
        const char *stop = amp ? amp : end;
        if ((size_t)(stop - p) > kl && memcmp(p, key, kl) == 0 && p[kl] == '=')
            return sf_url_decode(p + kl + 1, (size_t)(stop - p - kl - 1), out, cap, 1) < 0 ? -1 : 1;
        p = stop + 1;
    }
    return 0;
}
