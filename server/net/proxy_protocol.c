#include "proxy_protocol.h"

#include <arpa/inet.h>
#include <stdio.h>
#include <string.h>

static const unsigned char v2_signature[12] = {0x0d, 0x0a, 0x0d, 0x0a, 0x00, 0x0d,
                                               0x0a, 0x51, 0x55, 0x49, 0x54, 0x0a};

static int fail(const char **why, const char *what)
{
    *why = what;
    return -1;
}

/* "PROXY TCP4 1.2.3.4 5.6.7.8 1111 2222\r\n", at most 107 bytes. */
static int parse_v1(const unsigned char *data, size_t n, sf_proxy_header *h, const char **why)
{
    enum { V1_MAX = 107 };
    const unsigned char *end = memchr(data, '\n', n < V1_MAX ? n : V1_MAX);
    if (!end)
        return n < V1_MAX ? 0 : fail(why, "PROXY v1 line longer than 107 bytes");
    if (end == data || end[-1] != '\r')
        return fail(why, "PROXY v1 line does not end in CRLF");
    char line[V1_MAX + 1];
    size_t len = (size_t)(end - 1 - data);
    memcpy(line, data, len);
    line[len] = 0;
    h->size = len + 2;
    if (strcmp(line, "PROXY UNKNOWN") == 0 || strncmp(line, "PROXY UNKNOWN ", 14) == 0) {
        h->local = 1;
        return 1;
    }
    char fam[8], src[48], dst[48];
    unsigned sport, dport;
    char tail;
    if (sscanf(line, "PROXY %7s %47s %47s %u %u%c", fam, src, dst, &sport, &dport, &tail) != 5 ||
        sport > 65535 || dport > 65535)
        return fail(why, "PROXY v1 line is not PROXY TCP4|TCP6 SRC DST SPORT DPORT");
    int six = strcmp(fam, "TCP6") == 0;
    if (!six && strcmp(fam, "TCP4") != 0)
        return fail(why, "PROXY v1 protocol is not TCP4, TCP6 or UNKNOWN");
    unsigned char other[16];
    if (inet_pton(six ? AF_INET6 : AF_INET, src, h->addr) != 1 ||
        inet_pton(six ? AF_INET6 : AF_INET, dst, other) != 1)
        return fail(why, "PROXY v1 address is not one of its family");
    h->addr_len = six ? 16 : 4;
    h->local = 0;
    return 1;
}

static int parse_v2(const unsigned char *data, size_t n, sf_proxy_header *h, const char **why)
{
    if (n < 16)
        return 0;
    unsigned version = data[12] >> 4, command = data[12] & 0x0f;
    unsigned family = data[13] >> 4, transport = data[13] & 0x0f;
    size_t len = (size_t)data[14] << 8 | data[15];
    if (version != 2 || command > 1)
        return fail(why, "PROXY v2 header of an unknown version or command");
    if (16 + len > SF_PROXY_MAX_HEADER)
        return fail(why, "PROXY v2 header longer than 1024 bytes");
    if (n < 16 + len)
        return 0;
    h->size = 16 + len;
    h->local = 1;
    if (command == 0 || transport != 1 /* STREAM */ || (family != 1 && family != 2))
        return 1; /* LOCAL, or not TCP over IP: the proxy's own */
    size_t need = family == 1 ? 12 : 36; /* both addresses and ports */
    if (len < need)
        return fail(why, "PROXY v2 address block shorter than its family's");
    h->addr_len = family == 1 ? 4 : 16;
    memcpy(h->addr, data + 16, (size_t)h->addr_len);
    h->local = 0;
    return 1;
}

int sf_proxy_header_parse(const unsigned char *data, size_t n, sf_proxy_header *h,
                          const char **why)
{
    memset(h, 0, sizeof *h);
    *why = "";
    if (n == 0)
        return 0; /* nothing yet (data may be NULL: memcmp must not see it) */
    static const char v1_start[] = "PROXY ";
    size_t k = n < 6 ? n : 6;
    if (memcmp(data, v1_start, k) == 0)
        return k < 6 ? 0 : parse_v1(data, n, h, why);
    k = n < 12 ? n : 12;
    if (memcmp(data, v2_signature, k) == 0)
        return k < 12 ? 0 : parse_v2(data, n, h, why);
    return fail(why, "no PROXY protocol header from a --proxy-protocol peer");
}
