/* sketchfaced: the posing server. One process, one epoll loop; see README.md
 * ("The server") for the API and every limit. */
#include <errno.h>
#include <getopt.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <cblas.h>

#include "app.h"

static void usage(FILE *f, const sf_server_config *d, const sf_draco_opts *draco)
{
    fprintf(f,
            "usage: sketchfaced [options]\n"
            "  --listen HOST:PORT          HTTP (default %s; port 0 picks one)\n"
            "  --listen-binary HOST:PORT   binary protocol port (default: none)\n"
            "  --characters DIR            character folders (default %s)\n"
            "  --models DIR                model file cache: load DIR/<id>.skfm, train and write if absent\n"
            "  --web DIR                   static files served at / (default %s)\n"
            "  --access-log -|FILE|off     one line per request (default -, stderr)\n"
            "  --max-connections N         over it: 503 (default %d)\n"
            "  --max-connections-per-ip N  over it: 429 (default %d)\n"
            "  --max-header-bytes N        request line + headers, else 431 (default %zu)\n"
            "  --max-body-bytes N          HTTP body, else 413 (default %zu)\n"
            "  --max-frame-bytes N         binary frame payload, else error 413 (default %zu)\n"
            "  --max-output-bytes N        replies queued per connection before it stops reading (default %zu)\n"
            "  --request-timeout-ms N      first byte to whole request, else 408 (default %d)\n"
            "  --idle-timeout-ms N         idle keep-alive connections close (default %d)\n"
            "  --write-timeout-ms N        a client not reading its reply is dropped (default %d)\n"
            "  --drain-timeout-ms N        SIGTERM: time given to in-flight requests (default %d)\n"
            "  --data DIR                  sessions database folder (default $SKETCHFACE_DATA,\n"
            "                              else $XDG_DATA_HOME/sketchface or ~/.local/share/sketchface)\n"
            "  --max-sessions N            open shared sessions (default %d)\n"
            "  --max-participants N        WebSocket clients per session (default %d)\n"
            "  --draco-bits N              position quantisation bits, 8-20 (default %d)\n"
            "  --draco-speed N             Draco speed 0 (smallest) - 10 (fastest) (default %d)\n"
            "  --draco-stream-entropy      pose stream replies through Draco's entropy coder, as\n"
            "                              sessions' frames always are (43 %% smaller, ~0.9 ms\n"
            "                              more per frame; default: off)\n"
            "  --draco-encoder-only        every full mesh through Draco's own encoder, not the\n"
            "                              templated writer (the same bytes, ~3 ms slower; for A/B)\n"
            "  --threads N                 compute threads posing and encoding beside the event\n"
            "                              loop, 0-64; 0 poses on the loop (default: online CPUs)\n"
            "  --loops N                   N event loops on N threads sharing the ports\n"
            "                              (SO_REUSEPORT), each posing itself; no compute threads,\n"
            "                              no shared sessions; limits count per loop (default 1)\n"
            "  --loops-handoff             with --loops: loop 0 accepts and deals the connections\n"
            "                              round-robin to the loops instead of SO_REUSEPORT\n"
            "  --instance-name NAME        sent as X-Sketchface-Instance and in /healthz\n"
            "                              (1-64 of A-Z a-z 0-9 . _ -; default: none)\n"
            "  --cors-origin LIST          other origins whose pages may call the API, comma-separated\n"
            "                              (e.g. https://tools.studio.lan; default: same origin only)\n"
            "  --allow-root                run as root on a non-loopback address (not advised)\n",
            d->listen, d->characters_dir, d->web_dir, d->max_connections,
            d->max_connections_per_ip, d->max_header_bytes, d->max_body_bytes,
            d->max_frame_bytes, d->max_output_bytes, d->request_timeout_ms, d->idle_timeout_ms,
            d->write_timeout_ms, d->drain_timeout_ms, d->max_sessions, d->max_participants,
            draco->position_bits, draco->speed);
}

/* A whole decimal number in [lo, hi], or exit with a message. */
static long long number(const char *opt, const char *s, long long lo, long long hi)
{
    char *end;
    errno = 0;
    long long v = strtoll(s, &end, 10);
    if (errno || end == s || *end || v < lo || v > hi) {
        fprintf(stderr, "sketchfaced: --%s must be a whole number in %lld-%lld\n", opt, lo, hi);
        exit(2);
    }
    return v;
}

