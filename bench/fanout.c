/* sketchface-fanout: how long a shared session's edit takes to reach every
 * participant. One process joins N WebSocket clients (libsketchface-client)
 * to one session, plus an editor that alternates a stroke edit and an undo
 * (each re-posed and Draco-encoded once by the server). Per edit: the time
 * from sending it to the last client holding the new pose frame (also to the
 * first, and to the editor's ack). The clients are read by one epoll loop
 * (poll's scan of all N sockets per wakeup was a tenth of the reader's CPU)
 * in the same process, which shares the machine with the server: what the
 * reader spends is part of the figure.
 *   sketchface-fanout --port HTTP_PORT [--addr A] [--clients 200] [--edits 200]
 *                     [--warmup 10] [--character ID] [--strokes FILE]
 *                     [--stream | --weights] [--json]
 * The server needs --max-participants above --clients. */
#include <errno.h>
#include <getopt.h>
#include <jansson.h>
#include <malloc.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/epoll.h>
#include <time.h>
#include <unistd.h>

#include "sketchface_client.h"

static double now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

/* This process's CPU time (the reader: one thread), ms. */
static double cpu_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double pct(const double *sorted, int n, double p)
{
    int i = (int)(p / 100 * n + 0.5) - 1;
    return sorted[i < 0 ? 0 : i >= n ? n - 1 : i];
}

static int die(const char *what, const char *msg)
{
    fprintf(stderr, "sketchface-fanout: %s: %s\n", what, msg);
    return 1;
}

typedef struct client {
    sfc_session *s;
    int64_t seen;   /* highest pose seq received */
    size_t bytes;   /* pose frame bytes received */
} client;

/* Take every event already here on cl; -1 if it closed or failed. */
static int drain(client *cl, int64_t *ack_seq)
{
    for (;;) {
        sfc_event ev;
        sfc_error err;
        sfc_code rc = sfc_session_next_event(cl->s, 0, &ev, &err);
        if (rc == SFC_ERR_TIMEOUT)
            return 0;
        if (rc != SFC_OK) {
            fprintf(stderr, "sketchface-fanout: event: %s\n", err.message);
            return -1;
        }
        int closed = ev.kind == SFC_EVENT_CLOSED;
        if (closed)
            fprintf(stderr, "sketchface-fanout: a client was closed with %d\n", ev.close_code);
        if (ev.kind == SFC_EVENT_POSE && ev.seq > cl->seen) {
            cl->seen = ev.seq;
            cl->bytes += ev.len;
        }
        if (ack_seq && ev.kind == SFC_EVENT_JSON && !strcmp(ev.type, "ack"))
            *ack_seq = ev.seq;
        if (ack_seq && ev.kind == SFC_EVENT_JSON && !strcmp(ev.type, "error")) {
            fprintf(stderr, "sketchface-fanout: edit refused: %.*s\n", (int)ev.len, ev.data);
            closed = 1;
        }
        sfc_event_free(&ev);
        if (closed)
            return -1;
    }
}

