/* sketchface-load: a load generator for the sketchface server's pose
 * endpoint. One thread, non-blocking sockets and epoll; N connections, each
 * with at most one request in flight. Closed loop by default (a connection
 * sends its next request when the previous reply arrives), or with --rate an
 * open-loop schedule whose latencies are measured from the scheduled send
 * time (no coordinated omission). Latency percentiles come from an HDR-style
 * log-linear histogram (0.1% relative precision). */
#include <errno.h>
#include <getopt.h>
#include <http_parser.h>
#include <math.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/epoll.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/timerfd.h>
#include <time.h>
#include <unistd.h>

#include "sfc_internal.h"
#include "cli.h"

#ifndef SKETCHFACE_VERSION
#define SKETCHFACE_VERSION "unknown"
#endif

#define MAX_CONNECTIONS 10000
#define MAX_DURATION_S 3600
#define HOUSEKEEPING_NS 10000000LL /* timeouts and reconnects, every 10 ms */
#define RECONNECT_NS 100000000LL   /* after a failed connect */

static int64_t now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

/* ---- latency histogram: microseconds, exact below 1024, then 512
 * sub-buckets per power of two ---- */

#define H_SUB 1024
#define H_HALF 512
#define H_SHIFTS 33
#define H_BUCKETS (H_SUB + H_SHIFTS * H_HALF)

typedef struct histogram {
    uint64_t counts[H_BUCKETS];
    uint64_t total;
    uint64_t max_us;
} histogram;

static int h_index(uint64_t v)
{
    if (v >= (1ULL << 42))
        v = (1ULL << 42) - 1;
    if (v < H_SUB)
        return (int)v;
    int shift = (63 - __builtin_clzll(v)) - 9;
    return H_SUB + (shift - 1) * H_HALF + (int)((v >> shift) - H_HALF);
}

/* Highest value that lands in bucket i. */
static uint64_t h_value(int i)
{
    if (i < H_SUB)
        return (uint64_t)i;
    int shift = (i - H_SUB) / H_HALF + 1;
    uint64_t sub = (uint64_t)((i - H_SUB) % H_HALF) + H_HALF;
    return ((sub + 1) << shift) - 1;
}

static void h_record(histogram *h, int64_t ns)
{
    uint64_t us = ns > 0 ? (uint64_t)ns / 1000 : 0;
    h->counts[h_index(us)]++;
    h->total++;
    if (us > h->max_us)
        h->max_us = us;
}

static double h_percentile_ms(const histogram *h, double q)
{
    if (!h->total)
        return 0;
    uint64_t rank = (uint64_t)ceil(q * (double)h->total);
    if (rank < 1)
        rank = 1;
    uint64_t seen = 0;
    for (int i = 0; i < H_BUCKETS; i++) {
        seen += h->counts[i];
        if (seen >= rank) {
            uint64_t v = h_value(i);
            return (double)(v < h->max_us ? v : h->max_us) / 1000.0;
        }
    }
    return (double)h->max_us / 1000.0;
}

/* ---- error counts by kind ---- */

#define MAX_KINDS 32
typedef struct error_counts {
    int n;
    char kind[MAX_KINDS][16];
    uint64_t count[MAX_KINDS];
    uint64_t total;
} error_counts;

static void count_error(error_counts *e, const char *kind)
{
    e->total++;
    if (e->n == MAX_KINDS) /* the last kind is "other" */
        kind = "other";
    for (int i = 0; i < e->n; i++)
        if (strcmp(e->kind[i], kind) == 0) {
            e->count[i]++;
            return;
        }
    int i = e->n++;
    snprintf(e->kind[i], sizeof e->kind[i], "%s", e->n == MAX_KINDS ? "other" : kind);
    e->count[i] = 1;
}

static void count_status(error_counts *e, int status)
{
    char k[16];
    snprintf(k, sizeof k, "%d", status);
    count_error(e, k);
}

/* ---- connections ---- */

typedef enum { C_DOWN, C_CONNECTING, C_IDLE, C_BUSY } conn_state;

typedef struct conn {
    int index, fd;
    conn_state state;
    size_t wpos;             /* request bytes sent */
    unsigned char *rbuf;     /* binary: reply bytes so far */
    size_t rlen, rcap;
    http_parser hp;
    int hp_done, hp_status, hp_keep_alive;
    int64_t start_ns;        /* latency origin: the scheduled or actual send time */
    int64_t deadline_ns;
    int64_t retry_ns;
    const unsigned char *wreq; /* the request being sent */
    size_t wlen;
    unsigned char *wbuf;     /* binary: this connection's copy (its own request id) */        /* C_DOWN: reconnect at */
    uint32_t req_id;
    uint32_t gen;            /* bumped at each (re)connect: tells stale events apart */
    uint64_t k_next;         /* open loop: this connection's next request number */
} conn;

typedef struct load {
    /* configuration */
    sfc_transport transport;
    struct sockaddr_storage addr;
    socklen_t addr_len;
    int n_conns;
    int64_t t0, t_end, duration_ns, timeout_ns;
    double rate;             /* 0: closed loop */
    uint64_t max_requests;   /* 0: no cap */
    unsigned char **reqs;    /* the requests, sent in turn, again and again */
    size_t *req_lens, max_req_len;
    size_t n_reqs;
    /* state */
    int ep, tfd;
    conn *conns;
    uint64_t next_slot;      /* open loop: next global slot the timer handles */
    uint64_t started, ok, completed;
    uint64_t bytes_received, reconnects;
    error_counts conn_errors; /* connect failures, unsolicited bytes: not requests */
    uint32_t next_id;
    int stopping;
    histogram hist;
    error_counts errors;
} load;

