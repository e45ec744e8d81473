/* One event loop's server: its listeners, connections, limits, timeouts,
 * metrics and access log, and its lifecycle (start, run until SIGTERM/SIGINT,
 * drain, stop). It knows no protocol: each listener is handed one (a table
 * of callbacks, connection.h) and the layers above hand it the shared state
 * their handlers reach through c->srv (sf_server_parts; app.c wires them). */
#ifndef SF_SERVER_H
#define SF_SERVER_H

#include <pthread.h>
#include <stdio.h>

#include "connection.h"
#include "event_loop.h"
#include "metrics.h"
#include "server_config.h"
#include "sf_error.h"

/* What the layers above give the server. The registry is theirs: the
 * server only carries it to the handlers (c->srv). */
typedef struct sf_server_parts {
    sf_service http, binary;
    struct sf_registry *registry;        /* the characters: changed on loop 0's thread only */
    int web_fd;                          /* the static files' folder, -1 if absent */
    void (*thread_start)(int slot);      /* on each compute thread and peer loop, first */
} sf_server_parts;

/* A listening socket and what its connections speak. */
typedef struct sf_listener {
    sf_server *srv;
    sf_service service;
    int fd;                      /* -1 when closed */
} sf_listener;

struct sf_server {
    sf_server_config cfg;
    sf_loop *loop;
    struct sf_registry *registry; /* the characters (posing/registry.h): uploads change it, on
                                     loop 0's thread only (they are off with --loops) */
    struct sf_sessions *sessions; /* shared posing sessions (sessions/sessions.h), NULL: off;
                                     the app's, set once they are open */
    struct sf_pool *pool;        /* compute threads for posing (compute_pool.h) */
    struct sf_pool *background;  /* one thread for long jobs (training an upload), which
                                    must never hold up posing; loop 0 only */
    void (*thread_start)(int slot);
    sf_metrics metrics;
    FILE *access_log;            /* NULL: off */
    sf_listener http, binary;
    int spare_fd;                /* released to refuse a client politely at EMFILE */
    int web_fd;                  /* the static files' folder (the app's), -1 if absent */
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

/* Bind the listeners, start the compute pool (cfg->threads threads; with
 * --loops, cfg->loops - 1 peer loops instead). Messages go to stderr. */
sf_code sf_server_start(sf_server *s, const sf_server_config *cfg, const sf_server_parts *parts,
                        sf_error *err);
/* Serve until a signal asks to stop and the connections have drained. */
void sf_server_run(sf_server *s);
void sf_server_free(sf_server *s);

#endif
