/* accept4 is a Linux extension. */
#define _GNU_SOURCE

#include "server.h"

#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <pthread.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/syscall.h>
#include <time.h>
#include <unistd.h>

#include "access_log.h"
#include "compute_pool.h"

#define SWEEP_MS 100
#define LINGER_MS 2000
/* Closes and timeout replies per sweep: thousands of connections timing out
 * together (an idle flood) would otherwise stall the loop for 100+ ms in
 * one sweep; the rest wait for the next sweep, SWEEP_MS later. */
#define SWEEP_CLOSE_BUDGET 128

/* "host:port" or "[v6]:port" → a bound, listening, non-blocking socket;
 * the host is an address or a name (getaddrinfo; a name binds the first of
 * its addresses), port ≥ 0 replaces the spec's (--loops: the port loop 0
 * was given), and reuseport lets the other loops' sockets share it, the
 * kernel spreading new connections over them. */
static int listen_on(const char *spec, int port_override, int reuseport, sf_error *err)
{
    char host[256];
    const char *colon = strrchr(spec, ':');
    size_t hl = colon ? (size_t)(colon - spec) : 0;
    if (!colon || hl == 0 || hl >= sizeof host) {
        sf_fail(err, SF_ERR_INVALID, "listen address \"%s\" must be HOST:PORT", spec);
        return -1;
    }
    memcpy(host, spec, hl);
    host[hl] = 0;
    char *end;
    long port = strtol(colon + 1, &end, 10);
    if (end == colon + 1 || *end || port < 0 || port > 65535) {
        sf_fail(err, SF_ERR_INVALID, "listen address \"%s\": bad port", spec);
        return -1;
    }
    if (port_override >= 0)
        port = port_override;
    /* "[...]" holds a numeric IPv6 address. */
    int v6 = host[0] == '[';
    if (v6 && (hl < 3 || host[hl - 1] != ']')) {
        sf_fail(err, SF_ERR_INVALID, "listen address \"%s\": [ without ]", spec);
        return -1;
    }
    if (v6)
        host[hl - 1] = 0;
    char service[16];
    snprintf(service, sizeof service, "%d", (int)port);
    struct addrinfo hints = {.ai_family = v6 ? AF_INET6 : AF_UNSPEC, .ai_socktype = SOCK_STREAM,
                             .ai_flags = AI_PASSIVE | AI_NUMERICSERV | (v6 ? AI_NUMERICHOST : 0)};
    struct addrinfo *res;
    int gai = getaddrinfo(v6 ? host + 1 : host, service, &hints, &res);
    if (gai != 0) {
        sf_fail(err, SF_ERR_INVALID, "listen address \"%s\": %s", spec,
                gai == EAI_SYSTEM ? strerror(errno)
                : v6              ? "not an IPv6 address"
                                  : gai_strerror(gai));
        return -1;
    }
    int fd = socket(res->ai_family, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
    int one = 1;
    if (fd < 0 || setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one) != 0 ||
        (reuseport && setsockopt(fd, SOL_SOCKET, SO_REUSEPORT, &one, sizeof one) != 0) ||
        bind(fd, res->ai_addr, res->ai_addrlen) != 0 || listen(fd, 511) != 0) {
        sf_fail(err, SF_ERR_IO, "cannot listen on %s: %s", spec, strerror(errno));
        if (fd >= 0)
            close(fd);
        fd = -1;
    }
    freeaddrinfo(res);
    return fd;
}

/* The port actually bound (for :0 listeners), printed at start-up. */
static int bound_port(int fd)
{
    struct sockaddr_storage ss;
    socklen_t len = sizeof ss;
    if (getsockname(fd, (struct sockaddr *)&ss, &len) != 0)
        return -1;
    return ntohs(ss.ss_family == AF_INET6 ? ((struct sockaddr_in6 *)&ss)->sin6_port
                                          : ((struct sockaddr_in *)&ss)->sin_port);
}

static unsigned slot_of(const struct sockaddr_storage *sa)
{
    if (sa->ss_family == AF_INET6)
        return sf_addr_slot((const unsigned char *)&((const struct sockaddr_in6 *)sa)->sin6_addr, 16);
    return sf_addr_slot((const unsigned char *)&((const struct sockaddr_in *)sa)->sin_addr, 4);
}

static int trusted(const sf_server *s, const struct sockaddr_storage *sa)
{
    if (sa->ss_family == AF_INET6)
        return sf_trusted_proxy(&s->cfg, (const unsigned char *)&((const struct sockaddr_in6 *)sa)->sin6_addr, 16);
    return sf_trusted_proxy(&s->cfg, (const unsigned char *)&((const struct sockaddr_in *)sa)->sin_addr, 4);
}