static int64_t slot_time(const load *L, uint64_t slot)
{
    return L->t0 + (int64_t)((double)slot * 1e9 / L->rate);
}

static int may_start(const load *L)
{
    return !L->stopping && (!L->max_requests || L->started < L->max_requests);
}

static void conn_drop(load *L, conn *c, int64_t retry_ns)
{
    if (c->fd >= 0) {
        epoll_ctl(L->ep, EPOLL_CTL_DEL, c->fd, NULL);
        close(c->fd);
    }
    c->fd = -1;
    c->state = C_DOWN;
    c->retry_ns = retry_ns;
    c->rlen = 0;
}

static void conn_open(load *L, conn *c)
{
    c->gen++;
    c->fd = socket(L->addr.ss_family, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
    if (c->fd < 0) {
        count_error(&L->conn_errors, "connect");
        c->state = C_DOWN;
        c->retry_ns = now_ns() + RECONNECT_NS;
        return;
    }
    int one = 1;
    setsockopt(c->fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    struct epoll_event ev = {.events = EPOLLIN | EPOLLOUT | EPOLLRDHUP | EPOLLET,
                             .data.u64 = (uint64_t)c->gen << 32 | (uint64_t)(c->index + 1)};
    if (epoll_ctl(L->ep, EPOLL_CTL_ADD, c->fd, &ev) != 0 ||
        (connect(c->fd, (struct sockaddr *)&L->addr, L->addr_len) != 0 &&
         errno != EINPROGRESS)) {
        count_error(&L->conn_errors, "connect");
        conn_drop(L, c, now_ns() + RECONNECT_NS);
        return;
    }
    c->state = C_CONNECTING;
    c->deadline_ns = now_ns() + L->timeout_ns;
    L->reconnects++;
}

static void conn_write(load *L, conn *c)
{
    while (c->wpos < c->wlen) {
        ssize_t w = send(c->fd, c->wreq + c->wpos, c->wlen - c->wpos, MSG_NOSIGNAL);
        if (w < 0) {
            if (errno == EINTR)
                continue;
            if (errno == EAGAIN || errno == EWOULDBLOCK)
                return; /* EPOLLOUT (edge) resumes */
            count_error(&L->errors, "io");
            conn_drop(L, c, now_ns());
            return;
        }
        c->wpos += (size_t)w;
    }
}

static void conn_send(load *L, conn *c, int64_t start_ns)
{
    c->state = C_BUSY;
    c->start_ns = start_ns;
    c->deadline_ns = now_ns() + L->timeout_ns;
    c->wpos = 0;
    c->rlen = 0;
    size_t k = (size_t)(L->started % L->n_reqs);
    c->wreq = L->reqs[k];
    c->wlen = L->req_lens[k];
    L->started++;
    if (L->transport == SFC_BINARY) {
        c->req_id = L->next_id++;
        if (!L->next_id)
            L->next_id = 1;
        memcpy(c->wbuf, c->wreq, c->wlen);
        c->wreq = c->wbuf;
        unsigned char *p = c->wbuf + 8; /* the request id in the header */
        p[0] = (unsigned char)c->req_id;
        p[1] = (unsigned char)(c->req_id >> 8);
        p[2] = (unsigned char)(c->req_id >> 16);
        p[3] = (unsigned char)(c->req_id >> 24);
    } else {
        http_parser_init(&c->hp, HTTP_RESPONSE);
        c->hp.data = c;
        c->hp_done = 0;
    }
    conn_write(L, c);
}

/* An idle connection: start its next request if one is due. */
static void conn_next(load *L, conn *c, int64_t now)
{
    if (c->state != C_IDLE || !may_start(L))
        return;
    if (L->rate <= 0) {
        conn_send(L, c, now);
        return;
    }
    uint64_t slot = (uint64_t)c->index + c->k_next * (uint64_t)L->n_conns;
    int64_t t = slot_time(L, slot);
    if (t <= now && t < L->t_end) {
        c->k_next++;
        conn_send(L, c, t);
    }
}

static void conn_finish(load *L, conn *c, int status_ok, int status, int keep_alive)
{
    int64_t now = now_ns();
    h_record(&L->hist, now - c->start_ns);
    L->completed++;
    if (status_ok)
        L->ok++;
    else
        count_status(&L->errors, status);
    c->state = C_IDLE;
    if (keep_alive) {
        conn_next(L, c, now);
    } else {
        conn_drop(L, c, now);
        if (may_start(L))
            conn_open(L, c);
    }
}

static int on_message_complete(http_parser *p)
{
    conn *c = p->data;
    if (p->status_code >= 100 && p->status_code < 200)
        return 0;
    c->hp_done = 1;
    c->hp_status = p->status_code;
    c->hp_keep_alive = http_should_keep_alive(p);
    http_parser_pause(p, 1);
    return 0;
}

static const http_parser_settings hp_settings = {.on_message_complete = on_message_complete};

/* Feed received bytes; returns 0 when the connection must be dropped (the
 * error is counted). A finished reply may itself drop or reopen c. */
static int conn_consume(load *L, conn *c, const unsigned char *data, size_t n)
{
    if (c->state != C_BUSY) {
        count_error(&L->conn_errors, "unsolicited"); /* bytes nobody asked for */
        return 0;
    }
    if (L->transport == SFC_HTTP) {
        size_t used = http_parser_execute(&c->hp, &hp_settings, (const char *)data, n);
        if (c->hp_done) {
            /* Bytes past the response would put the stream out of step. */
            conn_finish(L, c, c->hp_status == 200, c->hp_status, c->hp_keep_alive && used == n);
            return 1;
        }
        if (HTTP_PARSER_ERRNO(&c->hp) != HPE_OK) {
            count_error(&L->errors, "protocol");
            return 0;
        }
        return 1;
    }
    if (c->rlen + n > c->rcap) {
        size_t cap = c->rcap ? c->rcap : 65536;
        while (cap < c->rlen + n)
            cap *= 2;
        unsigned char *nb = realloc(c->rbuf, cap);
        if (!nb) {
            count_error(&L->errors, "nomem");
            return 0;
        }
        c->rbuf = nb;
        c->rcap = cap;
    }
    memcpy(c->rbuf + c->rlen, data, n);
    c->rlen += n;
    sfp_header h;
    sfp_status st = sfp_header_decode(c->rbuf, c->rlen, SFC_MAX_REPLY, &h);
    if (st == SFP_NEED_MORE)
        return 1;
    if (st != SFP_OK || (h.request_id != c->req_id && !(h.type == SFP_ERROR && !h.request_id))) {
        count_error(&L->errors, "protocol");
        return 0;
    }
    if (c->rlen < SFP_HEADER_SIZE + (size_t)h.length)
        return 1;
    if (c->rlen > SFP_HEADER_SIZE + (size_t)h.length) {
        count_error(&L->errors, "protocol");
        return 0;
    }
    if (h.type == SFP_POSE_REPLY) {
        conn_finish(L, c, 1, 200, 1);
    } else if (h.type == SFP_ERROR) {
        sfp_error_msg m;
        if (sfp_decode_error(c->rbuf + SFP_HEADER_SIZE, h.length, &m) != SFP_OK) {
            count_error(&L->errors, "protocol");
            return 0;
        }
        conn_finish(L, c, 0, m.status, h.request_id != 0);
    } else {
        count_error(&L->errors, "protocol");
        return 0;
    }
    return 1;
}

static void conn_read(load *L, conn *c)
{
    unsigned char buf[65536];
    for (;;) {
        ssize_t r = recv(c->fd, buf, sizeof buf, 0);
        if (r < 0) {
            if (errno == EINTR)
                continue;
            if (errno == EAGAIN || errno == EWOULDBLOCK)
                return;
            if (c->state == C_BUSY)
                count_error(&L->errors, "io");
            conn_drop(L, c, now_ns());
            return;
        }
        if (r == 0) {
            if (c->state == C_BUSY && L->transport == SFC_HTTP && !c->hp_done) {
                http_parser_execute(&c->hp, &hp_settings, NULL, 0);
                if (c->hp_done) { /* a body delimited by the close */
                    conn_finish(L, c, c->hp_status == 200, c->hp_status, 0);
                    return;
                }
            }
            if (c->state == C_BUSY)
                count_error(&L->errors, "closed");
            conn_drop(L, c, now_ns());
            return;
        }
        L->bytes_received += (uint64_t)r;
        uint32_t gen = c->gen;
        if (!conn_consume(L, c, buf, (size_t)r)) {
            conn_drop(L, c, now_ns());
            return;
        }
        if (c->gen != gen || c->state == C_DOWN)
            return; /* reconnected (or dropped): the old socket is gone */
    }
}

static void conn_event(load *L, conn *c, uint32_t events)
{
    if (c->state == C_CONNECTING && (events & (EPOLLOUT | EPOLLERR | EPOLLHUP))) {
        int soerr = 0;
        socklen_t len = sizeof soerr;
        getsockopt(c->fd, SOL_SOCKET, SO_ERROR, &soerr, &len);
        if (soerr) {
            count_error(&L->conn_errors, "connect");
            conn_drop(L, c, now_ns() + RECONNECT_NS);
            return;
        }
        c->state = C_IDLE;
        conn_next(L, c, now_ns());
        if (c->state == C_DOWN)
            return;
    }
    if (c->state == C_BUSY && (events & EPOLLOUT) && c->wpos < c->wlen) {
        conn_write(L, c);
        if (c->state == C_DOWN)
            return;
    }
    if (events & (EPOLLIN | EPOLLRDHUP | EPOLLERR | EPOLLHUP))
        conn_read(L, c);
}

/* Request timeouts, reconnects and the end of the run. */
static void housekeeping(load *L, int64_t now)
{
    if (!L->stopping && (now >= L->t_end || (L->max_requests && L->started >= L->max_requests)))
        L->stopping = 1;
    for (int i = 0; i < L->n_conns; i++) {
        conn *c = &L->conns[i];
        if ((c->state == C_BUSY || c->state == C_CONNECTING) && now >= c->deadline_ns) {
            count_error(c->state == C_BUSY ? &L->errors : &L->conn_errors,
                        c->state == C_BUSY ? "timeout" : "connect");
            conn_drop(L, c, now);
        }
        if (c->state == C_DOWN && !L->stopping && now >= c->retry_ns)
            conn_open(L, c);
        else if (c->state == C_IDLE)
            conn_next(L, c, now);
    }
}

static void arm_timer(load *L, int64_t at)
{
    struct itimerspec its = {.it_value = {.tv_sec = at / 1000000000LL,
                                          .tv_nsec = at % 1000000000LL}};
    if (its.it_value.tv_sec == 0 && its.it_value.tv_nsec == 0)
        its.it_value.tv_nsec = 1;
    timerfd_settime(L->tfd, TFD_TIMER_ABSTIME, &its, NULL);
}

static void on_timer(load *L, int64_t *next_housekeeping)
{
    uint64_t expirations;
    if (read(L->tfd, &expirations, sizeof expirations) < 0 && errno != EAGAIN)
        perror("timerfd");
    int64_t now = now_ns();
    if (now >= *next_housekeeping) {
        housekeeping(L, now);
        *next_housekeeping = now + HOUSEKEEPING_NS;
    }
    if (L->rate > 0) {
        /* Every slot now due: its connection sends if idle and caught up. */
        while (slot_time(L, L->next_slot) <= now && slot_time(L, L->next_slot) < L->t_end) {
            conn *c = &L->conns[L->next_slot % (uint64_t)L->n_conns];
            if (c->state == C_IDLE)
                conn_next(L, c, now);
            L->next_slot++;
        }
    }
    int64_t at = *next_housekeeping;
    if (L->rate > 0 && !L->stopping) {
        int64_t t = slot_time(L, L->next_slot);
        if (t < at && t < L->t_end)
            at = t;
    }
    arm_timer(L, at);
}

static int busy(const load *L)
{
    for (int i = 0; i < L->n_conns; i++)
        if (L->conns[i].state == C_BUSY)
            return 1;
    return 0;
}

static void run(load *L)
{
    L->t0 = now_ns();
    L->t_end = L->t0 + L->duration_ns;
    for (int i = 0; i < L->n_conns; i++) {
        L->conns[i].index = i;
        L->conns[i].fd = -1;
        conn_open(L, &L->conns[i]);
    }
    L->reconnects = 0;
    int64_t next_hk = L->t0 + HOUSEKEEPING_NS;
    arm_timer(L, L->rate > 0 ? L->t0 : next_hk);
    struct epoll_event evs[256];
    while (!L->stopping || busy(L)) {
        int n = epoll_wait(L->ep, evs, 256, -1);
        if (n < 0) {
            if (errno == EINTR)
                continue;
            perror("epoll_wait");
            break;
        }
        for (int i = 0; i < n; i++) {
            uint64_t d = evs[i].data.u64;
            if (d == 0) {
                on_timer(L, &next_hk);
                continue;
            }
            conn *c = &L->conns[(uint32_t)d - 1];
            if (c->fd >= 0 && c->gen == (uint32_t)(d >> 32))
                conn_event(L, c, evs[i].events);
        }
    }
}

/* ---- the request ---- */

/* A smile drawn in the front view (cm), like tests/data/smile_lips.json: the
 * upper lip corner to corner, then the lower lip back. */
static const float upper_ctrl[][2] = {{-3.2763f, -2.4415f}, {-2.3056f, -2.1648f},
                                      {-1.0238f, -2.0455f}, {0.0f, -2.131f},
                                      {1.0238f, -2.0455f},  {2.3056f, -2.1648f},
                                      {3.2763f, -2.4415f}};
static const float lower_ctrl[][2] = {{3.2763f, -2.4415f}, {2.2669f, -3.3768f},
                                      {0.0f, -3.9876f},    {-2.2669f, -3.3768f},
                                      {-3.2763f, -2.4415f}};
#define STEPS 8

static uint32_t polyline(const float (*ctrl)[2], int n, float *out)
{
    uint32_t k = 0;
    for (int s = 0; s + 1 < n; s++)
        for (int i = 0; i < STEPS; i++, k++) {
            float t = (float)i / STEPS;
            out[2 * k] = ctrl[s][0] + t * (ctrl[s + 1][0] - ctrl[s][0]);
            out[2 * k + 1] = ctrl[s][1] + t * (ctrl[s + 1][1] - ctrl[s][1]);
        }
    out[2 * k] = ctrl[n - 1][0];
    out[2 * k + 1] = ctrl[n - 1][1];
    return k + 1;
}

static void usage(FILE *f)
{
    fprintf(f,
        "usage: sketchface-load [--connections N] [--duration S] [--rate R] [--requests N]\n"
        "                       [--http|--binary] [--addr A] [--port P] [--character ID]\n"
        "                       [--strokes FILE] [--format draco|stream|weights|raw|none] [--timeout MS] [--json]\n"
        "       sketchface-load --version | --help\n"
        "Sends pose requests to a sketchface server and reports throughput and latency.\n"
        "  --connections N  connections, each with one request in flight (default 8, max %d)\n"
        "  --duration S     seconds of load (default 10, max %d)\n"
        "  --rate R         open loop: R requests/s in total, spread evenly over the\n"
        "                   connections on a fixed schedule; latency is measured from each\n"
        "                   request's scheduled send time, so a slow server's queueing\n"
        "                   counts (no coordinated omission). Requests still waiting for\n"
        "                   their connection at the end are reported as backlog.\n"
        "                   Without --rate: closed loop, each connection sends its next\n"
        "                   request as soon as the reply arrives; latency from the send.\n"
        "  --requests N     stop after N requests (default: no cap)\n"
        "  --http           HTTP/1.1 keep-alive, POST /v1/characters/ID/pose with a binary\n"
        "                   frame body (default)\n"
        "  --binary         the binary protocol port\n"
        "  --addr A         host name or IPv4/IPv6 address (default 127.0.0.1; a name is\n"
        "                   looked up once, its addresses tried in turn). Only a\n"
        "                   loopback address is used unless --addr names another\n"
        "  --port P         default 8080 (--http) or 8081 (--binary)\n"
        "  --character ID   default: the first character the server lists\n"
        "  --strokes FILE   a pose request as for `sketchface pose` (strokes and/or\n"
        "                   feature_points); default: a built-in smile, front view\n"
        "  --requests-file F  JSON lines, one such request per line, sent in turn\n"
        "                   (bench/run.sh writes 108 stroke sets this way)\n"
        "  --format F       mesh in the replies (default draco)\n"
        "  --timeout MS     per request and connect (default 10000)\n"
        "  --json           print the results as one JSON line\n"
        "Prints requests, errors by status (or io/closed/timeout/connect/protocol),\n"
        "req/s, latency p50/p90/p99/max in ms (all completed requests, any status) and\n"
        "bytes received (--json: one JSON line) on stdout; progress notes on stderr.\n"
        "Exit status: 0 done, 1 failed (no request completed, or set-up), 2 usage error.\n",
        MAX_CONNECTIONS, MAX_DURATION_S);
}

static void report(const load *L, double elapsed_s, const char *character, int json,
                   uint64_t backlog)
{
    double p50 = h_percentile_ms(&L->hist, 0.50), p90 = h_percentile_ms(&L->hist, 0.90),
           p99 = h_percentile_ms(&L->hist, 0.99), mx = (double)L->hist.max_us / 1000.0;
    uint64_t requests = L->started; /* each one ended in a reply or an error */
    double rps = elapsed_s > 0 ? (double)L->completed / elapsed_s : 0;
    const char *tr = L->transport == SFC_BINARY ? "binary" : "http";
    if (json) {
        printf("{\"transport\":\"%s\",\"character\":\"%s\",\"connections\":%d,\"mode\":\"%s\","
               "\"rate\":%g,\"elapsed_s\":%.3f,\"requests\":%llu,\"ok\":%llu,\"errors\":%llu,"
               "\"errors_by_status\":{",
               tr, character, L->n_conns, L->rate > 0 ? "open" : "closed", L->rate, elapsed_s,
               (unsigned long long)requests, (unsigned long long)L->ok,
               (unsigned long long)L->errors.total);
        for (int i = 0; i < L->errors.n; i++)
            printf("%s\"%s\":%llu", i ? "," : "", L->errors.kind[i],
                   (unsigned long long)L->errors.count[i]);
        printf("},\"connection_errors\":{");
        for (int i = 0; i < L->conn_errors.n; i++)
            printf("%s\"%s\":%llu", i ? "," : "", L->conn_errors.kind[i],
                   (unsigned long long)L->conn_errors.count[i]);
        printf("},\"backlog\":%llu,\"req_per_s\":%.1f,\"latency_ms\":{\"p50\":%.3f,\"p90\":%.3f,"
               "\"p99\":%.3f,\"max\":%.3f},\"bytes_received\":%llu,\"reconnects\":%llu}\n",
               (unsigned long long)backlog, rps, p50, p90, p99, mx,
               (unsigned long long)L->bytes_received, (unsigned long long)L->reconnects);
        return;
    }
    printf("requests     %llu (ok %llu, errors %llu", (unsigned long long)requests,
           (unsigned long long)L->ok, (unsigned long long)L->errors.total);
    for (int i = 0; i < L->errors.n; i++)
        printf("%s%s: %llu", i ? ", " : ": ", L->errors.kind[i],
               (unsigned long long)L->errors.count[i]);
    printf(")\n");
    if (L->conn_errors.total) {
        printf("conn errors  %llu", (unsigned long long)L->conn_errors.total);
        for (int i = 0; i < L->conn_errors.n; i++)
            printf("%s%s: %llu", i ? ", " : " (", L->conn_errors.kind[i],
                   (unsigned long long)L->conn_errors.count[i]);
        printf(")\n");
    }
    if (L->rate > 0)
        printf("backlog      %llu scheduled requests never sent\n", (unsigned long long)backlog);
    printf("throughput   %.1f req/s over %.2f s\n", rps, elapsed_s);
    printf("latency ms   p50 %.3f  p90 %.3f  p99 %.3f  max %.3f\n", p50, p90, p99, mx);
    printf("received     %llu bytes (%.2f MB/s), %llu reconnects\n",
           (unsigned long long)L->bytes_received,
           elapsed_s > 0 ? (double)L->bytes_received / elapsed_s / 1e6 : 0.0,
           (unsigned long long)L->reconnects);
}

/* The encoded requests and the parsed stroke sets they came from. */
static void free_requests(load *L, sfc_pose_json *pj, size_t n_pj)
{
    for (size_t k = 0; k < L->n_reqs; k++)
        free(L->reqs[k]);
    free(L->reqs);
    free(L->req_lens);
    for (size_t k = 0; k < n_pj; k++)
        sfc_pose_json_free(&pj[k]);
    free(pj);
}

/* ---- the command line ---- */

/* What the options asked for. */
typedef struct config {
    double conns, duration, rate, requests, port, timeout_ms;
    const char *addr, *character, *strokes, *format, *requests_file;
    int addr_given, json;
    sfc_transport transport;
    uint8_t mesh_format;
} config;

#define MAX_ADDRS 8 /* of a host name, tried in turn */

static int parse_num(const char *opt, const char *s, double lo, double hi, double *out)
{
    char *end;
    errno = 0;
    double v = strtod(s, &end);
    if (errno || end == s || *end || !(v >= lo && v <= hi)) {
        sf_cli_usage_error("%s must be a number in [%g, %g], not '%s'", opt, lo, hi, s);
        return 0;
    }
    *out = v;
    return 1;
}

/* The options into cfg: -1 to go on, else the exit status (0 after --help
 * or --version, 2 for a usage error). */
static int parse_options(int argc, char **argv, config *cfg)
{
    enum { O_CONN = 256, O_DUR, O_RATE, O_REQS, O_HTTP, O_BINARY, O_ADDR, O_PORT, O_CHAR,
           O_STROKES, O_REQFILE, O_FORMAT, O_TIMEOUT, O_JSON, O_VERSION };
    static const struct option longopts[] = {
        {"connections", required_argument, NULL, O_CONN},
        {"duration", required_argument, NULL, O_DUR},
        {"rate", required_argument, NULL, O_RATE},
        {"requests", required_argument, NULL, O_REQS},
        {"http", no_argument, NULL, O_HTTP},
        {"binary", no_argument, NULL, O_BINARY},
        {"addr", required_argument, NULL, O_ADDR},
        {"port", required_argument, NULL, O_PORT},
        {"character", required_argument, NULL, O_CHAR},
        {"strokes", required_argument, NULL, O_STROKES},
        {"requests-file", required_argument, NULL, O_REQFILE},
        {"format", required_argument, NULL, O_FORMAT},
        {"timeout", required_argument, NULL, O_TIMEOUT},
        {"json", no_argument, NULL, O_JSON},
        {"help", no_argument, NULL, 'h'},
        {"version", no_argument, NULL, O_VERSION},
        {NULL, 0, NULL, 0}};
    *cfg = (config){.conns = 8, .duration = 10, .timeout_ms = 10000, .addr = "127.0.0.1",
                    .format = "draco", .transport = SFC_HTTP};
    int ch;
    opterr = 0;
    while ((ch = getopt_long(argc, argv, ":h", longopts, NULL)) != -1) {
        int ok = 1;
        switch (ch) {
        case O_CONN: ok = parse_num("--connections", optarg, 1, MAX_CONNECTIONS, &cfg->conns); break;
        case O_DUR: ok = parse_num("--duration", optarg, 0.001, MAX_DURATION_S, &cfg->duration); break;
        case O_RATE: ok = parse_num("--rate", optarg, 0.001, 10e6, &cfg->rate); break;
        case O_REQS: ok = parse_num("--requests", optarg, 1, 1e12, &cfg->requests); break;
        case O_PORT: ok = parse_num("--port", optarg, 1, 65535, &cfg->port); break;
        case O_TIMEOUT: ok = parse_num("--timeout", optarg, 1, 3600000, &cfg->timeout_ms); break;
        case O_HTTP: cfg->transport = SFC_HTTP; break;
        case O_BINARY: cfg->transport = SFC_BINARY; break;
        case O_ADDR: cfg->addr = optarg; cfg->addr_given = 1; break;
        case O_CHAR: cfg->character = optarg; break;
        case O_STROKES: cfg->strokes = optarg; break;
        case O_REQFILE: cfg->requests_file = optarg; break;
        case O_FORMAT: cfg->format = optarg; break;
        case O_JSON: cfg->json = 1; break;
        case 'h': usage(stdout); return 0;
        case O_VERSION: printf("sketchface-load %s\n", SKETCHFACE_VERSION); return 0;
        default: return sf_cli_bad_option(ch, argv);
        }
        if (!ok)
            return 2;
    }
    if (optind != argc)
        return sf_cli_usage_error("unexpected argument '%s'", argv[optind]);
    if (strcmp(cfg->format, "draco") == 0 || strcmp(cfg->format, "drc") == 0)
        cfg->mesh_format = SFP_MESH_DRACO;
    else if (strcmp(cfg->format, "stream") == 0)
        cfg->mesh_format = SFP_MESH_DRACO_POINTS; /* pose stream frames: positions only */
    else if (strcmp(cfg->format, "raw") == 0)
        cfg->mesh_format = SFP_MESH_RAW;
    else if (strcmp(cfg->format, "weights") == 0)
        cfg->mesh_format = SFP_MESH_WEIGHTS; /* the morph basis's weights (basis.glb) */
    else if (strcmp(cfg->format, "none") == 0)
        cfg->mesh_format = SFP_MESH_NONE;
    else
        return sf_cli_usage_error("--format must be draco, stream, weights, raw or none, not '%s'", cfg->format);
    if (cfg->port == 0)
        cfg->port = cfg->transport == SFC_BINARY ? 8081 : 8080;
    if (floor(cfg->conns) != cfg->conns || floor(cfg->port) != cfg->port ||
        floor(cfg->requests) != cfg->requests)
        return sf_cli_usage_error("--connections, --port and --requests are integers");
    return -1;
}

/* Descriptors for every connection: 0, or 2 (the limit is too low). */
static int raise_file_limit(double conns)
{
    struct rlimit rl;
    if (getrlimit(RLIMIT_NOFILE, &rl) == 0 && rl.rlim_cur < (rlim_t)conns + 32) {
        rl.rlim_cur = rl.rlim_max < (rlim_t)conns + 32 ? rl.rlim_max : (rlim_t)conns + 32;
        setrlimit(RLIMIT_NOFILE, &rl);
        if (rl.rlim_cur < (rlim_t)conns + 32) {
            fprintf(stderr, "sketchface-load: %g connections need more open files than the "
                            "limit (%llu)\n", conns, (unsigned long long)rl.rlim_cur);
            return 2;
        }
    }
    return 0;
}

/* --addr's addresses into addrs (a host name's: all of them), held to the
 * loopback rule: -1 to go on, else the exit status. */
static int resolve_addr(const config *cfg, char addrs[][SFC_ADDR_MAX], int *n)
{
    sfc_error err;
    if ((*n = sfc_resolve(cfg->addr, addrs, MAX_ADDRS, &err)) < 0) {
        fprintf(stderr, "sketchface-load: %s\n", err.message);
        return err.code == SFC_ERR_INVALID ? 2 : 1;
    }
    for (int i = 0; i < *n; i++) {
        struct sockaddr_storage sa;
        socklen_t len;
        char host[72];
        if (sfc_parse_address(addrs[i], (int)cfg->port, &sa, &len, host, &err) != SFC_OK) {
            fprintf(stderr, "sketchface-load: %s\n", err.message);
            return 2;
        }
        if (!sfc_is_loopback(&sa) && !cfg->addr_given) {
            fprintf(stderr, "sketchface-load: refusing a non-loopback address not given by --addr\n");
            return 2;
        }
    }
    return -1;
}

/* ---- set-up: the trial connection, the requests, the sockets ---- */

/* The blocking client on the first of addrs that accepts the connection;
 * L->addr and host (the Host header) are that address. */
static sfc_client *connect_first(load *L, const config *cfg, char addrs[][SFC_ADDR_MAX], int n,
                                 char host[72], sfc_error *err)
{
    for (int i = 0; i < n; i++) {
        sfc_client *cl = sfc_connect(addrs[i], (int)cfg->port, cfg->transport,
                                     (int)cfg->timeout_ms, err);
        if (cl) {
            sfc_parse_address(addrs[i], (int)cfg->port, &L->addr, &L->addr_len, host, err);
            return cl;
        }
        if (err->code != SFC_ERR_CONNECT)
            break;
    }
    return NULL;
}

/* The stroke sets of --strokes, or of every line of --requests-file (so no
 * cache can answer them all), into *pj: 0, or 1 with a message (what was
 * parsed is in *pj and *n_pj either way). */
static int read_requests(const config *cfg, const sfc_character *chr, sfc_pose_json **pj,
                         size_t *n_pj)
{
    sfc_error err;
    size_t len;
    const char *path = cfg->requests_file ? cfg->requests_file : cfg->strokes;
    char *text = sfc_read_file(path, &len);
    if (!text) {
        fprintf(stderr, "sketchface-load: %s: cannot read\n", path);
        return 1;
    }
    size_t lines = 1;
    for (size_t i = 0; i < len; i++)
        lines += text[i] == '\n';
    *pj = calloc(lines, sizeof **pj);
    if (!*pj) {
        fprintf(stderr, "sketchface-load: out of memory\n");
        free(text);
        return 1;
    }
    for (size_t at = 0, line = 1; at < len; line++) {
        size_t end = at;
        if (cfg->requests_file)
            while (end < len && text[end] != '\n')
                end++;
        else
            end = len;
        size_t skip = at;
        while (skip < end && (text[skip] == ' ' || text[skip] == '\t' || text[skip] == '\r'))
            skip++;
        if (skip < end) {
            if (sfc_pose_json_parse(text + at, end - at, chr, &(*pj)[*n_pj], &err) != SFC_OK) {
                fprintf(stderr, "sketchface-load: %s:%zu: %s\n", path, line, err.message);
                free(text);
                return 1;
            }
            (*n_pj)++;
        }
        at = end + 1;
    }
    free(text);
    if (!*n_pj) {
        fprintf(stderr, "sketchface-load: %s: no request in it\n", path);
        return 1;
    }
    return 0;
}

/* The requests encoded for the wire into L->reqs: pj's, or (none) the
 * built-in smile; the first one tried on cl. 0, or 1 with a message. */
static int encode_requests(load *L, const config *cfg, sfc_client *cl, const sfc_character *chr,
                           const char *host, const sfc_pose_json *pj, size_t n_pj,
                           uint32_t *n_strokes, uint32_t *n_fixed)
{
    sfc_error err;
    sfp_stroke smile[2];
    float smile_uv[2 * (6 * STEPS + 1 + 4 * STEPS + 1)]; /* both strokes */
    sfp_pose_request smile_req = {.character = {chr->id, (uint16_t)strlen(chr->id)},
                                  .view_kind = SFP_VIEW_NAMED};
    if (!n_pj) {
        smile[0].n = polyline(upper_ctrl, 7, smile_uv);
        smile[0].uv = smile_uv;
        smile[1].uv = smile_uv + 2 * smile[0].n;
        smile[1].n = polyline(lower_ctrl, 5, smile_uv + 2 * smile[0].n);
        sfc_request_set_view(&smile_req, "front");
        smile_req.n_strokes = 2;
        smile_req.strokes = smile;
    }
    size_t n_reqs = n_pj ? n_pj : 1;
    L->reqs = calloc(n_reqs, sizeof *L->reqs);
    L->req_lens = calloc(n_reqs, sizeof *L->req_lens);
    if (!L->reqs || !L->req_lens) {
        fprintf(stderr, "sketchface-load: out of memory\n");
        return 1;
    }
    for (size_t k = 0; k < n_reqs; k++) {
        sfp_pose_request req = n_pj ? pj[k].req : smile_req;
        req.mesh_format = cfg->mesh_format;
        *n_strokes = req.n_strokes, *n_fixed = req.n_fixed;
        /* The first request checked with the blocking client (the others'
         * failures count as errors). */
        sfc_pose_result trial;
        if (k == 0 && sfc_pose(cl, chr->id, &req, &trial, &err) != SFC_OK) {
            fprintf(stderr, "sketchface-load: the trial request failed: %s\n", err.message);
            return 1;
        }
        if (k == 0)
            sfc_pose_result_free(&trial);
        sfp_buf b = {0};
        if (cfg->transport == SFC_BINARY) {
            sfp_encode_pose_request(&b, 0, &req);
        } else {
            sfp_buf frame = {0}, path = {0};
            req.character.s = "";
            req.character.len = 0;
            sfp_encode_pose_request(&frame, 0, &req);
            sfp_put_bytes(&path, "/v1/characters/", 15);
            sfc_http_put_escaped(&path, chr->id);
            sfp_put_bytes(&path, "/pose", 6);
            if (!path.failed)
                sfc_http_write_request(&b, "POST", (const char *)path.data, host,
                                       "application/x-sketchface", "application/x-sketchface",
                                       frame.data, frame.len);
            b.failed |= frame.failed | path.failed;
            sfp_buf_free(&frame);
            sfp_buf_free(&path);
        }
        if (b.failed) {
            fprintf(stderr, "sketchface-load: out of memory\n");
            return 1;
        }
        L->reqs[k] = b.data;
        L->req_lens[k] = b.len;
        L->n_reqs = k + 1;
        if (b.len > L->max_req_len)
            L->max_req_len = b.len;
    }
    return 0;
}

/* The connections' table, epoll and the timer: 0, or 1 with a message. */
static int setup_connections(load *L, const config *cfg)
{
    L->transport = cfg->transport;
    L->n_conns = (int)cfg->conns;
    L->rate = cfg->rate;
    L->max_requests = (uint64_t)cfg->requests;
    L->timeout_ns = (int64_t)(cfg->timeout_ms * 1e6);
    L->next_id = 1;
    L->conns = calloc((size_t)L->n_conns, sizeof *L->conns);
    for (int i = 0; L->conns && cfg->transport == SFC_BINARY && i < L->n_conns; i++)
        if (!(L->conns[i].wbuf = malloc(L->max_req_len))) {
            fprintf(stderr, "sketchface-load: out of memory\n");
            return 1;
        }
    L->ep = epoll_create1(EPOLL_CLOEXEC);
    L->tfd = timerfd_create(CLOCK_MONOTONIC, TFD_NONBLOCK | TFD_CLOEXEC);
    struct epoll_event tev = {.events = EPOLLIN, .data.u64 = 0};
    if (!L->conns || L->ep < 0 || L->tfd < 0 || epoll_ctl(L->ep, EPOLL_CTL_ADD, L->tfd, &tev)) {
        perror("sketchface-load: setup");
        return 1;
    }
    return 0;
}

/* ---- after the run ---- */

/* Open loop: the scheduled requests that were never sent. */
static uint64_t backlog_of(const load *L)
{
    if (L->rate <= 0)
        return 0;
    int64_t span = (L->t_end - L->t0);
    uint64_t scheduled = span > 0 ? (uint64_t)ceil((double)span * L->rate / 1e9) : 0;
    if (L->max_requests && scheduled > L->max_requests)
        scheduled = L->max_requests;
    return scheduled > L->started ? scheduled - L->started : 0;
}

static void close_connections(load *L)
{
    for (int i = 0; i < L->n_conns; i++) {
        if (L->conns[i].fd >= 0)
            close(L->conns[i].fd);
        free(L->conns[i].rbuf);
        free(L->conns[i].wbuf);
    }
    close(L->ep);
    close(L->tfd);
    free(L->conns);
}

int main(int argc, char **argv)
{
    sf_cli_name("sketchface-load");
    config cfg;
    int rc = parse_options(argc, argv, &cfg);
    if (rc >= 0)
        return rc;
    if (raise_file_limit(cfg.conns) != 0)
        return 2;
    char addrs[MAX_ADDRS][SFC_ADDR_MAX];
    int n_addrs;
    if ((rc = resolve_addr(&cfg, addrs, &n_addrs)) >= 0)
        return rc;
    load *L = calloc(1, sizeof *L);
    if (!L)
        return 1;

    /* The character and the requests, checked once with the blocking client. */
    sfc_error err;
    char host[72];
    sfc_client *cl = connect_first(L, &cfg, addrs, n_addrs, host, &err);
    sfc_characters list = {0};
    if (!cl || sfc_list_characters(cl, &list, &err) != SFC_OK) {
        fprintf(stderr, "sketchface-load: %s\n", err.message);
        sfc_close(cl);
        free(L);
        return 1;
    }
    if (!sfc_is_loopback(&L->addr))
        fprintf(stderr, "sketchface-load: note: load against %s, off this machine\n", host);
    const sfc_character *chr = cfg.character ? sfc_find_character(&list, cfg.character)
                                             : (list.n ? &list.characters[0] : NULL);
    size_t n_pj = 0;
    sfc_pose_json *pj = NULL;
    uint32_t n_strokes = 0, n_fixed = 0;
    if (!chr) {
        fprintf(stderr, "sketchface-load: %s\n",
                cfg.character ? "no such character on the server" : "the server has no characters");
        rc = 1;
    } else if (((cfg.strokes || cfg.requests_file) && read_requests(&cfg, chr, &pj, &n_pj) != 0) ||
               encode_requests(L, &cfg, cl, chr, host, pj, n_pj, &n_strokes, &n_fixed) != 0) {
        rc = 1; /* a request that can't be read, parsed, encoded or tried */
    }
    sfc_close(cl);
    if (rc < 0 && setup_connections(L, &cfg) != 0)
        return 1;
    if (rc >= 0) {
        free_requests(L, pj, n_pj);
        sfc_characters_free(&list);
        free(L);
        return rc;
    }

    if (!cfg.json)
        fprintf(stderr, "sketchface-load: %s %s, %d connections, %s, %.3g s%s, %s, %u strokes "
                        "+ %u FPs, mesh %s\n",
                cfg.transport == SFC_BINARY ? "binary" : "http", host, L->n_conns,
                cfg.rate > 0 ? "open loop" : "closed loop", cfg.duration,
                L->max_requests ? " (or the request cap)" : "", chr->id, n_strokes,
                n_fixed, cfg.format);
    if (!cfg.json && L->n_reqs > 1)
        fprintf(stderr, "sketchface-load: %zu different requests, sent in turn\n", L->n_reqs);
    L->duration_ns = (int64_t)(cfg.duration * 1e9);
    run(L);
    double elapsed = (double)(now_ns() - L->t0) / 1e9;
    report(L, elapsed, chr->id, cfg.json, backlog_of(L));
    close_connections(L);
    free_requests(L, pj, n_pj);
    sfc_characters_free(&list);
    int failed = L->completed == 0;
    free(L);
    return failed ? 1 : 0;
}
