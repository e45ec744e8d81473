/* Sockets: numeric addresses, connect with a deadline, and send/receive
 * bounded by poll. The descriptor stays blocking; every wait goes through
 * poll with the time left, so no call outlives the client's timeout. Host
 * names are looked up only by sfc_resolve, which tools call before they
 * connect (a lookup has no deadline). */
#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <stdio.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "sfc_internal.h"

int64_t sfc_now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000 + ts.tv_nsec / 1000000;
}

sfc_code sfc_parse_address(const char *addr, int port, struct sockaddr_storage *sa,
                           socklen_t *sa_len, char host[72], sfc_error *err)
{
    if (!addr)
        return sfc_fail(err, SFC_ERR_INVALID, "no address given");
    if (port < 1 || port > 65535)
        return sfc_fail(err, SFC_ERR_INVALID, "port %d out of range (1-65535)", port);
    char buf[INET6_ADDRSTRLEN + 2];
    size_t n = strlen(addr);
    if (n >= 2 && addr[0] == '[' && addr[n - 1] == ']') {
        addr++;
        n -= 2;
    }
    if (n == 0 || n >= sizeof buf)
        return sfc_fail(err, SFC_ERR_INVALID, "'%.80s' is not a numeric IPv4 or IPv6 address",
                        addr);
    memcpy(buf, addr, n);
    buf[n] = '\0';
    memset(sa, 0, sizeof *sa);
    struct sockaddr_in *v4 = (struct sockaddr_in *)sa;
    struct sockaddr_in6 *v6 = (struct sockaddr_in6 *)sa;
    if (inet_pton(AF_INET, buf, &v4->sin_addr) == 1) {
        v4->sin_family = AF_INET;
        v4->sin_port = htons((uint16_t)port);
        *sa_len = sizeof *v4;
        snprintf(host, 72, "%s:%d", buf, port);
    } else if (inet_pton(AF_INET6, buf, &v6->sin6_addr) == 1) {
        v6->sin6_family = AF_INET6;
        v6->sin6_port = htons((uint16_t)port);
        *sa_len = sizeof *v6;
        snprintf(host, 72, "[%s]:%d", buf, port);
    } else {
        return sfc_fail(err, SFC_ERR_INVALID,
                        "'%.80s' is not a numeric IPv4 or IPv6 address (no DNS lookups)", buf);
    }
    return SFC_OK;
}

int sfc_resolve(const char *name, char addrs[][SFC_ADDR_MAX], int max, sfc_error *err)
{
    if (!name || !*name)
        return sfc_fail(err, SFC_ERR_INVALID, "no address given"), -1;
    if (max < 1)
        return sfc_fail(err, SFC_ERR_INVALID, "no room for an address"), -1;
    /* A numeric address (IPv6 perhaps in brackets) is itself: no lookup. */
    size_t n = strlen(name);
    const char *bare = name;
    if (n >= 2 && name[0] == '[' && name[n - 1] == ']')
        bare = name + 1, n -= 2;
    unsigned char scratch[sizeof(struct in6_addr)];
    if (n < SFC_ADDR_MAX) {
        char buf[SFC_ADDR_MAX];
        memcpy(buf, bare, n);
        buf[n] = '\0';
        if (inet_pton(AF_INET, buf, scratch) == 1 || inet_pton(AF_INET6, buf, scratch) == 1) {
            memcpy(addrs[0], buf, n + 1);
            return 1;
        }
    }
    /* No AI_ADDRCONFIG: it drops "localhost" on a host with only loopback
     * interfaces; an address family the host lacks fails its connect at once. */
    struct addrinfo hints = {.ai_family = AF_UNSPEC, .ai_socktype = SOCK_STREAM};
    struct addrinfo *res;
    int rc = getaddrinfo(name, NULL, &hints, &res);
    if (rc != 0)
        return sfc_fail(err, SFC_ERR_CONNECT, "cannot resolve '%.80s': %s", name,
                        rc == EAI_SYSTEM ? strerror(errno) : gai_strerror(rc)), -1;
    int count = 0;
    for (const struct addrinfo *ai = res; ai && count < max; ai = ai->ai_next) {
        const void *a = ai->ai_family == AF_INET
                            ? (const void *)&((const struct sockaddr_in *)ai->ai_addr)->sin_addr
                        : ai->ai_family == AF_INET6
                            ? (const void *)&((const struct sockaddr_in6 *)ai->ai_addr)->sin6_addr
                            : NULL;
        if (!a || !inet_ntop(ai->ai_family, a, addrs[count], SFC_ADDR_MAX))
            continue;
        int seen = 0;
        for (int i = 0; i < count && !seen; i++)
            seen = strcmp(addrs[i], addrs[count]) == 0;
        count += !seen;
    }
    freeaddrinfo(res);
    if (!count)
        return sfc_fail(err, SFC_ERR_CONNECT, "'%.80s' has no IPv4 or IPv6 address", name), -1;
    return count;
}

