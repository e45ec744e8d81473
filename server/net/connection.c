#include "connection.h"

#include <arpa/inet.h>
#include <errno.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/uio.h>
#include <unistd.h>

#include "compute_pool.h"
#include "proxy_protocol.h"
#include "server.h"

#define READ_CHUNK (64u << 10)

static void on_event(sf_loop *loop, int fd, void *ctx, unsigned events);

unsigned sf_addr_slot(const unsigned char *addr, int len)
{
    uint32_t h = 2166136261u; /* FNV-1a */
    for (int i = 0; i < len; i++)
        h = (h ^ addr[i]) * 16777619u;
    return h % SF_ADDR_SLOTS;
}

static unsigned ip_slot(const sf_conn *c) { return sf_addr_slot(c->addr, c->addr_len); }

size_t sf_conn_pending(const sf_conn *c) { return c->out.len - c->out_off; }

int sf_conn_output_full(const sf_conn *c)
{
    return sf_conn_pending(c) >= c->srv->cfg.max_output_bytes;
}

void sf_conn_close_after_write(sf_conn *c) { c->close_after_write = 1; }

void sf_conn_write_iov(sf_conn *c, const struct iovec *iov, int n)
{
    size_t sent = 0;
    if (c->fd >= 0 && sf_conn_pending(c) == 0 && !c->lingering && !c->close_after_write) {
        struct msghdr mh = {.msg_iov = (struct iovec *)iov, .msg_iovlen = (size_t)n};
        ssize_t k;
        do
            k = sendmsg(c->fd, &mh, MSG_NOSIGNAL | MSG_DONTWAIT);
        while (k < 0 && errno == EINTR);
        if (k > 0) {
            sent = (size_t)k;
            c->srv->metrics.bytes_sent += sent;
            c->last_activity_ms = sf_loop_now_ms(c->srv->loop);
        }
    }
    for (int i = 0; i < n; i++) {
        size_t len = iov[i].iov_len, skip = sent < len ? sent : len;
        sent -= skip;
        if (len > skip)
            sfp_put_bytes(&c->out, (const unsigned char *)iov[i].iov_base + skip, len - skip);
    }
}

static void record_peer(sf_conn *c, const struct sockaddr_storage *sa)
{
    if (sa->ss_family == AF_INET6) {
        const struct sockaddr_in6 *a = (const void *)sa;
        memcpy(c->addr, &a->sin6_addr, 16);
        c->addr_len = 16;
        inet_ntop(AF_INET6, &a->sin6_addr, c->peer, sizeof c->peer);
    } else {
        const struct sockaddr_in *a = (const void *)sa;
        memcpy(c->addr, &a->sin_addr, 4);
        c->addr_len = 4;
        inet_ntop(AF_INET, &a->sin_addr, c->peer, sizeof c->peer);
    }
}

/* Into the server's list of connections; counted ones hold a place under
 * --max-connections and the per-address limit (a refusal being sent does not). */
static void link_conn(sf_server *s, sf_conn *c, int counted)
{
    c->next = s->conns;
    if (s->conns)
        s->conns->prev = c;
    s->conns = c;
    s->metrics.connections_open++;
    if (counted) {
        c->counted = 1;
        s->n_counted++;
        if (!c->proxied)
            s->ip_counts[ip_slot(c)]++;
    }
}

