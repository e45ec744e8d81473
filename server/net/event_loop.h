/* A small epoll event loop in the spirit of redis' ae.c: one handler per
 * file descriptor, a handful of periodic timers, and a cached monotonic
 * clock. Single-threaded; handlers may add and remove watches freely. */
#ifndef SF_EVENT_LOOP_H
#define SF_EVENT_LOOP_H

#include <stdint.h>

#define SF_READABLE 1u
#define SF_WRITABLE 2u

typedef struct sf_loop sf_loop;

/* events: SF_READABLE and/or SF_WRITABLE (errors and hang-ups are reported
 * as readable, so the next read sees them). */
typedef void sf_io_fn(sf_loop *loop, int fd, void *ctx, unsigned events);
typedef void sf_timer_fn(sf_loop *loop, void *ctx);

/* fds up to max_fds-1 can be watched. NULL if epoll can't be created. */
sf_loop *sf_loop_new(int max_fds);
void sf_loop_free(sf_loop *loop);

/* Watch fd for the events in mask (replacing any earlier watch of fd);
 * mask 0 keeps the handler but waits for nothing. -1 on failure. */
int sf_loop_watch(sf_loop *loop, int fd, unsigned mask, sf_io_fn *fn, void *ctx);
/* Change only the mask of a watched fd (cheap when unchanged). */
int sf_loop_set_mask(sf_loop *loop, int fd, unsigned mask);
void sf_loop_unwatch(sf_loop *loop, int fd);

/* Call fn every period_ms (at most 8 timers). -1 when full. */
int sf_loop_every(sf_loop *loop, unsigned period_ms, sf_timer_fn *fn, void *ctx);

/* Call fn once per loop iteration, after the events and timers of the
 * iteration and before the loop waits again (redis' beforeSleep): work
 * that should happen once for a whole batch of events. One hook per loop:
 * -1 if another is set. */
int sf_loop_before_sleep(sf_loop *loop, sf_timer_fn *fn, void *ctx);

/* Run until sf_loop_stop. */
void sf_loop_run(sf_loop *loop);
void sf_loop_stop(sf_loop *loop);

/* Monotonic milliseconds, refreshed once per loop iteration. */
uint64_t sf_loop_now_ms(const sf_loop *loop);
/* Monotonic seconds, read now (for latency measurements). */
double sf_monotonic_seconds(void);

#endif