/* A canned refusal in the listener's protocol: 429 (this address has too
 * many connections) or 503 (the server has). */
static void refusal(const sf_conn_proto *proto, int status, sfp_buf *out)
{
    proto->refuse(status,
                  status == 429 ? "too many connections from this address"
                                : "the server is at its connection limit",
                  out);
}

/* A connection accepted by s's loop or handed over to it: held against s's
 * limits, or sent a refusal in its protocol. */
static void admit(sf_server *s, int cfd, const struct sockaddr_storage *sa,
                  const sf_service *service)
{
    const sf_conn_proto *proto = service->proto;
    int status = 0;
    s->metrics.connections_accepted++;
    if (s->n_counted >= s->cfg.max_connections)
        status = 503;
    else if (s->ip_counts[slot_of(sa)] >= (unsigned)s->cfg.max_connections_per_ip &&
             !trusted(s, sa)) /* a trusted proxy's clients are counted per request */
        status = 429;
    if (status) {
        s->metrics.connections_rejected++;
        sfp_buf b = {0};
        refusal(proto, status, &b);
        sf_conn_new(s, cfd, sa, service, b.data, b.len);
        sfp_buf_free(&b);
    } else {
        sf_conn_new(s, cfd, sa, service, NULL, 0);
    }
}

/* --loops-handoff: an accepted connection on its way to another loop. One
 * write of it is atomic (smaller than PIPE_BUF). */
typedef struct handoff {
    int fd;
    const sf_service *service;
    struct sockaddr_storage sa;
} handoff;

/* 0: p's loop has it; -1 (its pipe is full): keep it here. */
static int hand_over(sf_server *p, int cfd, const struct sockaddr_storage *sa,
                     const sf_service *service)
{
    handoff h = {.fd = cfd, .service = service, .sa = *sa};
    return write(p->handoff_pipe[1], &h, sizeof h) == (ssize_t)sizeof h ? 0 : -1;
}

static void on_handoff(sf_loop *loop, int fd, void *ctx, unsigned events)
{
    (void)loop;
    (void)events;
    sf_server *s = ctx;
    handoff h;
    while (read(fd, &h, sizeof h) == (ssize_t)sizeof h) {
        if (s->draining)
            close(h.fd);
        else
            admit(s, h.fd, &h.sa, h.service);
    }
}

static void on_accept(sf_loop *loop, int fd, void *ctx, unsigned events)
{
    (void)events;
    (void)loop;
    sf_listener *l = ctx;
    sf_server *s = l->srv;
    const sf_service *service = &l->service;
    for (int i = 0; i < 64; i++) {
        struct sockaddr_storage sa;
        socklen_t len = sizeof sa;
        int cfd = accept4(fd, (struct sockaddr *)&sa, &len, SOCK_NONBLOCK | SOCK_CLOEXEC);
        if (cfd < 0 && (errno == EMFILE || errno == ENFILE) && s->spare_fd >= 0) {
            /* Out of descriptors: use the spare one to tell a client so. */
            close(s->spare_fd);
            cfd = accept4(fd, (struct sockaddr *)&sa, &len, SOCK_NONBLOCK | SOCK_CLOEXEC);
            if (cfd >= 0) {
                sfp_buf b = {0};
                refusal(service->proto, 503, &b);
                if (b.data)
                    (void)!send(cfd, b.data, b.len, MSG_NOSIGNAL | MSG_DONTWAIT);
                sfp_buf_free(&b);
                close(cfd);
                s->metrics.connections_rejected++;
            }
            s->spare_fd = open("/dev/null", O_RDONLY | O_CLOEXEC);
            continue;
        }
        if (cfd < 0)
            break;
        if (s->cfg.loops_handoff && s->n_peers > 0) {
            unsigned k = s->next_loop++ % (unsigned)(s->n_peers + 1);
            if (k > 0 && hand_over(&s->peers[k - 1], cfd, &sa, service) == 0)
                continue;
        }
        admit(s, cfd, &sa, service);
    }
}

static void close_listener(sf_server *s, sf_listener *l)
{
    if (l->fd < 0)
        return;
    sf_loop_unwatch(s->loop, l->fd);
    close(l->fd);
    l->fd = -1;
}

static void close_listeners(sf_server *s)
{
    close_listener(s, &s->http);
    close_listener(s, &s->binary);
}

