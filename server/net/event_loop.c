#include "event_loop.h"

#include <errno.h>
#include <stdlib.h>
#include <sys/epoll.h>
#include <time.h>
#include <unistd.h>

#define MAX_TIMERS 8
#define MAX_EVENTS 256

typedef struct watch {
    sf_io_fn *fn;
    void *ctx;
    unsigned mask;
    int active;
} watch;

typedef struct timer {
    sf_timer_fn *fn;
    void *ctx;
    unsigned period_ms;
    uint64_t due_ms;
} timer;

struct sf_loop {
    int epfd, max_fds, stop;
    watch *watches;
    timer timers[MAX_TIMERS];
    int n_timers;
    uint64_t now_ms;
    sf_timer_fn *before_sleep;
    void *before_sleep_ctx;
};

double sf_monotonic_seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}

static uint64_t monotonic_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000u + (uint64_t)ts.tv_nsec / 1000000u;
}

sf_loop *sf_loop_new(int max_fds)
{
    sf_loop *l = calloc(1, sizeof *l);
    if (!l)
        return NULL;
    l->epfd = epoll_create1(EPOLL_CLOEXEC);
    l->watches = calloc((size_t)max_fds, sizeof *l->watches);
    if (l->epfd < 0 || !l->watches) {
        if (l->epfd >= 0)
            close(l->epfd);
        free(l->watches);
        free(l);
        return NULL;
    }
    l->max_fds = max_fds;
    l->now_ms = monotonic_ms();
    return l;
}

void sf_loop_free(sf_loop *l)
{
    if (!l)
        return;
    close(l->epfd);
    free(l->watches);
    free(l);
}

static uint32_t epoll_mask(unsigned mask)
{
    return (mask & SF_READABLE ? EPOLLIN | EPOLLRDHUP : 0u) | (mask & SF_WRITABLE ? EPOLLOUT : 0u);
}

int sf_loop_watch(sf_loop *l, int fd, unsigned mask, sf_io_fn *fn, void *ctx)
{
    if (fd < 0 || fd >= l->max_fds)
        return -1;
    watch *w = &l->watches[fd];
    struct epoll_event ev = {.events = epoll_mask(mask), .data.fd = fd};
    if (epoll_ctl(l->epfd, w->active ? EPOLL_CTL_MOD : EPOLL_CTL_ADD, fd, &ev) != 0)
        return -1;
    *w = (watch){.fn = fn, .ctx = ctx, .mask = mask, .active = 1};
    return 0;
}

int sf_loop_set_mask(sf_loop *l, int fd, unsigned mask)
{
    if (fd < 0 || fd >= l->max_fds || !l->watches[fd].active)
        return -1;
    watch *w = &l->watches[fd];
    if (w->mask == mask)
        return 0;
    struct epoll_event ev = {.events = epoll_mask(mask), .data.fd = fd};
    if (epoll_ctl(l->epfd, EPOLL_CTL_MOD, fd, &ev) != 0)
        return -1;
    w->mask = mask;
    return 0;
}

void sf_loop_unwatch(sf_loop *l, int fd)
{
    if (fd < 0 || fd >= l->max_fds || !l->watches[fd].active)
        return;
    epoll_ctl(l->epfd, EPOLL_CTL_DEL, fd, NULL);
    l->watches[fd] = (watch){0};
}

int sf_loop_every(sf_loop *l, unsigned period_ms, sf_timer_fn *fn, void *ctx)
{
    if (l->n_timers == MAX_TIMERS || period_ms == 0)
        return -1;
    l->timers[l->n_timers++] =
        (timer){.fn = fn, .ctx = ctx, .period_ms = period_ms, .due_ms = monotonic_ms() + period_ms};
    return 0;
}

void sf_loop_stop(sf_loop *l) { l->stop = 1; }

uint64_t sf_loop_now_ms(const sf_loop *l) { return l->now_ms; }

static int next_timeout_ms(const sf_loop *l)
{
    int wait = -1;
    for (int i = 0; i < l->n_timers; i++) {
        uint64_t due = l->timers[i].due_ms;
        int t = due > l->now_ms ? (int)(due - l->now_ms) : 0;
        if (wait < 0 || t < wait)
            wait = t;
    }
    return wait;
}

int sf_loop_before_sleep(sf_loop *l, sf_timer_fn *fn, void *ctx)
{
    if (l->before_sleep && (l->before_sleep != fn || l->before_sleep_ctx != ctx))
        return -1;
    l->before_sleep = fn;
    l->before_sleep_ctx = ctx;
    return 0;
}

void sf_loop_run(sf_loop *l)
{
    struct epoll_event events[MAX_EVENTS];
    l->stop = 0;
    while (!l->stop) {
        if (l->before_sleep)
            l->before_sleep(l, l->before_sleep_ctx);
        int n = epoll_wait(l->epfd, events, MAX_EVENTS, next_timeout_ms(l));
        l->now_ms = monotonic_ms();
        if (n < 0 && errno != EINTR)
            break;
        for (int i = 0; i < n; i++) {
            int fd = events[i].data.fd;
            /* An earlier handler in this batch may have closed fd. */
            watch *w = &l->watches[fd];
            if (!w->active)
                continue;
            unsigned ev = 0;
            if (events[i].events & (EPOLLIN | EPOLLRDHUP | EPOLLHUP | EPOLLERR))
                ev |= SF_READABLE;
            if (events[i].events & EPOLLOUT)
                ev |= SF_WRITABLE;
            ev &= w->mask | SF_READABLE;
            if (ev)
                w->fn(l, fd, w->ctx, ev);
        }
        for (int i = 0; i < l->n_timers; i++) {
            timer *t = &l->timers[i];
            if (t->due_ms <= l->now_ms) {
                t->due_ms = l->now_ms + t->period_ms;
                t->fn(l, t->ctx);
            }
        }
    }
}
