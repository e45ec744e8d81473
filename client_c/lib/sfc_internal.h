/* Internals of libsketchface-client shared between its files (and the load
 * generator, which reuses the address parsing and the HTTP request writer). */
#ifndef SFC_INTERNAL_H
#define SFC_INTERNAL_H

#include <stddef.h>
#include <stdint.h>
#include <sys/socket.h>

#include "sketchface_client.h"

/* Largest reply body accepted on either transport. */
#define SFC_MAX_REPLY (64u << 20)

struct sfc_client {
    sfc_transport transport;
    int fd;                       /* -1 while not connected */
    struct sockaddr_storage addr;
    socklen_t addr_len;
    char host[72];                /* HTTP Host header value, e.g. "[::1]:8080" */
    int timeout_ms;
    uint32_t next_id;             /* binary request ids */
    int reused;                   /* a reply was already read on this connection */
    uint8_t reply_version; /* the header version of the last binary reply */
    int got_reply_bytes;          /* the current call received some reply bytes */
};

/* ---- sfc_error.c ---- */
sfc_code sfc_fail(sfc_error *err, sfc_code code, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));
/* Record a server refusal (SFC_ERR_SERVER); error/detail need not be
 * NUL-terminated. */
sfc_code sfc_server_error(sfc_error *err, int status, const char *error, size_t error_len,
                          const char *detail, size_t detail_len);

/* ---- sfc_utf8.c ---- */
/* Whether p[0..n) is well-formed UTF-8. */
int sfc_utf8_valid(const unsigned char *p, size_t n);

/* ---- sfc_socket.c ---- */
/* Parse a numeric address and port; host receives the Host header value. */
sfc_code sfc_parse_address(const char *addr, int port, struct sockaddr_storage *sa,
                           socklen_t *sa_len, char host[72], sfc_error *err);
/* A host name or numeric address → up to max numeric addresses, in the
 * resolver's order (a numeric one: itself, no lookup). The tools call it
 * before connecting, sfc_connect and sfc_session_join taking numeric
 * addresses only; the lookup itself has no deadline. Returns how many, or -1
 * with err set (SFC_ERR_CONNECT: the name does not resolve). */
#define SFC_ADDR_MAX 64 /* INET6_ADDRSTRLEN and a NUL, rounded up */
int sfc_resolve(const char *name, char addrs[][SFC_ADDR_MAX], int max, sfc_error *err);
/* Whether sa is a loopback address (127/8 or ::1). */
int sfc_is_loopback(const struct sockaddr_storage *sa);
int64_t sfc_now_ms(void);
/* Open c->fd (blocking, TCP_NODELAY) by deadline (sfc_now_ms() clock). */
sfc_code sfc_sock_connect(sfc_client *c, int64_t deadline, sfc_error *err);
void sfc_sock_close(sfc_client *c);
sfc_code sfc_sock_send(sfc_client *c, const void *data, size_t n, int64_t deadline,
                       sfc_error *err);
/* Receive up to cap bytes (at least 1) into buf; *got = 0 at end of stream. */
sfc_code sfc_sock_recv(sfc_client *c, void *buf, size_t cap, size_t *got, int64_t deadline,
                       sfc_error *err);

/* ---- sfc_transport_binary.c ---- */
/* Send the frame in req (its request id is req_id) and read the reply frame
 * to it. A reply of type `expect` leaves its payload (malloc'd) in *payload;
 * an SFP_ERROR reply becomes SFC_ERR_SERVER. */
sfc_code sfc_binary_call(sfc_client *c, const sfp_buf *req, uint32_t req_id, sfp_type expect,
                         unsigned char **payload, size_t *payload_len, int64_t deadline,
                         sfc_error *err);

/* ---- sfc_transport_http.c ---- */
typedef struct sfc_http_response {
    int status;
    char content_type[96]; /* lower case, parameters stripped */
    int keep_alive;
    unsigned char *body;   /* malloc'd (NUL-terminated for convenience) */
    size_t body_len;
} sfc_http_response;

/* Append an HTTP/1.1 request to b (with Host, keep-alive, and Content-Length
 * when body is non-NULL). */
void sfc_http_write_request(sfp_buf *b, const char *method, const char *path,
                            const char *host, const char *accept, const char *content_type,
                            const void *body, size_t body_len);
/* Append s percent-encoded (RFC 3986 unreserved characters kept). */
void sfc_http_put_escaped(sfp_buf *b, const char *s);
/* Send one request and read its response. The connection is closed
 * afterwards unless the response allows keep-alive. */
sfc_code sfc_http_call(sfc_client *c, const sfp_buf *request, sfc_http_response *resp,
                       int64_t deadline, sfc_error *err);
void sfc_http_response_free(sfc_http_response *r);
/* Turn a non-2xx response into SFC_ERR_SERVER (reading a JSON or
 * SFP_ERROR body when there is one). */
sfc_code sfc_http_error(const sfc_http_response *r, sfc_error *err);

/* ---- sfc_characters.c ---- */
sfc_code sfc_characters_from_proto(const sfp_characters *in, sfc_characters *out,
                                   sfc_error *err);
sfc_code sfc_characters_from_json(const char *text, size_t len, sfc_characters *out,
                                  sfc_error *err);

/* ---- sfc_arena.c: one free for many small allocations ---- */
typedef struct sfc_arena sfc_arena;
void *sfc_arena_alloc(sfc_arena **a, size_t size); /* zeroed; NULL on failure */
char *sfc_arena_strndup(sfc_arena **a, const char *s, size_t n);
void sfc_arena_free(sfc_arena *a);

#endif
