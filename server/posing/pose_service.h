/* One posing request, whichever transport it came by: run the pipeline,
 * encode the mesh, account the stage times. */
#ifndef SF_POSE_SERVICE_H
#define SF_POSE_SERVICE_H

#include "mesh_formats.h"
#include "metrics.h"
#include "posing.h"
#include "registry.h"

typedef struct sf_pose_outcome {
    sf_pose_result result;
    double stage_seconds[SF_STAGE_COUNT]; /* labelling, completion, mesh, encoding */
    sfp_buf mesh;                         /* the encoded mesh (empty without one) */
    /* The rig's weights, where asked for (sf_pose_rig_weights): n_rig of
     * them (0: none), and the RMS (cm) they leave. */
    double *rig_weights;
    int n_rig;
    double rig_residual_cm;
} sf_pose_outcome;

/* The weights (each within its range, sf_character.target_range) of e's rig
 * targets (its example poses) that best reproduce o's posed mesh (bounded
 * least squares), into o. SF_OK, or the
 * reason (no mesh, out of memory). */
sf_code sf_pose_rig_weights(const sf_entry *e, sf_pose_outcome *o, sf_error *err);

/* Pose req on e; with_mesh 0 skips the mesh; metrics may be NULL (a compute
 * thread: the loop accounts the stages). Returns the HTTP-style status
 * (200, or 400/500/503 with err set). The outcome must be freed either way. */
int sf_pose_serve(const sf_entry *e, sf_pose_request *req, int with_mesh, sf_mesh_format format,
                  sf_metrics *metrics, sf_pose_outcome *out, sf_error *err);
void sf_pose_outcome_free(sf_pose_outcome *o);

/* A pose's encoding stage, timed alike wherever it runs: the mesh
 * (vertices of e's topology) in format f appended to out, with this
 * thread's encoders (sf_mesh_encode); the seconds it took into *seconds
 * (NULL: not kept), whether it succeeded or not. */
sf_code sf_pose_encode_mesh(const sf_entry *e, const double *vertices, sf_mesh_format f,
                            sfp_buf *out, double *seconds, sf_error *err);

/* The outcome as a JSON object {"character", "method", "component",
 * "feature_points": [{"id", "name", "xyz", "source"}], "strokes": [...],
 * "timing_ms": {...}} (pose_reply_json.c). NULL on OOM. */
struct json_t;
struct json_t *sf_pose_outcome_json(const sf_entry *e, const sf_pose_request *req,
                                    const sf_pose_outcome *o);

/* The HTTP-style status of a library error. */
int sf_status_of(sf_code code);

#endif