/* Timeouts, lingering closes and draining, every SWEEP_MS. */
static void sweep(sf_loop *loop, void *ctx)
{
    sf_server *s = ctx;
    uint64_t now = sf_loop_now_ms(loop);
    int budget = SWEEP_CLOSE_BUDGET;
    /* Progressing one connection can free others (a session's flush
     * writes to its participants), so the next one is kept where
     * sf_conn_free can move it on. */
    for (sf_conn *c = s->conns; c; c = s->sweep_next) {
        s->sweep_next = c->next;
        uint64_t quiet = now - c->last_activity_ms;
        if (c->counted && !c->lingering && c->proto->tick) {
            c->proto->tick(c, now);
            if (!sf_conn_progress(c))
                continue;
        }
        if (budget <= 0) {
            continue; /* the rest get their turn at the next sweep */
        } else if (c->lingering) {
            if (quiet > LINGER_MS) {
                sf_conn_free(c);
                budget--;
            }
        } else if (sf_conn_pending(c) > 0) {
            if (quiet > (uint64_t)s->cfg.write_timeout_ms) {
                sf_conn_free(c); /* the client stopped reading its replies */
                budget--;
            }
        } else if (!c->counted) {
            continue;
        } else if (c->request_started_ms &&
                   now - c->request_started_ms > (uint64_t)s->cfg.request_timeout_ms) {
            c->proto->timeout(c);
            sf_conn_progress(c);
            budget--;
        } else if (c->proto->idle(c) &&
                   (s->draining || quiet > (uint64_t)s->cfg.idle_timeout_ms)) {
            sf_conn_free(c);
            budget--;
        }
    }
    if (s->draining && (!s->conns || now > s->drain_deadline_ms)) {
        while (s->conns)
            sf_conn_free(s->conns);
        sf_loop_stop(loop);
    }
}

/* SIGTERM and SIGINT reach the loop through a pipe (the self-pipe trick):
 * OpenBLAS starts threads before main, so a signal may land on any thread,
 * and a handler that only writes a byte is safe on all of them. */
static int signal_pipe[2] = {-1, -1};

static void on_signal_handler(int signo)
{
    int saved = errno;
    unsigned char b = (unsigned char)signo;
    (void)!write(signal_pipe[1], &b, 1);
    errno = saved;
}

static void on_signal(sf_loop *loop, int fd, void *ctx, unsigned events)
{
    (void)events;
    sf_server *s = ctx;
    unsigned char signo;
    while (read(fd, &signo, 1) == 1) {
        for (int i = 0; i < s->n_peers; i++)
            (void)!write(s->peers[i].wake_pipe[1], &signo, 1);
        if (s->draining)
            continue;
        if (!s->main)
            fprintf(stderr, "sketchfaced: %s: draining %s\n", strsignal(signo),
                    s->conns ? "open connections" : "(none open)");
        s->draining = 1;
        s->drain_deadline_ms = sf_loop_now_ms(loop) + (uint64_t)s->cfg.drain_timeout_ms;
        close_listeners(s);
        sweep(loop, s);
    }
}

static int install_signals(void)
{
    if (signal_pipe[0] < 0 && pipe2(signal_pipe, O_NONBLOCK | O_CLOEXEC) != 0)
        return -1;
    struct sigaction sa = {.sa_handler = on_signal_handler};
    sigemptyset(&sa.sa_mask);
    sa.sa_flags = SA_RESTART;
    return sigaction(SIGTERM, &sa, NULL) | sigaction(SIGINT, &sa, NULL);
}

/* Every fd the hard limit allows: each connection holds one. */
static int raise_fd_limit(void)
{
    struct rlimit rl;
    if (getrlimit(RLIMIT_NOFILE, &rl) == 0 && rl.rlim_cur < rl.rlim_max) {
        rl.rlim_cur = rl.rlim_max;
        setrlimit(RLIMIT_NOFILE, &rl);
    }
    return getrlimit(RLIMIT_NOFILE, &rl) == 0 && rl.rlim_cur < (1u << 20) ? (int)rl.rlim_cur
                                                                          : 1 << 20;
}

/* The HTTP (and binary) listeners, watched by s's loop; port_of, when
 * given, is the server whose ports these share (--loops). */
