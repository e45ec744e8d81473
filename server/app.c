#include "app.h"

#include <fcntl.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "binary_session.h"
#include "file_io.h"
#include "routes.h"
#include "session_store.h"
#include "sessions.h"

/* --threads -1: one per online CPU (at most 64). With --loops each loop
 * poses on its own thread instead. */
static int compute_threads(const sf_server_config *cfg)
{
    if (cfg->loops > 1)
        return 0;
    if (cfg->threads >= 0)
        return cfg->threads;
    long cpus = sysconf(_SC_NPROCESSORS_ONLN);
    return cpus > 0 ? (int)(cpus < 64 ? cpus : 64) : 1;
}

sf_code sf_app_start(sf_app *a, const sf_server_config *cfg, const sf_draco_opts *draco,
                     double stroke_reach_cm, sf_error *err)
{
    memset(a, 0, sizeof *a);
    a->web_fd = -1;
    sf_server_config net = *cfg;
    net.threads = compute_threads(cfg);
    int loops = cfg->loops > 1 ? cfg->loops : 1;
    char data_dir[4096];
    if (cfg->data_dir)
        snprintf(data_dir, sizeof data_dir, "%s", cfg->data_dir);
    else if (sf_store_default_dir(data_dir, sizeof data_dir) != 0)
        return sf_fail(err, SF_ERR_INVALID, "no folder for the sessions database: give --data DIR");
    sf_code rc = sf_registry_load(&a->registry, cfg->characters_dir, cfg->models_dir, draco,
                                  stderr, err);
    if (rc != SF_OK)
        return rc;
    /* Characters uploaded while it ran before (POST /v1/characters). */
    snprintf(a->data_dir, sizeof a->data_dir, "%s", data_dir);
    net.data_dir = a->data_dir;
    char uploads[4096 + 16];
    snprintf(uploads, sizeof uploads, "%s/characters", data_dir);
    sf_error dir_err = {0};
    if (sf_make_dirs(uploads, &dir_err) != SF_OK) /* the others still serve */
        fprintf(stderr, "sketchfaced: %s; uploads will fail\n", dir_err.message);
    if ((rc = sf_registry_load_uploads(&a->registry, uploads, stderr, err)) != SF_OK)
        goto fail;
    sf_registry_set_reach(&a->registry, stroke_reach_cm);
    /* One set of encoders per thread that encodes: the loop (slot 0), each
     * compute thread, or each loop. */
    int slots = net.threads + 1 > loops ? net.threads + 1 : loops;
    if ((rc = sf_registry_set_slots(&a->registry, slots, err)) != SF_OK)
        goto fail;
    a->web_fd = open(cfg->web_dir, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (a->web_fd < 0)
        fprintf(stderr, "sketchfaced: %s: no static files will be served\n", cfg->web_dir);
    sf_server_parts parts = {
        .http = {.proto = &sf_http_proto, .ctx = &sf_api_handler},
        .binary = {.proto = &sf_binary_proto},
        .registry = &a->registry,
        .web_fd = a->web_fd,
        .thread_start = sf_codec_slot_set,
    };
    if ((rc = sf_server_start(&a->server, &net, &parts, err)) != SF_OK)
        goto fail;
    /* --loops: a session's participants must share one loop, and the kernel
     * picks the loop per connection, so sessions are off (503, README). */
    if (loops == 1) {
        if ((rc = sf_sessions_open(&a->server, data_dir, &a->sessions, err)) != SF_OK)
            goto fail;
        a->server.sessions = a->sessions;
        fprintf(stderr, "sketchfaced: sessions in %s/sketchface.db\n", data_dir);
    }
    return SF_OK;
fail:
    sf_app_free(a);
    return rc;
}

void sf_app_run(sf_app *a) { sf_server_run(&a->server); }

void sf_app_free(sf_app *a)
{
    sf_server_free(&a->server); /* the pool's last jobs still reach the sessions */
    sf_sessions_free(a->sessions);
    sf_registry_free(&a->registry);
    if (a->web_fd >= 0)
        close(a->web_fd);
    memset(a, 0, sizeof *a);
    a->web_fd = -1;
}