int sfc_is_loopback(const struct sockaddr_storage *sa)
{
    if (sa->ss_family == AF_INET) {
        const struct sockaddr_in *v4 = (const struct sockaddr_in *)sa;
        return (ntohl(v4->sin_addr.s_addr) >> 24) == 127;
    }
    if (sa->ss_family == AF_INET6) {
        const struct sockaddr_in6 *v6 = (const struct sockaddr_in6 *)sa;
        static const unsigned char loop[16] = {[15] = 1};
        static const unsigned char mapped[12] = {[10] = 0xff, [11] = 0xff};
        if (memcmp(v6->sin6_addr.s6_addr, loop, 16) == 0)
            return 1;
        return memcmp(v6->sin6_addr.s6_addr, mapped, 12) == 0 && v6->sin6_addr.s6_addr[12] == 127;
    }
    return 0;
}

/* Wait for events on c->fd until deadline. */
static sfc_code wait_fd(sfc_client *c, short events, int64_t deadline, const char *what,
                        sfc_error *err)
{
    for (;;) {
        int64_t left = deadline - sfc_now_ms();
        /* Past the deadline, one look without waiting: what has already
         * arrived is not a timeout (a zero timeout means "only that"). */
        struct pollfd p = {.fd = c->fd, .events = events};
        int r = poll(&p, 1, left <= 0 ? 0 : left > 1000000 ? 1000000 : (int)left);
        if (r > 0)
            return SFC_OK; /* ready, or an error the next syscall reports */
        if (r < 0 && errno != EINTR)
            return sfc_fail(err, SFC_ERR_IO, "%s: poll: %s", what, strerror(errno));
        if (r == 0 && left <= 0)
            return sfc_fail(err, SFC_ERR_TIMEOUT, "%s: timed out after %d ms", what,
                            c->timeout_ms);
    }
}

sfc_code sfc_sock_connect(sfc_client *c, int64_t deadline, sfc_error *err)
{
    sfc_sock_close(c);
    int fd = socket(c->addr.ss_family, SOCK_STREAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
    if (fd < 0)
        return sfc_fail(err, SFC_ERR_CONNECT, "socket: %s", strerror(errno));
    c->fd = fd;
    c->reused = 0;
    sfc_code rc = SFC_OK;
    if (connect(fd, (struct sockaddr *)&c->addr, c->addr_len) != 0) {
        if (errno != EINPROGRESS) {
            rc = sfc_fail(err, SFC_ERR_CONNECT, "connect to %s: %s", c->host, strerror(errno));
            goto fail;
        }
        if ((rc = wait_fd(c, POLLOUT, deadline, "connect", err)) != SFC_OK)
            goto fail;
        int soerr = 0;
        socklen_t len = sizeof soerr;
        if (getsockopt(fd, SOL_SOCKET, SO_ERROR, &soerr, &len) != 0)
            soerr = errno;
        if (soerr != 0) {
            rc = sfc_fail(err, SFC_ERR_CONNECT, "connect to %s: %s", c->host, strerror(soerr));
            goto fail;
        }
    }
    int one = 1;
    setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    int fl = fcntl(fd, F_GETFL);
    if (fl < 0 || fcntl(fd, F_SETFL, fl & ~O_NONBLOCK) != 0) {
        rc = sfc_fail(err, SFC_ERR_CONNECT, "fcntl: %s", strerror(errno));
        goto fail;
    }
    return SFC_OK;
fail:
    sfc_sock_close(c);
    return rc;
}

void sfc_sock_close(sfc_client *c)
{
    if (c->fd >= 0)
        close(c->fd);
    c->fd = -1;
    c->reused = 0;
}

sfc_code sfc_sock_send(sfc_client *c, const void *data, size_t n, int64_t deadline,
                       sfc_error *err)
{
    const unsigned char *p = data;
    while (n > 0) {
        sfc_code rc = wait_fd(c, POLLOUT, deadline, "send", err);
        if (rc != SFC_OK)
            return rc;
        ssize_t w = send(c->fd, p, n, MSG_NOSIGNAL | MSG_DONTWAIT);
        if (w < 0) {
            if (errno == EINTR || errno == EAGAIN || errno == EWOULDBLOCK)
                continue;
            return sfc_fail(err, SFC_ERR_IO, "send to %s: %s", c->host, strerror(errno));
        }
        p += w;
        n -= (size_t)w;
    }
    return SFC_OK;
}

sfc_code sfc_sock_recv(sfc_client *c, void *buf, size_t cap, size_t *got, int64_t deadline,
                       sfc_error *err)
{
    /* Bytes already here are taken without a poll first: a reader of many
     * sessions calls this once per socket per wakeup. */
    for (;;) {
        ssize_t r = recv(c->fd, buf, cap, MSG_DONTWAIT);
        if (r < 0) {
            if (errno == EINTR)
                continue;
            if (errno != EAGAIN && errno != EWOULDBLOCK)
                return sfc_fail(err, SFC_ERR_IO, "receive from %s: %s", c->host, strerror(errno));
            sfc_code rc = wait_fd(c, POLLIN, deadline, "receive", err);
            if (rc != SFC_OK)
                return rc;
            continue;
        }
        if (r > 0)
            c->got_reply_bytes = 1;
        *got = (size_t)r;
        return SFC_OK;
    }
}
