/* sketchfaced: the posing server. One process, one epoll loop; see README.md
 * ("The server") for the API and every limit.
 * Conventions (docs/cli.md): --version, -h; exit 0 stopped cleanly, 1 could
 * not start, 2 usage error (one line on stderr, before any character loads). */
#include <errno.h>
#include <getopt.h>
#include <limits.h>
#include <netdb.h>
#include <netinet/in.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <cblas.h>

#include "app.h"
#include "cli.h"

#ifndef SKETCHFACE_VERSION
#define SKETCHFACE_VERSION "unknown"
#endif

static void usage(FILE *f, const sf_server_config *d, const sf_draco_opts *draco)
{
    fprintf(f,
            "usage: sketchfaced [options]\n"
            "       sketchfaced --version | --help\n"
            "  --listen HOST:PORT          HTTP (default %s; port 0 picks one; HOST a name,\n"
            "                              an IPv4 address or [IPv6]; a name binds its first address)\n"
            "  --listen-binary HOST:PORT   binary protocol port (default: none)\n"
            "  --characters DIR            character folders (default %s)\n"
            "  --models DIR                model file cache: load DIR/<id>.skfm, train and write if absent\n"
            "  --web DIR                   static files served at / (default %s)\n"
            "  --access-log -|FILE|off     one line per request (default -, stderr)\n"
            "  --max-connections N         over it: 503 (default %d)\n"
            "  --max-connections-per-ip N  over it: 429 (default %d)\n"
            "  --max-header-bytes N        request line + headers, else 431 (default %zu)\n"
            "  --max-body-bytes N          HTTP body, else 413 (default %zu)\n"
            "  --max-upload-bytes N        a character upload (POST /v1/characters), else 413\n"
            "                              (default %zu)\n"
            "  --admin-token TOKEN         clients beyond loopback may upload and delete characters\n"
            "                              with \"Authorization: Bearer TOKEN\" (default: loopback only;\n"
            "                              also $SKETCHFACE_ADMIN_TOKEN, which ps does not show)\n"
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
            "  --max-session-bytes N       edit log a session may hold, else edits get 507\n"
            "                              (default %lld)\n"
            "  --draco-bits N              position quantisation bits, 8-20 (default %d)\n"
            "  --draco-speed N             Draco speed 0 (smallest) - 10 (fastest) (default %d)\n"
            "  --draco-stream-entropy      pose stream replies through Draco's entropy coder, as\n"
            "                              sessions' frames always are (43 %% smaller, ~0.9 ms\n"
            "                              more per frame; default: off)\n"
            "  --draco-encoder-only        every full mesh through Draco's own encoder, not the\n"
            "                              templated writer (the same bytes, ~3 ms slower; for A/B)\n"
            "  --stroke-reach CM           a stroke is matched only to features it passes within\n"
            "                              this of (beyond where the examples take them), 0-10;\n"
            "                              0: any (default 1)\n"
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
            "  --server-name NAME[,...]    Host names answered besides IP addresses and localhost\n"
            "                              (others: 421, against DNS rebinding; * any)\n"
            "  --trusted-proxy CIDR[,...]  load balancers (e.g. 127.0.0.1/32): their connections are not\n"
            "                              counted per address; each request through them counts for\n"
            "                              its client, X-Forwarded-For's right-most untrusted entry\n"
            "                              (also in the access log)\n"
            "  --proxy-protocol PORTS      http, binary or all: on those ports, connections from the\n"
            "                              trusted proxies begin with a PROXY protocol header (v1 or\n"
            "                              v2: HAProxy's send-proxy, nginx stream's proxy_protocol on)\n"
            "                              giving the client's address\n"
            "  --allow-root                run as root on a non-loopback address (not advised)\n"
            "exit status: 0 stopped (SIGTERM), 1 could not start, 2 usage error\n",
            d->listen, d->characters_dir, d->web_dir, d->max_connections,
            d->max_connections_per_ip, d->max_header_bytes, d->max_body_bytes, d->max_upload_bytes,
            d->max_frame_bytes, d->max_output_bytes, d->request_timeout_ms, d->idle_timeout_ms,
            d->write_timeout_ms, d->drain_timeout_ms, d->max_sessions, d->max_participants,
            d->max_session_bytes, draco->position_bits, draco->speed);
}

