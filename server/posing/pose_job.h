/* A pose request computed off the event loop (compute_pool.h): the loop
 * parses it into a job that owns its input, a compute thread poses and
 * encodes (sf_pose_serve, with that thread's encoders), and back on the loop
 * the transport's reply function queues the answer. A connection has at
 * most one job in flight and reads no further request meanwhile, so
 * pipelined replies keep their order. */
#ifndef SF_POSE_JOB_H
#define SF_POSE_JOB_H

#include "compute_pool.h"
#include "connection.h"
#include "pose_frames.h"
#include "pose_json.h"

typedef struct sf_pose_job sf_pose_job;

struct sf_pose_job {
    sf_job job;                  /* job.owner: the connection, NULL once it closed */
    const sf_entry *entry;
    sf_pose_request *req;        /* into json or frame below */
    sf_pose_json json;           /* the input, owned (one of the two) */
    sf_frame_request frame;
    int with_mesh;
    sf_mesh_format format;
    /* the result */
    int status;                  /* 200, or an error status with err */
    sf_error err;
    sf_pose_outcome outcome;
    /* the transport's reply, on the loop thread, while the connection lives */
    void (*reply)(sf_pose_job *j, sf_conn *c);
    int offer, stream;           /* HTTP: the negotiated type, ?mesh=stream */
    int rig;                     /* the rig's weights wanted (?weights=rig, or the frame's
                                    SFP_FLAG_RIG_WEIGHTS): computed with the pose */
    uint32_t request_id;         /* frames: the request's id and mesh format */
    uint8_t sfp_mesh_format;
};

/* A zeroed job for e (NULL out of memory). */
sf_pose_job *sf_pose_job_new(const sf_entry *e, void (*reply)(sf_pose_job *j, sf_conn *c));

/* Hand j to c's server pool; c reads nothing more until the reply is queued. */
void sf_pose_job_submit(sf_pose_job *j, sf_conn *c);

/* The same for any request's job (run and done set): owned by c, which
 * reads nothing more and has no request timeout until done clears c->job. */
void sf_conn_job_submit(sf_conn *c, sf_job *job);
/* The same on another pool (the server's background one). */
void sf_conn_job_submit_to(sf_conn *c, sf_pool *pool, sf_job *job);

/* Free a job that was never submitted. */
void sf_pose_job_free(sf_pose_job *j);

/* One SFP_POSE payload, of a frame of the given header version, for the
 * character named in it (or, when that is empty, default_id) as a job to
 * compute (its reply function still to set): 0 and *job, or an SFP_ERROR
 * frame appended to b and its status. */
int sf_frame_pose_job(sfp_buf *b, const sfp_header *h, const sf_registry *r,
                      const char *default_id, size_t default_len, const void *payload, size_t n,
                      sf_pose_job **job);

/* Append a computed job's SFP_POSE_REPLY (or SFP_ERROR) frame; its status. */
int sf_frame_pose_job_reply(sfp_buf *b, const sf_pose_job *j);

#endif