int sf_conn_client_begin(sf_conn *c, const char *xff)
{
    if (!c->proxied)
        return 0;
    sf_conn_client_end(c);
    unsigned char addr[16], best[16];
    int best_len = 0;
    char entry[64];
    /* From the right: the first entry no trusted proxy wrote. */
    for (const char *end = xff ? xff + strlen(xff) : NULL; end && end > xff;) {
        const char *start = end;
        while (start > xff && start[-1] != ',')
            start--;
        const char *a = start, *b = end;
        while (a < b && (*a == ' ' || *a == '\t'))
            a++;
        while (b > a && (b[-1] == ' ' || b[-1] == '\t'))
            b--;
        snprintf(entry, sizeof entry, "%.*s", (int)(b - a < 63 ? b - a : 63), a);
        int len = strchr(entry, ':') ? 16 : 4;
        if (inet_pton(len == 16 ? AF_INET6 : AF_INET, entry, addr) != 1)
            break; /* not an address: nothing left of it can be believed */
        memcpy(best, addr, (size_t)len);
        best_len = len;
        if (!sf_trusted_proxy(&c->srv->cfg, addr, len))
            break;
        end = start > xff ? start - 1 : xff;
    }
    c->client_from_xff = best_len != 0;
    if (best_len)
        inet_ntop(best_len == 16 ? AF_INET6 : AF_INET, best, c->peer, sizeof c->peer);
    else
        inet_ntop(c->addr_len == 16 ? AF_INET6 : AF_INET, c->addr, c->peer, sizeof c->peer);
    unsigned slot = best_len ? sf_addr_slot(best, best_len) : ip_slot(c);
    if (c->srv->ip_counts[slot] >= (unsigned)c->srv->cfg.max_connections_per_ip)
        return 429;
    c->srv->ip_counts[slot]++;
    c->client_slot = slot;
    c->client_counted = 1;
    return 0;
}

static int loopback_address(const unsigned char *a, int len)
{
    static const unsigned char v6_loopback[16] = {[15] = 1};
    static const unsigned char v4_mapped[12] = {[10] = 0xff, [11] = 0xff};
    if (len == 4)
        return a[0] == 127;
    return !memcmp(a, v6_loopback, 16) || (!memcmp(a, v4_mapped, 12) && a[12] == 127);
}

int sf_conn_client_is_loopback(const sf_conn *c)
{
    if (!c->proxied)
        return loopback_address(c->addr, c->addr_len);
    /* Through a proxy only what X-Forwarded-For says: the proxy's own address is no client's. */
    unsigned char a[16];
    int len = strchr(c->peer, ':') ? 16 : 4;
    return c->client_from_xff && inet_pton(len == 16 ? AF_INET6 : AF_INET, c->peer, a) == 1 &&
           loopback_address(a, len);
}

void sf_conn_client_end(sf_conn *c)
{
    if (c->client_counted) {
        c->srv->ip_counts[c->client_slot]--;
        c->client_counted = 0;
    }
}

sf_conn *sf_conn_new(sf_server *s, int fd, const void *sockaddr, const sf_service *service,
                     const void *refusal, size_t refusal_len)
{
    const sf_conn_proto *proto = service->proto;
    sf_conn *c = calloc(1, sizeof *c);
    if (!c) {
        close(fd);
        return NULL;
    }
    c->srv = s;
    c->fd = fd;
    c->proto = proto;
    c->proto_ctx = service->ctx;
    c->last_activity_ms = c->last_read_ms = sf_loop_now_ms(s->loop);
    record_peer(c, sockaddr);
    c->proxied = sf_trusted_proxy(&s->cfg, c->addr, c->addr_len);
    int port = s->binary.service.proto && proto == s->binary.service.proto ? SF_PROXY_ON_BINARY
                                                                           : SF_PROXY_ON_HTTP;
    if (c->proxied && (s->cfg.proxy_protocol & port) && !refusal) {
        c->awaiting_proxy_header = 1;
        c->request_started_ms = c->last_activity_ms; /* a header that never comes times out */
    }
    int one = 1;
    setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    if (refusal) {
        sfp_put_bytes(&c->out, refusal, refusal_len);
        c->close_after_write = 1;
    } else if (proto->init(c) != 0) {
        free(c);
        close(fd);
        return NULL;
    }
    if (sf_loop_watch(s->loop, fd, SF_READABLE | SF_WRITABLE, on_event, c) != 0) {
        if (!refusal)
            proto->free(c);
        sfp_buf_free(&c->out);
        free(c);
        close(fd);
        return NULL;
    }
    link_conn(s, c, !refusal);
    return c;
}

