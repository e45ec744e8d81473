#include "pose_job.h"

#include <stdlib.h>
#include <string.h>

#include "server.h"

sf_pose_job *sf_pose_job_new(const sf_entry *e, void (*reply)(sf_pose_job *j, sf_conn *c))
{
    sf_pose_job *j = calloc(1, sizeof *j);
    if (j) {
        j->entry = sf_entry_hold(e);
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
    sf_entry_release(j->entry);
    free(j);
}

/* On a compute thread: only the job's own data and the read-only model. */
static void run(sf_job *job)
{
    sf_pose_job *j = (sf_pose_job *)job;
    j->status = sf_pose_serve(j->entry, j->req, j->with_mesh, j->format, NULL, &j->outcome,
                              &j->err);
    if (j->status == 200 && j->rig && sf_pose_rig_weights(j->entry, &j->outcome, &j->err) != SF_OK)
        j->status = sf_status_of(j->err.code);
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

void sf_conn_job_submit_to(sf_conn *c, sf_pool *pool, sf_job *job)
{
    job->owner = c;
    c->job = job;
    c->request_started_ms = 0; /* received whole: no request timeout while it computes */
    sf_pool_submit(pool, job);
}

void sf_conn_job_submit(sf_conn *c, sf_job *job) { sf_conn_job_submit_to(c, c->srv->pool, job); }

void sf_pose_job_submit(sf_pose_job *j, sf_conn *c)
{
    j->job.run = run;
    j->job.done = done;
    sf_conn_job_submit(c, &j->job);
}

int sf_frame_pose_job(sfp_buf *b, const sfp_header *h, const sf_registry *r,
                      const char *default_id, size_t default_len, const void *payload, size_t n,
                      sf_pose_job **job)
{
    *job = NULL;
    uint32_t request_id = h->request_id;
    int rig = (h->flags & SFP_FLAG_RIG_WEIGHTS) != 0;
    sfp_pose_request m;
    sfp_status st = sfp_decode_pose_request_version(payload, n, h->version, &m);
    if (st != SFP_OK)
        return sf_frame_error(b, request_id, 400, "malformed pose request", sfp_status_message(st));
    const sf_entry *e = m.character.len ? sf_registry_find(r, m.character.s, m.character.len)
                                        : sf_registry_find(r, default_id, default_len);
    int status = 0;
    sf_error err = {0};
    sf_pose_job *j = NULL;
    if (!e)
        status = sf_frame_error(b, request_id, 404, "unknown character",
                             "GET /v1/characters lists the characters");
    else if (rig && m.mesh_format == SFP_MESH_WEIGHTS)
        status = sf_frame_error(b, request_id, 400, "bad pose request",
                                "the rig's weights come with mesh_format 0 to 3, not with morph "
                                "weights (4)");
    else if (!(j = sf_pose_job_new(e, NULL)))
        status = sf_frame_error(b, request_id, 503, "out of memory", "");
    else if (sf_frame_request_from(e, &m, &j->frame, &err) != SF_OK)
        status = sf_frame_error(b, request_id, sf_status_of(err.code), "bad pose request", err.message);
    if (status) {
        sf_pose_job_free(j);
    } else {
        j->req = &j->frame.req;
        j->with_mesh = sf_frame_mesh_format(&m, &j->format);
        j->rig = rig;
        if (rig && !j->with_mesh) /* the weights are fitted to the mesh: made, not sent */
            j->with_mesh = 1, j->format = SF_MESH_FORMAT_RAW;
        j->request_id = request_id;
        j->sfp_mesh_format = m.mesh_format;
        *job = j;
    }
    sfp_pose_request_free(&m);
    return status;
}

int sf_frame_pose_job_reply(sfp_buf *b, const sf_pose_job *j)
{
    if (j->status != 200)
        return sf_frame_error(b, j->request_id, j->status,
                           j->status == 400 ? "bad pose request" : "posing failed", j->err.message);
    sfp_pose_request m = {.mesh_format = j->sfp_mesh_format};
    sf_frame_pose_reply(b, j->request_id, j->entry, &m, &j->outcome);
    return 200;
}
