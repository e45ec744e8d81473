/* One client connection: its socket, input and output buffers, timeouts
 * and the protocol spoken on it (HTTP or binary frames). The connection
 * layer moves bytes; the protocol layer (http_session.c, binary_session.c)
 * turns input into replies appended to out. */
#ifndef SF_CONNECTION_H
#define SF_CONNECTION_H

#include <stdint.h>

#include "sketchface_proto.h"

typedef struct sf_server sf_server;
typedef struct sf_job sf_job;
typedef struct sf_conn sf_conn;

typedef struct sf_conn_proto {
    const char *name;
    int (*init)(sf_conn *c);
    /* Consume input from c->in (starting at c->in_off); may append replies
     * to c->out, pause reading (sf_conn_output_full) or ask to close. */
    void (*feed)(sf_conn *c);
    /* 1 when no request is partly received or being answered. */
    int (*idle)(const sf_conn *c);
    /* The request took longer than the request timeout: reply and close. */
    void (*timeout)(sf_conn *c);
    /* Optional: called by the sweep (keep-alive pings, own timeouts). */
    void (*tick)(sf_conn *c, uint64_t now_ms);
    void (*free)(sf_conn *c);
    /* The whole reply that refuses a connection the limits leave no room
     * for (status 429 or 503, error the reason), before it says anything. */
    void (*refuse)(int status, const char *error, sfp_buf *out);
} sf_conn_proto;

/* What a listener's connections speak: a protocol and its context, handed
 * to each connection as c->proto_ctx (e.g. the HTTP layer's handler). */
typedef struct sf_service {
    const sf_conn_proto *proto;
    const void *ctx;
} sf_service;

struct sf_conn {
    sf_server *srv;
    const sf_conn_proto *proto;
    const void *proto_ctx;       /* the listener's context for proto (sf_service) */
    void *session;               /* the protocol's state */
    const sf_conn_proto *next_proto; /* set by an upgrade: spoken after this request */
    void *next_ctx;              /* handed to next_proto->init */
    int fd;
    unsigned char addr[16];      /* peer address (IPv4 uses the first 4) */
    int addr_len;
    char peer[48];               /* printable peer address, for logs (through a trusted
                                    proxy: the current request's client) */
    int proxied;                 /* the peer is a trusted proxy: not counted per address */
    int awaiting_proxy_header;   /* --proxy-protocol: its PROXY header is still to come */
    int client_counted;          /* a request or WebSocket of it holds client_slot */
    int client_from_xff;         /* proxied: peer is X-Forwarded-For's, not the proxy's */
    unsigned client_slot;
    sfp_buf in;
    size_t in_off;               /* bytes of in already consumed */
    sfp_buf out;
    size_t out_off;              /* bytes of out already written */
    uint64_t request_started_ms; /* 0 unless a request is partly received */
    uint64_t last_activity_ms;   /* last byte read or written */
    uint64_t last_read_ms;       /* last byte read: what the peer did, not us */
    int read_paused;             /* too much output queued: not reading */
    int peer_eof;                /* the client shut down its sending side */
    int close_after_write;       /* finish writing out, then close */
    int lingering;               /* closing: draining unread input first */
    int counted;                 /* holds a slot in the connection limits */
    sf_job *job;                 /* a request computing off the loop: read nothing more */
    sf_job *parked;              /* c->job between parts of a streamed reply (waits for
                                    the output to drain) */
    struct sf_pool *parked_pool; /* where it goes back */
    int input_held;              /* the protocol parses no more input for now: read nothing */
    int feeding;                 /* inside proto->feed: sf_conn_progress waits for it */
    sf_conn *prev, *next;        /* the server's list of connections */
};

/* Too much output is queued: the protocol must stop consuming input. */
int sf_conn_output_full(const sf_conn *c);

/* Close once the queued output is written (with a lingering close, so a
 * client still sending a body it was refused receives the reply). */
void sf_conn_close_after_write(sf_conn *c);

/* A new connection on fd speaking service's protocol; refusal (a reply
 * already encoded, e.g. 503) makes it answer with those bytes and close.
 * NULL (and fd closed) on failure. */
sf_conn *sf_conn_new(sf_server *s, int fd, const void *sockaddr, const sf_service *service,
                     const void *refusal, size_t refusal_len);
/* Close and free now. */
void sf_conn_free(sf_conn *c);

/* Feed, write and update the events waited for (after replies were queued
 * outside an I/O event, e.g. by a timeout, or pushed by another
 * connection's input). 0 if the connection was freed. Inside c's own feed
 * it does nothing (1): c is written when the feed returns. */
int sf_conn_progress(sf_conn *c);

/* Through a trusted proxy (c->proxied), the request's client: the
 * right-most entry of xff (an X-Forwarded-For value; NULL: none) not itself
 * a trusted proxy, else the proxy; it becomes c->peer and holds a place
 * under the per-address limit until sf_conn_client_end (or the connection
 * ends: a WebSocket holds it for its life). 0, or 429 over the limit. A
 * connection not from a trusted proxy: 0, nothing changes. */
int sf_conn_client_begin(sf_conn *c, const char *xff);
void sf_conn_client_end(sf_conn *c);

/* Whether the request's client is on this machine (a loopback address);
 * through a trusted proxy, by X-Forwarded-For only. */
int sf_conn_client_is_loopback(const sf_conn *c);

/* Peer addresses are counted in SF_ADDR_SLOTS hashed slots (for the
 * per-address connection limit; a collision only makes it stricter). */
#define SF_ADDR_SLOTS 4096u
unsigned sf_addr_slot(const unsigned char *addr, int len);

/* A connection without a socket (fd -1, not watched), for the fuzz targets:
 * sf_conn_pump hands it input and collects what it would write. */
sf_conn *sf_conn_new_detached(sf_server *s, const sf_service *service);
/* Feed len bytes through the protocol exactly as the event loop would (upgrades
 * and pushed messages included) and append every byte it would send to
 * written (may be NULL). Returns 1 while the connection would stay open,
 * 0 once it asked to close (it is not freed: call sf_conn_free). */
int sf_conn_pump(sf_conn *c, const void *data, size_t len, sfp_buf *written);

/* A reply computed in parts (a streamed animation): c's job j goes back to
 * pool once c's queued output is under half of --max-output-bytes (at once
 * if it is already), so a slow reader holds one part in memory, not the
 * whole reply, and a fast one never waits. c still reads nothing; if it
 * closes first (the write timeout cuts a reader that stopped), j's done()
 * runs with its owner NULL. */
void sf_conn_job_resume_when_drained(sf_conn *c, struct sf_pool *pool, sf_job *j);

/* Bytes queued and not yet written. */
size_t sf_conn_pending(const sf_conn *c);

/* Append the iovecs' bytes to the output; when nothing is queued ahead,
 * they go straight to the socket from the caller's buffers (one sendmsg,
 * no copy) and only what it did not take is queued. Errors surface at the
 * next write. For a message pushed to many connections. */
struct iovec;
void sf_conn_write_iov(sf_conn *c, const struct iovec *iov, int n);

#endif
