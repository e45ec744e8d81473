/* sketchfaced's state: listeners, connections, the characters held in
 * memory, metrics and the access log; and its lifecycle (start, run until
 * SIGTERM/SIGINT, drain, stop). */
#ifndef SF_SERVER_H
#define SF_SERVER_H

#include <pthread.h>
#include <stdio.h>

#include "connection.h"
#include "event_loop.h"
#include "metrics.h"
#include "registry.h"
#include "server_config.h"

/* A listening socket and the protocol its connections speak. */
typedef struct sf_listener {
    sf_server *srv;
    const sf_conn_proto *proto;
    int fd;                      /* -1 when closed */
} sf_listener;

struct sf_server {
    sf_server_config cfg;
    sf_loop *loop;
    sf_registry registry;
    struct sf_sessions *sessions; /* shared posing sessions (sessions.h) */
    struct sf_pool *pool;        /* compute threads for posing (compute_pool.h) */
    sf_metrics metrics;
    FILE *access_log;            /* NULL: off */
    sf_listener http, binary;
    int spare_fd;                /* released to refuse a client politely at EMFILE */
    int web_fd;                  /* the static files' folder, -1 if absent */
    sf_conn *conns;              /* every open connection */
    sf_conn *sweep_next;         /* the sweep's next connection (sf_conn_free moves it on) */
    int n_counted;               /* of them, those held against the limits (not refusals) */
    int draining;                /* SIGTERM seen: no new connections or requests */
    uint64_t drain_deadline_ms;
    unsigned ip_counts[SF_ADDR_SLOTS]; /* open connections per peer-address slot */
    /* --loops N: loop 0 (this struct) holds N - 1 peers, each a whole server
     * of its own (loop, listeners, connections, limits, metrics) on its own
     * thread, sharing loop 0's read-only registry and access log. */
    struct sf_server *peers;
    int n_peers;
    int loop_index;              /* 0 for loop 0 */
    struct sf_server *main;      /* peers: loop 0; NULL on loop 0 */
    int wake_pipe[2];            /* peers: loop 0 forwards SIGTERM here */
    int handoff_pipe[2];         /* peers, --loops-handoff: connections loop 0 accepted */
    unsigned next_loop;          /* loop 0, --loops-handoff: the next one's loop */
    pthread_t thread;            /* peers: the thread running its loop */
};

/* Load the characters and bind the listeners. Messages go to stderr. */
sf_code sf_server_start(sf_server *s, const sf_server_config *cfg, sf_error *err);
/* Serve until a signal asks to stop and the connections have drained. */
void sf_server_run(sf_server *s);
void sf_server_free(sf_server *s);

/* The access log line of one request (when the log is on). */
void sf_server_log(sf_server *s, const sf_conn *c, const char *method, const char *target,
                   size_t target_len, int status, size_t bytes, double seconds);

#endif
