/* The compute pool: jobs run concurrently on the threads, each with its own
 * codec slot; every done() comes back once, on the loop thread; with 0
 * threads run() happens in submit and done() still later from the loop;
 * freeing the pool finishes every queued job first. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <pthread.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <time.h>

#include "compute_pool.h"

typedef struct test_job {
    sf_job job;
    int runs, dones, slot;
    pthread_t ran_on;
} test_job;

static atomic_int running, most_running;
static int n_done, n_expected, done_in_submit, submitting;
static pthread_t loop_thread;
static sf_loop *loop;

/* The pool's thread-start callback records each thread's slot here. */
static _Thread_local int thread_slot;
static void set_slot(int slot) { thread_slot = slot; }

static void nap_us(long us)
{
    struct timespec ts = {0, us * 1000};
    nanosleep(&ts, NULL);
}

static void run(sf_job *j)
{
    test_job *t = (test_job *)j;
    int now = atomic_fetch_add(&running, 1) + 1;
    for (int m = atomic_load(&most_running); now > m && !atomic_compare_exchange_weak(&most_running, &m, now);)
        ;
    t->runs++;
    t->slot = thread_slot;
    t->ran_on = pthread_self();
    nap_us(300);
    atomic_fetch_sub(&running, 1);
}

static void done(sf_job *j)
{
    test_job *t = (test_job *)j;
    assert_true(pthread_equal(pthread_self(), loop_thread));
    done_in_submit |= submitting;
    t->dones++;
    if (++n_done == n_expected && loop)
        sf_loop_stop(loop);
}

static void give_up(sf_loop *l, void *ctx)
{
    (void)ctx;
    sf_loop_stop(l); /* a lost job: the counts below fail */
}

static test_job *jobs_new(int n)
{
    test_job *t = calloc((size_t)n, sizeof *t);
    for (int i = 0; i < n; i++)
        t[i].job = (sf_job){.run = run, .done = done};
    n_done = done_in_submit = 0;
    n_expected = n;
    atomic_store(&most_running, 0);
    return t;
}

static void submit_all(sf_pool *p, test_job *t, int n)
{
    submitting = 1;
    for (int i = 0; i < n; i++)
        sf_pool_submit(p, &t[i].job);
    submitting = 0;
}

static void test_threads_run_concurrently(void **state)
{
    (void)state;
    loop_thread = pthread_self();
    loop = sf_loop_new(1024);
    sf_loop_every(loop, 20000, give_up, NULL);
    sf_pool *p = sf_pool_new(loop, 3, set_slot, NULL);
    assert_non_null(p);
    enum { N = 300 };
    test_job *t = jobs_new(N);
    submit_all(p, t, N);
    assert_int_equal(sf_pool_in_flight(p), N);
    sf_loop_run(loop);
    assert_int_equal(n_done, N);
    assert_int_equal(sf_pool_in_flight(p), 0);
    int used[4] = {0};
    for (int i = 0; i < N; i++) {
        assert_int_equal(t[i].runs, 1);
        assert_int_equal(t[i].dones, 1);
        assert_true(t[i].slot >= 1 && t[i].slot <= 3);
        assert_false(pthread_equal(t[i].ran_on, loop_thread));
        used[t[i].slot] = 1;
    }
    print_message("  at most %d jobs at once; slots 1-3 used: %d %d %d\n",
                  atomic_load(&most_running), used[1], used[2], used[3]);
    assert_true(atomic_load(&most_running) >= 2);
    sf_pool_free(p);
    sf_loop_free(loop);
    loop = NULL;
    free(t);
}

static void test_no_threads_runs_inline(void **state)
{
    (void)state;
    loop_thread = pthread_self();
    loop = sf_loop_new(1024);
    sf_loop_every(loop, 20000, give_up, NULL);
    sf_pool *p = sf_pool_new(loop, 0, set_slot, NULL);
    assert_non_null(p);
    test_job *t = jobs_new(5);
    submit_all(p, t, 5);
    for (int i = 0; i < 5; i++) {
        assert_int_equal(t[i].runs, 1); /* ran inside submit */
        assert_int_equal(t[i].dones, 0); /* but is answered from the loop */
        assert_int_equal(t[i].slot, 0);
    }
    sf_loop_run(loop);
    assert_int_equal(n_done, 5);
    assert_false(done_in_submit);
    sf_pool_free(p);
    sf_loop_free(loop);
    loop = NULL;
    free(t);
}

static void test_free_drains_queued_jobs(void **state)
{
    (void)state;
    loop_thread = pthread_self();
    sf_loop *l = sf_loop_new(1024);
    sf_pool *p = sf_pool_new(l, 2, set_slot, NULL);
    enum { N = 60 };
    test_job *t = jobs_new(N);
    submit_all(p, t, N);
    sf_pool_free(p); /* without running the loop */
    for (int i = 0; i < N; i++) {
        assert_int_equal(t[i].runs, 1);
        assert_int_equal(t[i].dones, 1);
    }
    sf_pool_free(NULL);
    sf_loop_free(l);
    free(t);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_threads_run_concurrently),
        cmocka_unit_test(test_no_threads_runs_inline),
        cmocka_unit_test(test_free_drains_queued_jobs),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
