#include "pose_service.h"

#include <stdlib.h>
#include <string.h>

#include "event_loop.h"

int sf_status_of(sf_code code)
{
    switch (code) {
    case SF_OK: return 200;
    case SF_ERR_INVALID:
    case SF_ERR_FORMAT: return 400;
    case SF_ERR_NOMEM: return 503;
    default: return 500;
    }
}

int sf_pose_serve(const sf_entry *e, sf_pose_request *req, int with_mesh, sf_mesh_format format,
                  sf_metrics *metrics, sf_pose_outcome *out, sf_error *err)
{
    memset(out, 0, sizeof *out);
    int weights = with_mesh && sf_mesh_format_is_weights(format);
    req->want_mesh = with_mesh && !weights;
    req->want_weights = weights;
    sf_code rc = sf_pose(&e->poser, req, &out->result, err);
    if (rc != SF_OK)
        return sf_status_of(rc);
    for (int s = 0; s < 3; s++)
        out->stage_seconds[s] = out->result.stage_seconds[s];
    if (weights) {
        double t0 = sf_monotonic_seconds();
        rc = sf_weights_encode(e, out->result.weights, format, &out->mesh, err);
        out->stage_seconds[3] = sf_monotonic_seconds() - t0;
        if (rc != SF_OK)
            return sf_status_of(rc);
    } else if (with_mesh) {
        rc = sf_pose_encode_mesh(e, out->result.vertices, format, &out->mesh,
                                 &out->stage_seconds[3], err);
        if (rc != SF_OK)
            return sf_status_of(rc);
    }
    if (metrics)
        sf_metrics_stages(metrics, out->stage_seconds);
    return 200;
}

sf_code sf_pose_encode_mesh(const sf_entry *e, const double *vertices, sf_mesh_format f,
                            sfp_buf *out, double *seconds, sf_error *err)
{
    double t0 = sf_monotonic_seconds();
    sf_code rc = sf_mesh_encode(e, vertices, f, out, err);
    if (seconds)
        *seconds = sf_monotonic_seconds() - t0;
    return rc;
}

sf_code sf_pose_rig_weights(const sf_entry *e, sf_pose_outcome *o, sf_error *err)
{
    const sf_model *m = &e->model;
    if (!o->result.vertices)
        return sf_fail(err, SF_ERR_INVALID, "rig weights need the posed mesh");
    int n = m->regions.n_ex;
    free(o->rig_weights);
    o->n_rig = 0;
    if (!(o->rig_weights = malloc(sizeof *o->rig_weights * (size_t)(n ? n : 1))))
        return sf_fail(err, SF_ERR_NOMEM, "rig weights: out of memory");
    sf_code rc = sf_regions_rig_weights(&m->regions, m->neutral, o->result.vertices,
                                        m->character.n_vertices,
                                        sf_character_example_ranges(&m->character), o->rig_weights,
                                        &o->rig_residual_cm, err);
    if (rc == SF_OK)
        o->n_rig = n;
    return rc;
}

void sf_pose_outcome_free(sf_pose_outcome *o)
{
    free(o->rig_weights);
    sf_pose_result_free(&o->result);
    sfp_buf_free(&o->mesh);
    memset(o, 0, sizeof *o);
}
