#include "fuzz_common.h"

#include <cblas.h>
#include <fcntl.h>
#include <jansson.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "binary_session.h"
#include "compute_pool.h"
#include "http_session.h"
#include "routes.h"
#include "sessions.h"
#include "test_util.h"

void fuzz_init(void) { openblas_set_num_threads(1); }

static char temp_dir[64];

static void remove_temp_dir(void)
{
    if (!temp_dir[0])
        return;
    char cmd[128];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", temp_dir);
    if (system(cmd) != 0)
        fprintf(stderr, "fuzz: could not remove %s\n", temp_dir);
}

const char *fuzz_temp_dir(void)
{
    if (!temp_dir[0]) {
        /* tmpfs when there is one: the session store fsyncs every edit. */
        const char *base = access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
        snprintf(temp_dir, sizeof temp_dir, "%s/sf-fuzz-XXXXXX", base);
        if (!mkdtemp(temp_dir)) {
            perror("fuzz: mkdtemp");
            abort();
        }
        atexit(remove_temp_dir);
    }
    return temp_dir;
}

/* <temp>/characters/tiny: 8 poses of the 6×6 test sheet. */
static const char *characters_dir(void)
{
    static char dir[128];
    if (!dir[0]) {
        snprintf(dir, sizeof dir, "%s/characters", fuzz_temp_dir());
        char *made = tu_make_character(8, 11);
        char mv[400];
        snprintf(mv, sizeof mv, "mv '%s' '%s/tiny'", made, dir); /* maybe across file systems */
        if (mkdir(dir, 0700) != 0 || system(mv) != 0) {
            perror("fuzz: the tiny character");
            abort();
        }
        free(made);
    }
    return dir;
}

static sf_server server;
static int server_up;

static sf_registry registry;

/* What sketchfaced's listeners speak (app.c). */
const sf_service fuzz_http_service = {.proto = &sf_http_proto, .ctx = &sf_api_handler};
const sf_service fuzz_binary_service = {.proto = &sf_binary_proto};

static void stop_server(void)
{
    if (server_up) {
        sf_sessions *sessions = server.sessions;
        sf_server_free(&server);
        sf_sessions_free(sessions);
        sf_registry_free(&registry);
    }
    server_up = 0;
}

sf_server *fuzz_server(void)
{
    if (server_up)
        return &server;
    sf_server *s = &server;
    memset(s, 0, sizeof *s);
    sf_server_config_default(&s->cfg);
    s->cfg.characters_dir = characters_dir();
    s->cfg.models_dir = NULL;
    s->cfg.access_log = "off";
    s->cfg.server_names = "*"; /* the corpora's requests say Host: x */
    /* Small limits keep each input cheap; the limit code paths are the same. */
    s->cfg.max_body_bytes = 64 << 10;
    s->cfg.max_frame_bytes = 64 << 10;
    s->cfg.max_header_bytes = 4096;
    s->cfg.max_sessions = 4;
    s->cfg.max_participants = 4;
    s->cfg.threads = 0;
    s->cfg.cors_origins = "http://studio.example, https://tools.example";
    s->http = (sf_listener){.srv = s, .service = fuzz_http_service, .fd = -1};
    s->binary = (sf_listener){.srv = s, .service = fuzz_binary_service, .fd = -1};
    s->spare_fd = s->web_fd = -1;
    s->registry = &registry;
    char data[160];
    snprintf(data, sizeof data, "%s/data", fuzz_temp_dir());
    sf_error err = {0};
    sf_draco_opts draco = SF_DRACO_DEFAULTS;
    if (sf_registry_load(&registry, s->cfg.characters_dir, NULL, &draco, NULL, &err) != SF_OK ||
        sf_sessions_open(s, data, &s->sessions, &err) != SF_OK || !(s->loop = sf_loop_new(64)) ||
        /* No compute threads: each job runs inside the request, so an
         * input's replies are all there when sf_conn_pump returns. */
        sf_registry_set_slots(&registry, 1, &err) != SF_OK ||
        !(s->pool = sf_pool_new(s->loop, 0, NULL, &err))) {
        fprintf(stderr, "fuzz: cannot start the server: %s\n", err.message);
        abort();
    }
    s->web_fd = open(FUZZ_WEB_DIR, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    server_up = 1;
    atexit(stop_server);
    return s;
}

const sf_model *fuzz_model(void) { return &fuzz_server()->registry->entries[0]->model; }

sfp_buf fuzz_http_exchange(const void *request, size_t len)
{
    sfp_buf out = {0};
    sf_conn *c = sf_conn_new_detached(fuzz_server(), &fuzz_http_service);
    if (!c)
        abort();
    sf_conn_pump(c, request, len, &out);
    sf_conn_free(c);
    return out;
}

/* The body of a reply in b (after the blank line), NUL-terminated in place. */
static char *reply_body(sfp_buf *b)
{
    sfp_put_u8(b, 0);
    char *body = b->data ? strstr((char *)b->data, "\r\n\r\n") : NULL;
    return body ? body + 4 : NULL;
}

void fuzz_delete_sessions(void)
{
    static const char list[] = "GET /v1/sessions HTTP/1.1\r\nHost: f\r\n\r\n";
    sfp_buf reply = fuzz_http_exchange(list, sizeof list - 1);
    char *body = reply_body(&reply);
    json_t *doc = body ? json_loads(body, 0, NULL) : NULL;
    json_t *sessions = json_object_get(doc, "sessions");
    size_t i;
    json_t *s;
    json_array_foreach(sessions, i, s) {
        char req[160];
        int n = snprintf(req, sizeof req, "DELETE /v1/sessions/%s HTTP/1.1\r\nHost: f\r\n\r\n",
                         json_string_value(json_object_get(s, "id")));
        sfp_buf r = fuzz_http_exchange(req, (size_t)n);
        sfp_buf_free(&r);
    }
    json_decref(doc);
    sfp_buf_free(&reply);
}

void fuzz_end_input(sf_conn *c, sfp_buf *out)
{
    if (getenv("FUZZ_SHOW"))
        fwrite(out->data ? (const void *)out->data : "", 1, out->len, stderr);
    sfp_buf_free(out);
    sf_conn_free(c);
    fuzz_delete_sessions();
}