static sf_code start_listeners(sf_server *s, const sf_server *port_of, sf_error *err)
{
    const sf_server_config *cfg = &s->cfg;
    int reuse = cfg->loops > 1 && !cfg->loops_handoff;
    if ((s->http.fd = listen_on(cfg->listen, port_of ? bound_port(port_of->http.fd) : -1, reuse,
                                err)) < 0 ||
        (cfg->listen_binary &&
         (s->binary.fd = listen_on(cfg->listen_binary,
                                   port_of ? bound_port(port_of->binary.fd) : -1, reuse, err)) < 0))
        return err ? err->code : SF_ERR_IO;
    sf_loop_watch(s->loop, s->http.fd, SF_READABLE, on_accept, &s->http);
    if (s->binary.fd >= 0)
        sf_loop_watch(s->loop, s->binary.fd, SF_READABLE, on_accept, &s->binary);
    return SF_OK;
}

/* Loop index of --loops: a server of its own that shares m's parts, access
 * log and ports, poses on its own loop (no pool threads) and has no
 * sessions. It runs once sf_server_run starts its thread. */
static sf_code start_peer(sf_server *p, sf_server *m, int index, int max_fds, sf_error *err)
{
    memset(p, 0, sizeof *p);
    p->cfg = m->cfg;
    p->main = m;
    p->loop_index = index;
    p->registry = m->registry;
    p->thread_start = m->thread_start;
    p->web_fd = m->web_fd;
    p->access_log = m->access_log;
    p->http = (sf_listener){.srv = p, .service = m->http.service, .fd = -1};
    p->binary = (sf_listener){.srv = p, .service = m->binary.service, .fd = -1};
    p->spare_fd = p->wake_pipe[0] = p->wake_pipe[1] = -1;
    p->handoff_pipe[0] = p->handoff_pipe[1] = -1;
    sf_code rc;
    if (!(p->loop = sf_loop_new(max_fds)))
        return sf_fail(err, SF_ERR_NOMEM, "cannot create event loop %d", index);
    if (!(p->pool = sf_pool_new(p->loop, 0, NULL, err)))
        return err && err->code ? err->code : SF_ERR_NOMEM;
    if (m->cfg.loops_handoff) {
        if (pipe2(p->handoff_pipe, O_NONBLOCK | O_CLOEXEC) != 0)
            return sf_fail(err, SF_ERR_IO, "event loop %d: cannot create its pipe: %s", index,
                           strerror(errno));
        sf_loop_watch(p->loop, p->handoff_pipe[0], SF_READABLE, on_handoff, p);
    } else if ((rc = start_listeners(p, m, err)) != SF_OK) {
        return rc;
    }
    if (pipe2(p->wake_pipe, O_NONBLOCK | O_CLOEXEC) != 0)
        return sf_fail(err, SF_ERR_IO, "event loop %d: cannot create its pipe: %s", index,
                       strerror(errno));
    sf_loop_watch(p->loop, p->wake_pipe[0], SF_READABLE, on_signal, p);
    sf_loop_every(p->loop, SWEEP_MS, sweep, p);
    p->spare_fd = open("/dev/null", O_RDONLY | O_CLOEXEC);
    return SF_OK;
}

/* The background thread (training an upload, a second or so of CPU) gives
 * way to the loop and the posing threads when they want the cores. */
static void background_thread_start(int slot)
{
    (void)slot;
    if (setpriority(PRIO_PROCESS, (id_t)syscall(SYS_gettid), 10) != 0)
        fprintf(stderr, "sketchfaced: cannot lower the background thread's priority: %s\n",
                strerror(errno));
}

