/* sketchfaced wired together: the characters (posing/registry), the HTTP
 * API and the binary protocol on the server's listeners (net/server), and
 * the shared sessions (sessions/). The one place that knows every layer. */
#ifndef SF_APP_H
#define SF_APP_H

#include "draco_codec.h"
#include "registry.h"
#include "server.h"
#include "sf_error.h"

typedef struct sf_app {
    sf_registry registry;
    sf_server server;            /* loop 0 (and, with --loops, its peers) */
    struct sf_sessions *sessions;
    int web_fd;                  /* -1: no static files */
    char data_dir[4096];         /* sessions and uploads (the server's cfg.data_dir) */
} sf_app;

/* Load (or train) the characters (their strokes matched within
 * stroke_reach_cm, labeling.h), bind the listeners and restore the
 * sessions. Messages go to stderr. On failure everything is freed. */
sf_code sf_app_start(sf_app *a, const sf_server_config *cfg, const sf_draco_opts *draco,
                     double stroke_reach_cm, sf_error *err);
/* Serve until SIGTERM/SIGINT and the drain. */
void sf_app_run(sf_app *a);
void sf_app_free(sf_app *a);

#endif