void sf_conn_free(sf_conn *c)
{
    sf_server *s = c->srv;
    if (c->fd >= 0) {
        sf_loop_unwatch(s->loop, c->fd);
        close(c->fd);
    }
    if (s->sweep_next == c)
        s->sweep_next = c->next;
    if (c->prev)
        c->prev->next = c->next;
    else
        s->conns = c->next;
    if (c->next)
        c->next->prev = c->prev;
    s->metrics.connections_open--;
    sf_conn_client_end(c);
    if (c->counted) {
        if (!c->proxied)
            s->ip_counts[ip_slot(c)]--;
        s->n_counted--;
        if (c->proto)
            c->proto->free(c);
    }
    if (c->parked) { /* not in the pool: nothing else will call it */
        sf_job *j = c->parked;
        c->parked = c->job = NULL;
        j->owner = NULL;
        j->done(j);
    }
    if (c->job)
        c->job->owner = NULL; /* its reply is dropped when it comes back */
    free(c->next_ctx);
    sfp_buf_free(&c->in);
    sfp_buf_free(&c->out);
    free(c);
}

/* Room for at least extra more bytes at the end of b. */
static int reserve(sfp_buf *b, size_t extra)
{
    if (b->cap - b->len >= extra)
        return 0;
    size_t cap = b->cap ? b->cap : 4096;
    while (cap - b->len < extra)
        cap *= 2;
    unsigned char *d = realloc(b->data, cap);
    if (!d)
        return -1;
    b->data = d;
    b->cap = cap;
    return 0;
}

/* Read what is available. -1: the connection failed. */
static int conn_read(sf_conn *c)
{
    /* Drop consumed input so the buffer only holds what the protocol has not
     * parsed yet (a partial frame or a request after a paused one). */
    if (c->in_off == c->in.len) {
        c->in.len = c->in_off = 0;
    } else if (c->in_off > READ_CHUNK) {
        memmove(c->in.data, c->in.data + c->in_off, c->in.len - c->in_off);
        c->in.len -= c->in_off;
        c->in_off = 0;
    }
    if (reserve(&c->in, READ_CHUNK) != 0)
        return -1;
    ssize_t n = read(c->fd, c->in.data + c->in.len, c->in.cap - c->in.len);
    if (n > 0) {
        c->in.len += (size_t)n;
        c->last_activity_ms = c->last_read_ms = sf_loop_now_ms(c->srv->loop);
        return 0;
    }
    if (n == 0) {
        c->peer_eof = 1;
        return 0;
    }
    return errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR ? 0 : -1;
}

/* After the reply: stop sending, then read and discard until the client
 * closes too (or the sweep gives up), so a refused upload doesn't turn our
 * FIN into a reset that destroys the reply in flight. */
static void start_lingering(sf_conn *c)
{
    shutdown(c->fd, SHUT_WR);
    c->lingering = 1;
    c->last_activity_ms = sf_loop_now_ms(c->srv->loop);
}

/* Write queued output. Returns 0 if the connection was freed. */
static int conn_write(sf_conn *c)
{
    while (sf_conn_pending(c) > 0) {
        ssize_t n = send(c->fd, c->out.data + c->out_off, sf_conn_pending(c), MSG_NOSIGNAL);
        if (n < 0) {
            if (errno == EAGAIN || errno == EWOULDBLOCK)
                break;
            if (errno == EINTR)
                continue;
            sf_conn_free(c);
            return 0;
        }
        c->out_off += (size_t)n;
        c->srv->metrics.bytes_sent += (uint64_t)n;
        c->last_activity_ms = sf_loop_now_ms(c->srv->loop);
    }
    if (sf_conn_pending(c) == 0) {
        c->out.len = c->out_off = 0;
        if (c->out.cap > (1u << 20)) { /* don't keep a big reply's buffer */
            sfp_buf_free(&c->out);
            c->out = (sfp_buf){0};
        }
        if (c->close_after_write && !c->lingering && !c->job)
            start_lingering(c);
    }
    return 1;
}

/* The socket is read for the protocol: no output backlog, not closing, more
 * may come, nothing computing, nothing held (lingering reads apart). */
static int reads_input(const sf_conn *c)
{
    return !c->read_paused && !c->close_after_write && !c->peer_eof && !c->job && !c->input_held;
}

