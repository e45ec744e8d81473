/* WebSocket (RFC 6455) on a connection: the HTTP upgrade (handshake with
 * OpenSSL's SHA-1 and base64), then framing by libwslay inside our epoll
 * loop. Applications (sessions.c) see whole messages through a handler. */
#ifndef SF_WEBSOCKET_H
#define SF_WEBSOCKET_H

#include <stddef.h>
#include <stdint.h>

#include "connection.h"
#include "http_session.h"

extern const sf_conn_proto sf_ws_proto;

typedef struct sf_ws_handler {
    /* The upgrade is done: the connection speaks WebSocket. */
    void (*on_open)(sf_conn *c, void *ctx);
    /* A whole text (binary 0) or binary message. */
    void (*on_message)(sf_conn *c, void *ctx, int binary, const unsigned char *data, size_t len);
    /* Every queued message went out: a slow client may catch up now. */
    void (*on_drained)(sf_conn *c, void *ctx);
    /* The connection is going away (called once, from its free). */
    void (*on_close)(sf_conn *c, void *ctx);
    /* Optional: 1 while the application wants no further frame parsed yet
     * (an edit of this client still being applied): its input waits, so a
     * close frame behind it can't overtake the answer (wslay sends control
     * frames before queued messages). Asked again whenever the connection
     * progresses. */
    int (*hold)(sf_conn *c, void *ctx);
} sf_ws_handler;

/* Answer the upgrade request r: 0 once the 101 reply is queued (the
 * connection switches to WebSocket after this request), or the HTTP status
 * to refuse it with (400 bad handshake, 426 wrong version). */
int sf_ws_accept(sf_conn *c, const sf_http_request *r, const sf_ws_handler *h, void *ctx);

/* A message for sf_ws_send_msgs. */
typedef struct sf_ws_msg {
    int binary;
    const void *data;
    size_t len;
} sf_ws_msg;

/* Send n messages: queued through wslay each, but when nothing is queued
 * ahead they are framed and written to the socket straight from the callers'
 * buffers (sf_conn_write_iov: no copy into wslay's queue, none into the
 * connection's, unless the socket takes only part). -1 if the connection's
 * queue is over its cap (the caller decides: drop, coalesce or close). */
int sf_ws_send_msgs(sf_conn *c, const sf_ws_msg *m, int n);

/* Messages queued and not yet handed to the socket. */
size_t sf_ws_queued(const sf_conn *c);

/* Start the closing handshake with code and reason (RFC 6455 §7.4). */
void sf_ws_close(sf_conn *c, uint16_t code, const char *reason);

#define SF_WS_MAX_QUEUED 256 /* messages; past it sf_ws_send_msgs refuses */

#endif
