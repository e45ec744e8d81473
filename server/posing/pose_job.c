#include "pose_job.h"

#include <stdlib.h>

#include "server.h"

sf_pose_job *sf_pose_job_new(const sf_entry *e, void (*reply)(sf_pose_job *j, sf_conn *c))
{
    sf_pose_job *j = calloc(1, sizeof *j);
    if (j) {
        j->entry = e;
        j->reply = reply;
    }
    return j;
}

void sf_pose_job_free(sf_pose_job *j)
{
    if (!j)
        return;
    sf_pose_outcome_free(&j->outcome);
    sf_pose_json_free(&j->json);
    sf_frame_request_free(&j->frame);
    free(j);
}

/* On a compute thread: only the job's own data and the read-only model. */
static void run(sf_job *job)
{
    sf_pose_job *j = (sf_pose_job *)job;
    j->status = sf_pose_serve(j->entry, j->req, j->with_mesh, j->format, NULL, &j->outcome,
                              &j->err);
}

static void done(sf_job *job)
{
    sf_pose_job *j = (sf_pose_job *)job;
    sf_conn *c = job->owner;
    if (c) {
        c->job = NULL;
        if (j->status == 200)
            sf_metrics_stages(&c->srv->metrics, j->outcome.stage_seconds);
        j->reply(j, c);
    }
    sf_pose_job_free(j);
    if (c)
        sf_conn_progress(c); /* write the reply, then the pipelined requests */
}

void sf_pose_job_submit(sf_pose_job *j, sf_conn *c)
{
    j->job.run = run;
    j->job.done = done;
    j->job.owner = c;
    c->job = &j->job;
    c->request_started_ms = 0; /* received whole: no request timeout while it computes */
    sf_pool_submit(c->srv->pool, &j->job);
}