int main(int argc, char **argv)
{
    enum { O_ADDR = 256, O_PORT, O_CLIENTS, O_EDITS, O_WARMUP, O_CHAR, O_STROKES, O_JSON, O_STREAM, O_WEIGHTS };
    static const struct option longopts[] = {
        {"addr", required_argument, NULL, O_ADDR},       {"port", required_argument, NULL, O_PORT},
        {"clients", required_argument, NULL, O_CLIENTS}, {"edits", required_argument, NULL, O_EDITS},
        {"warmup", required_argument, NULL, O_WARMUP},   {"character", required_argument, NULL, O_CHAR},
        {"strokes", required_argument, NULL, O_STROKES}, {"json", no_argument, NULL, O_JSON},
        {"stream", no_argument, NULL, O_STREAM}, {"weights", no_argument, NULL, O_WEIGHTS},
        {NULL, 0, NULL, 0}};
    const char *addr = "127.0.0.1", *character = "ict-generic",
               *strokes = "tests/data/smile_lips.json";
    int port = 0, n_clients = 200, n_edits = 200, warmup = 10, as_json = 0, stream = 0, weights = 0, ch;
    while ((ch = getopt_long(argc, argv, "", longopts, NULL)) != -1) {
        long v = 0;
        if (ch == O_PORT || ch == O_CLIENTS || ch == O_EDITS || ch == O_WARMUP) {
            char *end;
            errno = 0;
            v = strtol(optarg, &end, 10);
            if (errno || *end || v < 0 || v > 100000 || (ch != O_WARMUP && v == 0))
                return die(argv[optind - 1], "out of range"), 2;
        }
        switch (ch) {
        case O_ADDR: addr = optarg; break;
        case O_PORT: port = (int)v; break;
        case O_CLIENTS: n_clients = (int)v; break;
        case O_EDITS: n_edits = (int)v; break;
        case O_WARMUP: warmup = (int)v; break;
        case O_CHAR: character = optarg; break;
        case O_STROKES: strokes = optarg; break;
        case O_JSON: as_json = 1; break;
        case O_STREAM: stream = 1; break;
        case O_WEIGHTS: weights = 1; break;
        default: return 2;
        }
    }
    if (!port || optind != argc)
        return die("usage", "--port HTTP_PORT [--clients N] [--edits N] [--warmup N] [--stream|--weights] [--json]"), 2;

    /* The stroke edit, from a pose request file. */
    size_t len;
    char *text = sfc_read_file(strokes, &len);
    json_t *doc = text ? json_loadb(text, len, 0, NULL) : NULL;
    free(text);
    if (!json_is_object(doc))
        return die(strokes, "cannot read a JSON pose request");
    json_object_set_new(doc, "type", json_string("stroke"));
    char *stroke_edit = json_dumps(doc, JSON_COMPACT);
    json_decref(doc);

    /* Messages of ~30 KB are allocated and freed by the hundred per edit:
     * without this glibc gives the heap's top back (brk) and takes it again
     * each time, and the unmaps' TLB shootdowns cost more than the reading. */
    mallopt(M_TRIM_THRESHOLD, 64 << 20);

    sfc_error err;
    sfc_client *http = sfc_connect(addr, port, SFC_HTTP, 30000, &err);
    char id[SFC_SESSION_ID_SIZE];
    if (!http || sfc_session_create(http, character, id, &err) != SFC_OK)
        return die("create a session", err.message);
    sfc_close(http);

    client *cl = calloc((size_t)n_clients + 1, sizeof *cl);
    int ep = epoll_create1(EPOLL_CLOEXEC);
    struct epoll_event *ready = calloc((size_t)n_clients + 1, sizeof *ready);
    double *lat_last = calloc((size_t)n_edits, sizeof(double));
    double *lat_first = calloc((size_t)n_edits, sizeof(double));
    double *lat_ack = calloc((size_t)n_edits, sizeof(double));
    if (ep < 0)
        return die("epoll_create1", strerror(errno));
    if (!cl || !ready || !lat_last || !lat_first || !lat_ack)
        return die("memory", "out of memory");
    /* Client n_clients is the editor. Each join notifies the others, so
     * everyone is drained as the session fills. */
    for (int i = 0; i <= n_clients; i++) {
        sfc_session_options o = {.name = i == n_clients ? "editor" : NULL, .timeout_ms = 30000,
                                 .pose_stream = stream, .weights = weights};
        if (!(cl[i].s = sfc_session_join(addr, port, id, &o, &err)))
            return die("join", err.message);
        cl[i].seen = -1;
        struct epoll_event ee = {.events = EPOLLIN, .data.u32 = (uint32_t)i};
        if (epoll_ctl(ep, EPOLL_CTL_ADD, sfc_session_fd(cl[i].s), &ee) != 0)
            return die("epoll_ctl", strerror(errno));
        for (int j = 0; j <= i; j++)
            if (drain(&cl[j], NULL) != 0)
                return 1;
    }

    fprintf(stderr, "sketchface-fanout: %d clients joined session %s\n", n_clients, id);
    size_t bytes0 = 0;
    double cpu0 = 0;
    int total = warmup + n_edits;
    for (int e = 0; e < total; e++) {
        int64_t target = e + 1, ack = -1; /* a fresh session: edit e gets seq e + 1 */
        if (e == warmup) {
            for (int i = 0; i < n_clients; i++)
                bytes0 += cl[i].bytes;
            cpu0 = cpu_ms();
        }
        double t0 = now_ms(), t_first = 0, t_last = 0, t_ack = 0;
        const char *edit = e % 2 == 0 ? stroke_edit : "{\"type\":\"undo\"}";
        if (sfc_session_send_json(cl[n_clients].s, edit, &err) != SFC_OK)
            return die("send", err.message);
        int waiting = n_clients;
        while (waiting > 0 || ack < target) {
            int r = epoll_wait(ep, ready, n_clients + 1, 30000);
            if (r == 0)
                return die("edit", "no progress for 30 s");
            if (r < 0 && errno != EINTR)
                return die("epoll_wait", strerror(errno));
            for (int k = 0; k < r; k++) {
                int i = (int)ready[k].data.u32;
                int before = cl[i].seen >= target;
                if (drain(&cl[i], i == n_clients ? &ack : NULL) != 0)
                    return 1;
                if (i < n_clients && !before && cl[i].seen >= target) {
                    double t = now_ms() - t0;
                    if (waiting == n_clients)
                        t_first = t;
                    t_last = t;
                    waiting--;
                }
                if (i == n_clients && ack >= target && t_ack == 0)
                    t_ack = now_ms() - t0;
            }
        }
        if (e >= warmup) {
            lat_last[e - warmup] = t_last;
            lat_first[e - warmup] = t_first;
            lat_ack[e - warmup] = t_ack;
        }
    }
    double reader_cpu = (cpu_ms() - cpu0) / n_edits;
    size_t bytes = 0;
    for (int i = 0; i < n_clients; i++)
        bytes += cl[i].bytes;
    double per_client_edit = (double)(bytes - bytes0) / n_clients / n_edits;
    qsort(lat_last, (size_t)n_edits, sizeof(double), cmp_double);
    qsort(lat_first, (size_t)n_edits, sizeof(double), cmp_double);
    qsort(lat_ack, (size_t)n_edits, sizeof(double), cmp_double);
    if (as_json)
        printf("{\"bench\": \"fanout\", \"clients\": %d, \"edits\": %d, "
               "\"last_ms\": {\"p50\": %.2f, \"p90\": %.2f, \"p99\": %.2f, \"max\": %.2f}, "
               "\"first_ms\": {\"p50\": %.2f, \"p99\": %.2f}, "
               "\"ack_ms\": {\"p50\": %.2f, \"p99\": %.2f}, \"frame_bytes\": %.0f, "
               "\"reader_cpu_ms_per_edit\": %.2f}\n",
               n_clients, n_edits, pct(lat_last, n_edits, 50), pct(lat_last, n_edits, 90),
               pct(lat_last, n_edits, 99), lat_last[n_edits - 1], pct(lat_first, n_edits, 50),
               pct(lat_first, n_edits, 99), pct(lat_ack, n_edits, 50), pct(lat_ack, n_edits, 99),
               per_client_edit, reader_cpu);
    else
        printf("%d clients, %d edits (stroke/undo): edit -> last client p50 %.2f ms, p90 %.2f, "
               "p99 %.2f, max %.2f; -> first client p50 %.2f; -> ack p50 %.2f; "
               "%.0f pose-frame bytes per client per edit; reader CPU %.2f ms per edit\n",
               n_clients, n_edits, pct(lat_last, n_edits, 50), pct(lat_last, n_edits, 90),
               pct(lat_last, n_edits, 99), lat_last[n_edits - 1], pct(lat_first, n_edits, 50),
               pct(lat_ack, n_edits, 50), per_client_edit, reader_cpu);
    for (int i = 0; i <= n_clients; i++)
        sfc_session_close(cl[i].s);
    free(cl);
    free(ready);
    close(ep);
    free(lat_last);
    free(lat_first);
    free(lat_ack);
    free(stroke_edit);
    return 0;
}