static void update_events(sf_conn *c)
{
    unsigned mask = 0;
    if (c->lingering || reads_input(c))
        mask |= SF_READABLE;
    if (sf_conn_pending(c) > 0)
        mask |= SF_WRITABLE;
    sf_loop_set_mask(c->srv->loop, c->fd, mask);
}

/* An upgrade (HTTP → WebSocket): the rest of the input belongs to the new
 * protocol. -1 if it could not start (the connection must be freed). */
static int switch_proto(sf_conn *c)
{
    c->proto->free(c);
    c->session = NULL;
    c->proto = c->next_proto;
    c->next_proto = NULL;
    if (c->proto->init(c) != 0) {
        c->proto = NULL; /* nothing of the new protocol to free */
        return -1;
    }
    return 0;
}

/* The protocol consumes input. A progress of c asked for meanwhile (the
 * protocol pushing to many connections, c among them) does nothing: what
 * it queued is written when the feed returns (conn_progress goes on). */
/* A PROXY protocol header in front of the protocol's bytes: the client's
 * address replaces the proxy's, and the connection counts as that client's
 * (as if it had come directly). 1 once it is read, 0 while incomplete, -1
 * when the connection is to close (no valid header, or the client over its
 * limit: answered in the protocol). */
static int read_proxy_header(sf_conn *c)
{
    sf_proxy_header h;
    const char *why;
    if (c->in.len <= c->in_off)
        return 0; /* nothing read yet (the buffer may not exist) */
    int r = sf_proxy_header_parse(c->in.data + c->in_off, c->in.len - c->in_off, &h, &why);
    if (r <= 0) {
        if (r < 0)
            c->close_after_write = 1; /* nothing the peer sent can be trusted */
        return r;
    }
    c->in_off += h.size;
    c->awaiting_proxy_header = 0;
    c->request_started_ms = 0;
    if (h.local)
        return 1; /* the balancer's own connection (a health check): still the proxy */
    memcpy(c->addr, h.addr, (size_t)h.addr_len);
    c->addr_len = h.addr_len;
    inet_ntop(h.addr_len == 16 ? AF_INET6 : AF_INET, h.addr, c->peer, sizeof c->peer);
    unsigned slot = ip_slot(c);
    if (c->srv->ip_counts[slot] >= (unsigned)c->srv->cfg.max_connections_per_ip) {
        c->proto->refuse(429, "too many connections from this address", &c->out);
        c->close_after_write = 1;
        return -1;
    }
    c->srv->ip_counts[slot]++;
    c->proxied = 0; /* a direct client now: counted, limited and logged as one */
    return 1;
}

static void feed(sf_conn *c)
{
    if (c->awaiting_proxy_header && read_proxy_header(c) <= 0)
        return;
    c->feeding = 1;
    c->proto->feed(c);
    c->feeding = 0;
}

static int drained(const sf_conn *c)
{
    return sf_conn_pending(c) < c->srv->cfg.max_output_bytes / 2;
}

void sf_conn_job_resume_when_drained(sf_conn *c, struct sf_pool *pool, sf_job *j)
{
    j->owner = c;
    c->job = j;
    if (drained(c)) {
        sf_pool_submit(pool, j);
        return;
    }
    c->parked = j;
    c->parked_pool = pool;
}

/* Let the protocol consume input, write, and resume a paused reader once
 * its replies have drained. Returns 0 if the connection was freed. */