/* A whole decimal number in [lo, hi], or exit with a message. */
static long long number(const char *opt, const char *s, long long lo, long long hi)
{
    char *end;
    errno = 0;
    long long v = strtoll(s, &end, 10);
    if (errno || end == s || *end || v < lo || v > hi)
        exit(sf_cli_usage_error("--%s must be a whole number in %lld-%lld, not '%s'", opt, lo, hi, s));
    return v;
}

/* A decimal number in [lo, hi], or exit with a message. */
static double decimal(const char *opt, const char *s, double lo, double hi)
{
    char *end;
    errno = 0;
    double v = strtod(s, &end);
    if (errno || end == s || *end || !(v >= lo && v <= hi))
        exit(sf_cli_usage_error("--%s must be a number in %g-%g, not '%s'", opt, lo, hi, s));
    return v;
}

/* A listen address as server.c's listen_on will take it: HOST:PORT, HOST a
 * name, an IPv4 address or [IPv6], PORT 0-65535; checked here so a bad one
 * is refused before the characters load. *loopback: every address HOST has
 * is a loopback one. 0, or 2 with the message printed. */
static int check_listen(const char *opt, const char *spec, int *loopback)
{
    char host[256];
    const char *colon = strrchr(spec, ':');
    size_t hl = colon ? (size_t)(colon - spec) : 0;
    if (!colon || hl == 0 || hl >= sizeof host)
        return sf_cli_usage_error("%s '%s': must be HOST:PORT", opt, spec);
    memcpy(host, spec, hl);
    host[hl] = 0;
    char *end;
    long port = strtol(colon + 1, &end, 10);
    if (end == colon + 1 || *end || port < 0 || port > 65535)
        return sf_cli_usage_error("%s '%s': the port must be 0-65535", opt, spec);
    int v6 = host[0] == '[';
    if (v6 && (hl < 3 || host[hl - 1] != ']'))
        return sf_cli_usage_error("%s '%s': [ without ]", opt, spec);
    if (v6)
        host[hl - 1] = 0;
    struct addrinfo hints = {.ai_family = v6 ? AF_INET6 : AF_UNSPEC, .ai_socktype = SOCK_STREAM,
                             .ai_flags = AI_PASSIVE | AI_NUMERICSERV | (v6 ? AI_NUMERICHOST : 0)};
    struct addrinfo *res;
    int gai = getaddrinfo(v6 ? host + 1 : host, colon + 1, &hints, &res);
    if (gai != 0)
        return sf_cli_usage_error("%s '%s': %s", opt, spec,
                           gai == EAI_SYSTEM ? strerror(errno)
                           : v6              ? "not an IPv6 address"
                                             : gai_strerror(gai));
    *loopback = 1;
    for (const struct addrinfo *ai = res; ai; ai = ai->ai_next) {
        static const unsigned char loop6[16] = {[15] = 1};
        if (ai->ai_family == AF_INET) {
            const struct sockaddr_in *a = (const struct sockaddr_in *)ai->ai_addr;
            *loopback &= (ntohl(a->sin_addr.s_addr) >> 24) == 127;
        } else if (ai->ai_family == AF_INET6) {
            const struct sockaddr_in6 *a = (const struct sockaddr_in6 *)ai->ai_addr;
            *loopback &= memcmp(a->sin6_addr.s6_addr, loop6, 16) == 0;
        } else {
            *loopback = 0;
        }
    }
    freeaddrinfo(res);
    return 0;
}

