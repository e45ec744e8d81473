/* UTF-8 validation for received WebSocket text (RFC 6455 §8.1, RFC 3629):
 * ASCII eight bytes at a time, the rest sequence by sequence, refusing
 * overlong forms, surrogates and code points past U+10FFFF. A session's
 * state message is kilobytes of ASCII JSON to each of many participants, and
 * a byte-at-a-time automaton (wslay's) was most of a reader's time. */
#include <stdint.h>
#include <string.h>

#include "sfc_internal.h"

int sfc_utf8_valid(const unsigned char *p, size_t n)
{
    const unsigned char *end = p + n;
    while (p < end) {
        if (end - p >= 8) {
            uint64_t w;
            memcpy(&w, p, sizeof w);
            if (!(w & 0x8080808080808080u)) {
                p += 8;
                continue;
            }
        }
        unsigned c = *p;
        if (c < 0x80) {
            p++;
            continue;
        }
        size_t len;
        unsigned lo = 0x80, hi = 0xBF; /* the allowed range of the second byte */
        if (c >= 0xC2 && c <= 0xDF) {
            len = 2;
        } else if (c >= 0xE0 && c <= 0xEF) {
            len = 3;
            if (c == 0xE0)
                lo = 0xA0; /* overlong */
            else if (c == 0xED)
                hi = 0x9F; /* surrogates */
        } else if (c >= 0xF0 && c <= 0xF4) {
            len = 4;
            if (c == 0xF0)
                lo = 0x90; /* overlong */
            else if (c == 0xF4)
                hi = 0x8F; /* past U+10FFFF */
        } else {
            return 0;
        }
        if ((size_t)(end - p) < len || p[1] < lo || p[1] > hi)
            return 0;
        for (size_t i = 2; i < len; i++)
            if ((p[i] & 0xC0) != 0x80)
                return 0;
        p += len;
    }
    return 1;
}