static int conn_progress(sf_conn *c)
{
    for (;;) {
        if (!c->close_after_write && c->counted && !c->job)
            feed(c);
        if (c->next_proto) {
            if (switch_proto(c) != 0) {
                sf_conn_free(c);
                return 0;
            }
            continue;
        }
        if (c->peer_eof && !c->close_after_write && !c->job && !c->input_held)
            c->close_after_write = 1; /* answer what was asked, then close */
        size_t queued = sf_conn_pending(c);
        if (!conn_write(c))
            return 0;
        if (c->parked && drained(c)) { /* the next part of a streamed reply */
            sf_job *j = c->parked;
            c->parked = NULL;
            sf_pool_submit(c->parked_pool, j);
        }
        if (queued && !sf_conn_pending(c) && !c->close_after_write && !c->read_paused && !c->job) {
            /* Drained: a protocol that pushes (WebSocket) may have more. */
            feed(c);
            if (sf_conn_pending(c) && !conn_write(c))
                return 0;
        }
        if (c->read_paused && !c->close_after_write &&
            sf_conn_pending(c) < c->srv->cfg.max_output_bytes / 2) {
            c->read_paused = 0;
            if (c->in_off < c->in.len)
                continue; /* pipelined requests wait in the input buffer */
        }
        break;
    }
    if (c->lingering && sf_conn_pending(c) == 0 && c->peer_eof) {
        sf_conn_free(c);
        return 0;
    }
    update_events(c);
    return 1;
}

static void on_event(sf_loop *loop, int fd, void *ctx, unsigned events)
{
    (void)loop;
    (void)fd;
    sf_conn *c = ctx;
    if (events & SF_READABLE) {
        if (c->lingering) {
            char sink[4096];
            ssize_t n;
            while ((n = read(c->fd, sink, sizeof sink)) > 0)
                ;
            if (n == 0 || (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)) {
                sf_conn_free(c);
                return;
            }
        } else if (reads_input(c)) {
            if (conn_read(c) != 0) {
                sf_conn_free(c);
                return;
            }
        }
    }
    conn_progress(c);
}

/* The sweep (server.c) calls this after a protocol timeout reply. */
int sf_conn_progress(sf_conn *c)
{
    if (c->fd < 0)
        return 1; /* detached: sf_conn_pump does the feeding and writing */
    if (c->feeding)
        return 1; /* inside its own feed: written when that returns */
    return conn_progress(c);
}

sf_conn *sf_conn_new_detached(sf_server *s, const sf_service *service)
{
    const sf_conn_proto *proto = service->proto;
    sf_conn *c = calloc(1, sizeof *c);
    if (!c)
        return NULL;
    c->srv = s;
    c->fd = -1;
    c->proto = proto;
    c->proto_ctx = service->ctx;
    c->last_activity_ms = c->last_read_ms = sf_loop_now_ms(s->loop);
    static const unsigned char loopback[4] = {127, 0, 0, 1};
    memcpy(c->addr, loopback, 4);
    c->addr_len = 4;
    strcpy(c->peer, "127.0.0.1");
    if (proto->init(c) != 0) {
        free(c);
        return NULL;
    }
    link_conn(s, c, 1);
    return c;
}

/* Like conn_write, into a buffer that stands for the socket. */
static void pump_write(sf_conn *c, sfp_buf *written)
{
    if (written && sf_conn_pending(c))
        sfp_put_bytes(written, c->out.data + c->out_off, sf_conn_pending(c));
    c->srv->metrics.bytes_sent += sf_conn_pending(c);
    c->out.len = c->out_off = 0;
}

int sf_conn_pump(sf_conn *c, const void *data, size_t len, sfp_buf *written)
{
    if (c->close_after_write || !c->proto)
        return 0;
    if (len) {
        if (c->in_off == c->in.len)
            c->in.len = c->in_off = 0;
        sfp_put_bytes(&c->in, data, len);
        if (c->in.failed)
            return 0;
    }
    /* The conn_progress loop, with a client that reads every reply at once;
     * bounded, since a protocol that keeps pushing would never let it end. */
    for (int round = 0; round < 1024 && !c->close_after_write; round++) {
        size_t before = c->in_off;
        c->proto->feed(c);
        if (c->srv->pool)
            sf_pool_deliver(c->srv->pool); /* jobs' replies (no loop to wait for) */
        if (c->next_proto) {
            if (switch_proto(c) != 0)
                return 0;
            continue;
        }
        size_t queued = sf_conn_pending(c);
        pump_write(c, written);
        c->read_paused = 0;
        if (!queued && c->in_off == before)
            break; /* nothing consumed, nothing said */
    }
    pump_write(c, written);
    return !c->close_after_write;
}