int main(int argc, char **argv)
{
    sf_cli_name("sketchfaced");
    sf_server_config cfg;
    sf_server_config_default(&cfg);
    sf_draco_opts draco = SF_DRACO_DEFAULTS;
    double stroke_reach = SF_STROKE_REACH_CM;
    enum { LISTEN = 256, LISTEN_BINARY, CHARACTERS, MODELS, WEB, ACCESS_LOG, MAX_CONN,
           MAX_CONN_IP, MAX_HEADER, MAX_BODY, MAX_FRAME, MAX_OUTPUT, REQ_TIMEOUT, IDLE_TIMEOUT,
           WRITE_TIMEOUT, DRAIN_TIMEOUT, DATA, MAX_SESSIONS, MAX_PARTICIPANTS, MAX_SESSION_BYTES, DRACO_BITS,
           DRACO_SPEED, DRACO_STREAM_ENTROPY, DRACO_ENCODER_ONLY, THREADS, LOOPS, LOOPS_HANDOFF,
           INSTANCE_NAME, CORS_ORIGIN, ALLOW_ROOT, STROKE_REACH, TRUSTED_PROXY, SERVER_NAME,
           MAX_UPLOAD, ADMIN_TOKEN, PROXY_PROTOCOL };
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
        {"max-upload-bytes", required_argument, NULL, MAX_UPLOAD},
        {"admin-token", required_argument, NULL, ADMIN_TOKEN},
        {"max-frame-bytes", required_argument, NULL, MAX_FRAME},
        {"max-output-bytes", required_argument, NULL, MAX_OUTPUT},
        {"request-timeout-ms", required_argument, NULL, REQ_TIMEOUT},
        {"idle-timeout-ms", required_argument, NULL, IDLE_TIMEOUT},
        {"write-timeout-ms", required_argument, NULL, WRITE_TIMEOUT},
        {"drain-timeout-ms", required_argument, NULL, DRAIN_TIMEOUT},
        {"data", required_argument, NULL, DATA},
        {"max-sessions", required_argument, NULL, MAX_SESSIONS},
        {"max-participants", required_argument, NULL, MAX_PARTICIPANTS},
        {"max-session-bytes", required_argument, NULL, MAX_SESSION_BYTES},
        {"draco-bits", required_argument, NULL, DRACO_BITS},
        {"draco-speed", required_argument, NULL, DRACO_SPEED},
        {"draco-stream-entropy", no_argument, NULL, DRACO_STREAM_ENTROPY},
        {"draco-encoder-only", no_argument, NULL, DRACO_ENCODER_ONLY},
        {"stroke-reach", required_argument, NULL, STROKE_REACH},
        {"threads", required_argument, NULL, THREADS},
        {"loops", required_argument, NULL, LOOPS},
        {"loops-handoff", no_argument, NULL, LOOPS_HANDOFF},
        {"instance-name", required_argument, NULL, INSTANCE_NAME},
        {"cors-origin", required_argument, NULL, CORS_ORIGIN},
        {"trusted-proxy", required_argument, NULL, TRUSTED_PROXY},
        {"proxy-protocol", required_argument, NULL, PROXY_PROTOCOL},
        {"server-name", required_argument, NULL, SERVER_NAME},
        {"allow-root", no_argument, NULL, ALLOW_ROOT},
        {"help", no_argument, NULL, 'h'},
        {"version", no_argument, NULL, 'V'},
        {NULL, 0, NULL, 0}};
    int ch, allow_root = 0;
    opterr = 0;
    while ((ch = getopt_long(argc, argv, ":h", opts, NULL)) != -1) {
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
        case MAX_UPLOAD: cfg.max_upload_bytes = (size_t)number(name, optarg, 1024, 1LL << 32); break;
        case ADMIN_TOKEN: cfg.admin_token = optarg; break;
        case MAX_FRAME: cfg.max_frame_bytes = (size_t)number(name, optarg, 16, 1 << 30); break;
        case MAX_OUTPUT: cfg.max_output_bytes = (size_t)number(name, optarg, 4096, 1LL << 32); break;
        case REQ_TIMEOUT: cfg.request_timeout_ms = (int)number(name, optarg, 1, INT_MAX); break;
        case IDLE_TIMEOUT: cfg.idle_timeout_ms = (int)number(name, optarg, 1, INT_MAX); break;
        case WRITE_TIMEOUT: cfg.write_timeout_ms = (int)number(name, optarg, 1, INT_MAX); break;
        case DRAIN_TIMEOUT: cfg.drain_timeout_ms = (int)number(name, optarg, 0, INT_MAX); break;
        case DATA: cfg.data_dir = optarg; break;
        case MAX_SESSIONS: cfg.max_sessions = (int)number(name, optarg, 1, 1 << 20); break;
        case MAX_PARTICIPANTS: cfg.max_participants = (int)number(name, optarg, 1, 1 << 16); break;
        case MAX_SESSION_BYTES: cfg.max_session_bytes = number(name, optarg, 4096, 1LL << 40); break;
        case DRACO_BITS: draco.position_bits = (int)number(name, optarg, 8, 20); break;
        case DRACO_SPEED: draco.speed = (int)number(name, optarg, 0, 10); break;
        case DRACO_STREAM_ENTROPY: draco.stream_entropy = 1; break;
        case DRACO_ENCODER_ONLY: draco.draco_writer = 1; break;
        case STROKE_REACH: stroke_reach = decimal(name, optarg, 0, 10); break;
        case THREADS: cfg.threads = (int)number(name, optarg, 0, 64); break;
        case LOOPS: cfg.loops = (int)number(name, optarg, 1, 64); break;
        case LOOPS_HANDOFF: cfg.loops_handoff = 1; break;
        case INSTANCE_NAME:
            /* It goes into a response header as is: only a token's bytes. */
            if (!optarg[0] || strlen(optarg) > 64 ||
                strspn(optarg, "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789._-") !=
                    strlen(optarg)) {
                return sf_cli_usage_error("--instance-name must be 1-64 of A-Z a-z 0-9 . _ -");
            }
            cfg.instance_name = optarg;
            break;
        case CORS_ORIGIN: cfg.cors_origins = optarg; break;
        case SERVER_NAME: cfg.server_names = optarg; break;
        case TRUSTED_PROXY: {
            char why[128];
            if (sf_trusted_proxies_parse(&cfg, optarg, why, sizeof why) != 0)
                return sf_cli_usage_error("--trusted-proxy: %s", why);
            break;
        }
        case PROXY_PROTOCOL:
            cfg.proxy_protocol = !strcmp(optarg, "http")     ? SF_PROXY_ON_HTTP
                                 : !strcmp(optarg, "binary") ? SF_PROXY_ON_BINARY
                                 : !strcmp(optarg, "all")    ? SF_PROXY_ON_HTTP | SF_PROXY_ON_BINARY
                                                             : 0;
            if (!cfg.proxy_protocol)
                return sf_cli_usage_error("--proxy-protocol takes http, binary or all, not '%s'", optarg);
            break;
        case ALLOW_ROOT: allow_root = 1; break;
        case 'h': usage(stdout, &cfg, &draco); return 0;
        case 'V': printf("sketchfaced %s\n", SKETCHFACE_VERSION); return 0;
        default: return sf_cli_bad_option(ch, argv);
        }
    }
    if (optind != argc)
        return sf_cli_usage_error("unexpected argument '%s'", argv[optind]);
    if (!cfg.admin_token && getenv("SKETCHFACE_ADMIN_TOKEN") && *getenv("SKETCHFACE_ADMIN_TOKEN"))
        cfg.admin_token = getenv("SKETCHFACE_ADMIN_TOKEN");
    if (cfg.proxy_protocol && cfg.n_trusted_proxies == 0)
        return sf_cli_usage_error("--proxy-protocol needs --trusted-proxy: the addresses that send it");
    if (cfg.admin_token && strlen(cfg.admin_token) < 16)
        return sf_cli_usage_error("--admin-token must be at least 16 characters");
    if (cfg.loops > 1 && cfg.threads > 0)
        return sf_cli_usage_error("--loops poses on each loop: give --threads 0 or leave it out");
    int http_loopback = 1, binary_loopback = 1;
    if (check_listen("--listen", cfg.listen, &http_loopback) != 0 ||
        (cfg.listen_binary && check_listen("--listen-binary", cfg.listen_binary,
                                           &binary_loopback) != 0))
        return 2;
    if (geteuid() == 0) {
        /* A bug exploited in a server running as root owns the machine. */
        int exposed = !http_loopback || !binary_loopback;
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
    if (sf_app_start(&app, &cfg, &draco, stroke_reach, &err) != SF_OK) {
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
