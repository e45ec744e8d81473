/* The PROXY protocol header (HAProxy's spec, versions 1 and 2) a TCP load
 * balancer puts before the client's bytes, so that the server learns the
 * client's address on a connection the balancer opened: the only way a
 * binary-protocol client behind HAProxy's TCP mode is known (HTTP has
 * X-Forwarded-For). With --proxy-protocol, every connection from a
 * --trusted-proxy address must begin with one (the spec: never guess). */
#ifndef SF_PROXY_PROTOCOL_H
#define SF_PROXY_PROTOCOL_H

#include <stddef.h>

typedef struct sf_proxy_header {
    int local;                 /* LOCAL / UNKNOWN / not TCP: the proxy's own connection
                                  (a health check): keep the proxy's address */
    unsigned char addr[16];    /* the client's (IPv4 in the first 4 bytes) */
    int addr_len;              /* 4 or 16 */
    size_t size;               /* bytes of the header, to skip */
} sf_proxy_header;

/* Version 2 allows TLVs after the addresses; more than this is refused. */
#define SF_PROXY_MAX_HEADER 1024

/* data[0..n): 1 and *h for a whole valid header; 0 while what is there could
 * still become one; -1 with why (a sentence) for anything else. */
int sf_proxy_header_parse(const unsigned char *data, size_t n, sf_proxy_header *h,
                          const char **why);

#endif