sf_code sf_server_start(sf_server *s, const sf_server_config *cfg, const sf_server_parts *parts,
                        sf_error *err)
{
    memset(s, 0, sizeof *s);
    s->cfg = *cfg;
    s->registry = parts->registry;
    s->thread_start = parts->thread_start;
    s->web_fd = parts->web_fd;
    s->http = (sf_listener){.srv = s, .service = parts->http, .fd = -1};
    s->binary = (sf_listener){.srv = s, .service = parts->binary, .fd = -1};
    s->spare_fd = s->wake_pipe[0] = s->wake_pipe[1] = -1;
    s->handoff_pipe[0] = s->handoff_pipe[1] = -1;
    signal(SIGPIPE, SIG_IGN);
    signal(SIGXFSZ, SIG_IGN); /* a file-size limit fails the write (EFBIG), not the process */
    int max_fds = raise_fd_limit();
    int loops = cfg->loops > 1 ? cfg->loops : 1;
    s->cfg.loops = loops;
    sf_code rc;
    if (!(s->loop = sf_loop_new(max_fds))) {
        rc = sf_fail(err, SF_ERR_NOMEM, "cannot create the event loop");
        goto fail;
    }
    int threads = loops > 1 ? 0 : cfg->threads;
    if (!(s->pool = sf_pool_new(s->loop, threads, s->thread_start, err))) {
        rc = err && err->code ? err->code : SF_ERR_NOMEM;
        goto fail;
    }
    if (loops == 1 && !(s->background = sf_pool_new(s->loop, 1, background_thread_start, err))) {
        rc = err && err->code ? err->code : SF_ERR_NOMEM;
        goto fail;
    }
    if (loops > 1)
        fprintf(stderr, "sketchfaced: %d event loops %s, each posing on its own thread; "
                        "sessions off\n", loops,
                cfg->loops_handoff ? "(loop 0 accepts and deals the connections round-robin)"
                                   : "sharing the ports (SO_REUSEPORT)");
    else
        fprintf(stderr, "sketchfaced: %d compute thread%s\n", threads, threads == 1 ? "" : "s");
    if (!(s->access_log = sf_access_log_open(cfg->access_log, err)) && err && err->code) {
        rc = err->code;
        goto fail;
    }
    if ((rc = start_listeners(s, NULL, err)) != SF_OK)
        goto fail;
    fprintf(stderr, "sketchfaced: HTTP on port %d\n", bound_port(s->http.fd));
    if (s->binary.fd >= 0)
        fprintf(stderr, "sketchfaced: binary protocol on port %d\n", bound_port(s->binary.fd));
    if (loops > 1) {
        if (!(s->peers = calloc((size_t)loops - 1, sizeof *s->peers))) {
            rc = sf_fail(err, SF_ERR_NOMEM, "out of memory");
            goto fail;
        }
        for (int i = 1; i < loops; i++) {
            s->n_peers = i; /* sf_server_free frees the one that failed too */
            if ((rc = start_peer(&s->peers[i - 1], s, i, max_fds, err)) != SF_OK)
                goto fail;
        }
    }
    if (install_signals() != 0) {
        rc = sf_fail(err, SF_ERR_IO, "cannot install the signal handlers: %s", strerror(errno));
        goto fail;
    }
    sf_loop_watch(s->loop, signal_pipe[0], SF_READABLE, on_signal, s);
    sf_loop_every(s->loop, SWEEP_MS, sweep, s);
    s->spare_fd = open("/dev/null", O_RDONLY | O_CLOEXEC);
    return SF_OK;
fail:
    sf_server_free(s);
    return rc;
}

static void *run_peer(void *arg)
{
    sf_server *p = arg;
    if (p->thread_start)
        p->thread_start(p->loop_index); /* e.g. its own encoders */
    sf_loop_run(p->loop);
    return NULL;
}

void sf_server_run(sf_server *s)
{
    int started = 0;
    for (; started < s->n_peers; started++)
        if (pthread_create(&s->peers[started].thread, NULL, run_peer, &s->peers[started]) != 0) {
            fprintf(stderr, "sketchfaced: cannot start event loop %d: serving on %d\n",
                    started + 1, started + 1);
            break;
        }
    sf_loop_run(s->loop);
    /* Loop 0 stopped (drained, normally): the others drain and stop too. */
    unsigned char stop = SIGTERM;
    for (int i = 0; i < started; i++) {
        (void)!write(s->peers[i].wake_pipe[1], &stop, 1);
        pthread_join(s->peers[i].thread, NULL);
    }
}

void sf_server_free(sf_server *s)
{
    for (int i = 0; i < s->n_peers; i++)
        sf_server_free(&s->peers[i]);
    free(s->peers);
    while (s->conns)
        sf_conn_free(s->conns);
    if (s->loop)
        close_listeners(s);
    if (s->spare_fd >= 0)
        close(s->spare_fd);
    /* Only peers have the pipes (a zeroed sf_server, as the fuzz targets
     * make, has none). */
    handoff h; /* connections handed over too late to be served */
    while (s->main && s->handoff_pipe[0] >= 0 &&
           read(s->handoff_pipe[0], &h, sizeof h) == (ssize_t)sizeof h)
        close(h.fd);
    for (int i = 0; s->main && i < 2; i++) {
        if (s->wake_pipe[i] >= 0)
            close(s->wake_pipe[i]);
        if (s->handoff_pipe[i] >= 0)
            close(s->handoff_pipe[i]);
    }
    if (!s->main)
        sf_access_log_close(s->access_log);
    sf_pool_free(s->background); /* an upload in training finishes and is published */
    sf_pool_free(s->pool); /* its jobs' connections are gone: their replies are dropped */
    sf_loop_free(s->loop);
    memset(s, 0, sizeof *s);
}
