/* A small pool of compute threads beside the event loop: the loop hands a
 * job over (posing and mesh encoding, milliseconds of CPU), a thread runs
 * it, and the job comes back to the loop thread through an eventfd, where
 * its reply is queued. The loop never blocks on a job, and all connection
 * state stays on the loop thread: a job carries its own copy of the input
 * and its own output. */
#ifndef SF_COMPUTE_POOL_H
#define SF_COMPUTE_POOL_H

#include "event_loop.h"
#include "sf_error.h"

typedef struct sf_job sf_job;

/* Embedded in a bigger struct that holds the job's input and output. */
struct sf_job {
    void (*run)(sf_job *j);  /* on a compute thread (or the loop thread, with 0 threads) */
    void (*done)(sf_job *j); /* back on the loop thread, always after run; it frees the job */
    void *owner;             /* e.g. the connection; its owner sets it NULL when it goes away */
    sf_job *next;
};

typedef struct sf_pool sf_pool;

/* n_threads compute threads; thread i (from 1) calls thread_start(i) (if
 * given) before its first job, e.g. to pick its own encoders. 0 threads:
 * run() happens inside sf_pool_submit, on the loop thread, and done() still
 * comes later from the loop. NULL on failure. */
sf_pool *sf_pool_new(sf_loop *loop, int n_threads, void (*thread_start)(int slot), sf_error *err);

/* Queue j (loop thread only). */
void sf_pool_submit(sf_pool *p, sf_job *j);

/* Call done() of the jobs finished so far, now (loop thread). For the fuzz
 * targets' socketless connections, which have no loop running. */
void sf_pool_deliver(sf_pool *p);

/* Jobs submitted and not yet done. */
int sf_pool_in_flight(const sf_pool *p);

/* Finish every queued job, join the threads, call the outstanding done()s
 * on this (the loop) thread (a job they submit now runs at once), and
 * free. NULL is fine. */
void sf_pool_free(sf_pool *p);

#endif