/* A listen address on the loopback interface ("127.x.y.z:P" or "[::1]:P"). */
static int is_loopback(const char *spec)
{
    return strncmp(spec, "127.", 4) == 0 || strncmp(spec, "[::1]:", 6) == 0;
}

int main(int argc, char **argv)
{
    sf_server_config cfg;
    sf_server_config_default(&cfg);
    sf_draco_opts draco = SF_DRACO_DEFAULTS;
    enum { LISTEN = 256, LISTEN_BINARY, CHARACTERS, MODELS, WEB, ACCESS_LOG, MAX_CONN,
           MAX_CONN_IP, MAX_HEADER, MAX_BODY, MAX_FRAME, MAX_OUTPUT, REQ_TIMEOUT, IDLE_TIMEOUT,
           WRITE_TIMEOUT, DRAIN_TIMEOUT, DATA, MAX_SESSIONS, MAX_PARTICIPANTS, DRACO_BITS,
           DRACO_SPEED, DRACO_STREAM_ENTROPY, DRACO_ENCODER_ONLY, THREADS, LOOPS, LOOPS_HANDOFF,
           INSTANCE_NAME, CORS_ORIGIN, ALLOW_ROOT };
    static const struct option opts[] = {
        {"listen", required_argument, NULL, LISTEN},
        {"listen-binary", required_argument, NULL, LISTEN_BINARY},
        {"characters", required_argument, NULL, CHARACTERS},
        {"models", required_argument, NULL, MODELS},
        {"web", required_argument, NULL, WEB},
        {"access-log", required_argument, NULL, ACCESS_LOG},
        {"max-connections", required_argument, NULL, MAX_CONN},
        {"max-connections-per-ip", required_argument, NULL, MAX_CONN_IP},
        {"max-header-bytes", required_argument, NULL, MAX_HEADER},
        {"max-body-bytes", required_argument, NULL, MAX_BODY},
        {"max-frame-bytes", required_argument, NULL, MAX_FRAME},
        {"max-output-bytes", required_argument, NULL, MAX_OUTPUT},
        {"request-timeout-ms", required_argument, NULL, REQ_TIMEOUT},
        {"idle-timeout-ms", required_argument, NULL, IDLE_TIMEOUT},
        {"write-timeout-ms", required_argument, NULL, WRITE_TIMEOUT},
        {"drain-timeout-ms", required_argument, NULL, DRAIN_TIMEOUT},
        {"data", required_argument, NULL, DATA},
        {"max-sessions", required_argument, NULL, MAX_SESSIONS},
        {"max-participants", required_argument, NULL, MAX_PARTICIPANTS},
        {"draco-bits", required_argument, NULL, DRACO_BITS},
        {"draco-speed", required_argument, NULL, DRACO_SPEED},
        {"draco-stream-entropy", no_argument, NULL, DRACO_STREAM_ENTROPY},
        {"draco-encoder-only", no_argument, NULL, DRACO_ENCODER_ONLY},
        {"threads", required_argument, NULL, THREADS},
        {"loops", required_argument, NULL, LOOPS},
        {"loops-handoff", no_argument, NULL, LOOPS_HANDOFF},
        {"instance-name", required_argument, NULL, INSTANCE_NAME},
        {"cors-origin", required_argument, NULL, CORS_ORIGIN},
        {"allow-root", no_argument, NULL, ALLOW_ROOT},
        {"help", no_argument, NULL, 'h'},
        {NULL, 0, NULL, 0}};
    int ch, allow_root = 0;
    while ((ch = getopt_long(argc, argv, "h", opts, NULL)) != -1) {
        const char *name = NULL;
        for (const struct option *o = opts; o->name; o++)
            if (o->val == ch)
                name = o->name;
        switch (ch) {
        case LISTEN: cfg.listen = optarg; break;
        case LISTEN_BINARY: cfg.listen_binary = optarg; break;
        case CHARACTERS: cfg.characters_dir = optarg; break;
        case MODELS: cfg.models_dir = optarg; break;
        case WEB: cfg.web_dir = optarg; break;
        case ACCESS_LOG: cfg.access_log = optarg; break;
        case MAX_CONN: cfg.max_connections = (int)number(name, optarg, 1, 1 << 20); break;
        case MAX_CONN_IP: cfg.max_connections_per_ip = (int)number(name, optarg, 1, 1 << 20); break;
        case MAX_HEADER: cfg.max_header_bytes = (size_t)number(name, optarg, 256, 1 << 20); break;
        case MAX_BODY: cfg.max_body_bytes = (size_t)number(name, optarg, 16, 1 << 30); break;
        case MAX_FRAME: cfg.max_frame_bytes = (size_t)number(name, optarg, 16, 1 << 30); break;
        case MAX_OUTPUT: cfg.max_output_bytes = (size_t)number(name, optarg, 4096, 1LL << 32); break;
        case REQ_TIMEOUT: cfg.request_timeout_ms = (int)number(name, optarg, 1, INT_MAX); break;
        case IDLE_TIMEOUT: cfg.idle_timeout_ms = (int)number(name, optarg, 1, INT_MAX); break;
        case WRITE_TIMEOUT: cfg.write_timeout_ms = (int)number(name, optarg, 1, INT_MAX); break;
        case DRAIN_TIMEOUT: cfg.drain_timeout_ms = (int)number(name, optarg, 0, INT_MAX); break;
        case DATA: cfg.data_dir = optarg; break;
        case MAX_SESSIONS: cfg.max_sessions = (int)number(name, optarg, 1, 1 << 20); break;
        case MAX_PARTICIPANTS: cfg.max_participants = (int)number(name, optarg, 1, 1 << 16); break;
        case DRACO_BITS: draco.position_bits = (int)number(name, optarg, 8, 20); break;
        case DRACO_SPEED: draco.speed = (int)number(name, optarg, 0, 10); break;
        case DRACO_STREAM_ENTROPY: draco.stream_entropy = 1; break;
        case DRACO_ENCODER_ONLY: draco.draco_writer = 1; break;
        case THREADS: cfg.threads = (int)number(name, optarg, 0, 64); break;
        case LOOPS: cfg.loops = (int)number(name, optarg, 1, 64); break;
        case LOOPS_HANDOFF: cfg.loops_handoff = 1; break;
        case INSTANCE_NAME:
            /* It goes into a response header as is: only a token's bytes. */
            if (!optarg[0] || strlen(optarg) > 64 ||
                strspn(optarg, "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789._-") !=
                    strlen(optarg)) {
                fprintf(stderr, "sketchfaced: --instance-name must be 1-64 of A-Z a-z 0-9 . _ -\n");
                return 2;
            }
            cfg.instance_name = optarg;
            break;
        case CORS_ORIGIN: cfg.cors_origins = optarg; break;
        case ALLOW_ROOT: allow_root = 1; break;
        case 'h': usage(stdout, &cfg, &draco); return 0;
        default: usage(stderr, &cfg, &draco); return 2;
        }
    }
    if (optind != argc) {
        usage(stderr, &cfg, &draco);
        return 2;
    }
    if (cfg.loops > 1 && cfg.threads > 0) {
        fprintf(stderr, "sketchfaced: --loops poses on each loop: give --threads 0 or leave it out\n");
        return 2;
    }
    if (geteuid() == 0) {
        /* A bug exploited in a server running as root owns the machine. */
        int exposed = !is_loopback(cfg.listen) ||
                      (cfg.listen_binary && !is_loopback(cfg.listen_binary));
        if (exposed && !allow_root) {
            fprintf(stderr, "sketchfaced: refusing to serve a network as root: run it as an "
                            "unprivileged user (SECURITY.md), or pass --allow-root\n");
            return 2;
        }
        fprintf(stderr, "sketchfaced: warning: running as root; an unprivileged user is safer\n");
    }
    /* One process, one core: requests are small and many, so BLAS threads
     * would only contend with the event loop. Scale out with processes. */
    openblas_set_num_threads(1);
    sf_app app;
    sf_error err = {0};
    if (sf_app_start(&app, &cfg, &draco, &err) != SF_OK) {
        fprintf(stderr, "sketchfaced: %s\n", err.message);
        return 1;
    }
    fprintf(stderr, "sketchfaced: ready, %d character%s\n", app.registry.n,
            app.registry.n == 1 ? "" : "s");
    sf_app_run(&app);
    sf_app_free(&app);
    fprintf(stderr, "sketchfaced: stopped\n");
    return 0;
}
