#include "compute_pool.h"

#include <errno.h>
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/eventfd.h>
#include <unistd.h>

/* A FIFO of jobs linked through next. */
typedef struct job_list {
    sf_job *head, *tail;
} job_list;

static void push(job_list *l, sf_job *j)
{
    j->next = NULL;
    if (l->tail)
        l->tail->next = j;
    else
        l->head = j;
    l->tail = j;
}

static sf_job *pop(job_list *l)
{
    sf_job *j = l->head;
    if (j && !(l->head = j->next))
        l->tail = NULL;
    return j;
}

typedef struct worker {
    sf_pool *pool;
    int slot;
    void (*start)(int slot);
    pthread_t thread;
} worker;

struct sf_pool {
    sf_loop *loop;
    int efd;                 /* counts finished jobs: wakes the loop */
    pthread_mutex_t lock;
    pthread_cond_t wake;     /* a job was queued, or stopping */
    job_list queued, finished;
    int stopping;
    int in_flight;           /* loop thread only */
    int n_threads;
    worker *workers;
};

static void finish(sf_pool *p, sf_job *j)
{
    pthread_mutex_lock(&p->lock);
    push(&p->finished, j);
    pthread_mutex_unlock(&p->lock);
    uint64_t one = 1;
    (void)!write(p->efd, &one, sizeof one); /* a full counter still wakes the loop */
}

static void *work(void *arg)
{
    worker *w = arg;
    sf_pool *p = w->pool;
    if (w->start)
        w->start(w->slot);
    pthread_mutex_lock(&p->lock);
    for (;;) {
        sf_job *j = pop(&p->queued);
        if (!j) {
            if (p->stopping)
                break;
            pthread_cond_wait(&p->wake, &p->lock);
            continue;
        }
        pthread_mutex_unlock(&p->lock);
        j->run(j);
        finish(p, j);
        pthread_mutex_lock(&p->lock);
    }
    pthread_mutex_unlock(&p->lock);
    return NULL;
}

/* Hand the finished jobs back, in the order they finished. */
static void deliver(sf_pool *p)
{
    pthread_mutex_lock(&p->lock);
    job_list done = p->finished;
    p->finished = (job_list){0};
    pthread_mutex_unlock(&p->lock);
    for (sf_job *j; (j = pop(&done));) {
        p->in_flight--;
        j->done(j);
    }
}

static void on_finished(sf_loop *loop, int fd, void *ctx, unsigned events)
{
    (void)loop;
    (void)events;
    uint64_t n;
    (void)!read(fd, &n, sizeof n);
    deliver(ctx);
}

sf_pool *sf_pool_new(sf_loop *loop, int n_threads, void (*thread_start)(int slot), sf_error *err)
{
    sf_pool *p = calloc(1, sizeof *p);
    if (!p || (n_threads > 0 && !(p->workers = calloc((size_t)n_threads, sizeof *p->workers)))) {
        free(p);
        sf_fail(err, SF_ERR_NOMEM, "out of memory");
        return NULL;
    }
    p->loop = loop;
    pthread_mutex_init(&p->lock, NULL);
    pthread_cond_init(&p->wake, NULL);
    if ((p->efd = eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC)) < 0 ||
        sf_loop_watch(loop, p->efd, SF_READABLE, on_finished, p) != 0) {
        sf_fail(err, SF_ERR_IO, "compute pool: cannot create its eventfd: %s", strerror(errno));
        sf_pool_free(p);
        return NULL;
    }
    for (int i = 0; i < n_threads; i++) {
        p->workers[i] = (worker){.pool = p, .slot = i + 1, .start = thread_start};
        int rc = pthread_create(&p->workers[i].thread, NULL, work, &p->workers[i]);
        if (rc != 0) {
            sf_fail(err, SF_ERR_NOMEM, "compute pool: cannot start thread %d: %s", i + 1,
                    strerror(rc));
            sf_pool_free(p);
            return NULL;
        }
        p->n_threads++;
    }
    return p;
}

void sf_pool_submit(sf_pool *p, sf_job *j)
{
    p->in_flight++;
    if (p->n_threads == 0 || p->stopping) { /* stopping: a done() submitting the next step */
        j->run(j);
        finish(p, j);
        return;
    }
    pthread_mutex_lock(&p->lock);
    push(&p->queued, j);
    pthread_cond_signal(&p->wake);
    pthread_mutex_unlock(&p->lock);
}

int sf_pool_in_flight(const sf_pool *p) { return p->in_flight; }

void sf_pool_deliver(sf_pool *p)
{
    uint64_t n;
    (void)!read(p->efd, &n, sizeof n); /* nothing left for the loop to wake on */
    deliver(p);
}

void sf_pool_free(sf_pool *p)
{
    if (!p)
        return;
    pthread_mutex_lock(&p->lock);
    p->stopping = 1;
    pthread_cond_broadcast(&p->wake);
    pthread_mutex_unlock(&p->lock);
    for (int i = 0; i < p->n_threads; i++)
        pthread_join(p->workers[i].thread, NULL);
    while (p->in_flight > 0)
        deliver(p); /* the threads emptied the queue; done()s may have queued more */
    if (p->efd >= 0) {
        sf_loop_unwatch(p->loop, p->efd);
        close(p->efd);
    }
    pthread_cond_destroy(&p->wake);
    pthread_mutex_destroy(&p->lock);
    free(p->workers);
    free(p);
}
