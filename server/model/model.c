#include "model.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define NORMAL_RADIUS_CM 1.0

void sf_train_opts_default(sf_train_opts *o)
{
    memset(o, 0, sizeof *o);
    o->fp_k = 1;
    o->fp_q = 22; /* best leave-one-out error, see README */
    o->fp_var_floor = (sf_var_floor){1e-12, 1e-9};
    o->emission_max_iter = 100;
    o->emission_var_floor = 1e-4; /* (0.01 cm)² */
    o->dual.q_fp = 35;            /* at most n−1; the floor finds the rank */
    o->dual.q_mesh = 35;
    o->dual.k_map = 1;
    o->dual.fp_var_floor = (sf_var_floor){1e-12, 1e-9};
    o->dual.mesh_var_floor = (sf_var_floor){1e-12, 1e-9};
    o->dual.map_var_floor = 1e-9;
    o->dual.seed = 1;
    o->max_iter = 500;
    o->tol = 1e-9;
    o->seed = 1;
}

static double now_seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

typedef struct progress_relay {
    const sf_train_opts *opts;
    const char *stage;
} progress_relay;

static void relay(void *ctx, int iteration, double log_lik)
{
    progress_relay *r = ctx;
    r->opts->progress(r->opts->progress_ctx, r->stage, iteration, log_lik);
}

/* One cluster per sketchable FP, started at that FP's mean and covariance
 * over the poses, then refined by EM on all their samples (paper §4.3). */
static sf_code train_emission(sf_model *m, const sf_train_opts *o,
                              sf_error *err)
{
    int ns = m->n_sketchable, np = m->character.n_poses, F3 = 3 * m->character.n_features;
    int n = ns * np;
    double *X = malloc(sizeof *X * 3 * (size_t)n);
    double *resp = calloc((size_t)n * ns, sizeof *resp);
    sf_code rc = SF_OK;
    if (!X || !resp) {
        rc = sf_fail(err, SF_ERR_NOMEM, "emission GMM: out of memory");
        goto done;
    }
    for (int s = 0; s < ns; s++)
        for (int p = 0; p < np; p++) {
            int i = s * np + p;
            memcpy(X + 3 * (size_t)i, m->fp_poses + (size_t)p * F3 + 3 * m->sketchable[s],
                   sizeof *X * 3);
            resp[(size_t)i * ns + s] = 1.0;
        }
    if ((rc = sf_gmm_alloc(&m->emission, ns, 3, err)) != SF_OK ||
        (rc = sf_gmm_mstep(&m->emission, X, n, resp, 0.0, o->emission_var_floor, err)) != SF_OK)
        goto done;
    if (o->emission_max_iter > 0) {
        progress_relay r = {o, "emission-gmm"};
        sf_em_opts eo = {.max_iter = o->emission_max_iter, .tol = o->tol,
                         .var_floor = o->emission_var_floor,
                         .progress = o->progress ? relay : NULL, .progress_ctx = &r};
        rc = sf_gmm_fit_em(&m->emission, X, n, &eo, &m->emission_log_lik,
                           &m->emission_iterations, err);
    }
done:
    free(X), free(resp);
    return rc;
}

sf_code sf_model_train(const sf_character *c, const sf_train_opts *o,
                       sf_model *m, sf_error *err)
{
    double t0 = now_seconds();
    memset(m, 0, sizeof *m);
    m->opts = *o;
    m->opts.progress = NULL;
    m->opts.progress_ctx = NULL;
    int n = c->n_poses, F3 = 3 * c->n_features, V3 = 3 * c->n_vertices;
    if (o->fp_q > F3 || o->fp_k > n || o->dual.k_map > n)
        return sf_fail(err, SF_ERR_INVALID,
                       "training options out of range for %d poses of %d FPs", n,
                       c->n_features);
    sf_code rc = sf_character_copy_topology(c, &m->character, err);
    if (rc != SF_OK)
        return rc;
    m->neutral = malloc(sizeof *m->neutral * V3);
    m->fp_poses = sf_character_feature_matrix(c);
    m->n_sketchable = sf_character_sketchable_count(c);
    m->sketchable = malloc(sizeof *m->sketchable * (m->n_sketchable + 1));
    if (!m->neutral || !m->fp_poses || !m->sketchable) {
        rc = sf_fail(err, SF_ERR_NOMEM, "training: out of memory");
        goto fail;
    }
    if (m->n_sketchable == 0) {
        rc = sf_fail(err, SF_ERR_INVALID, "%s: no sketchable feature points", c->name);
        goto fail;
    }
    memcpy(m->neutral, c->poses, sizeof *m->neutral * V3);
    for (int f = 0, s = 0; f < c->n_features; f++)
        if (c->features[f].sketchable)
            m->sketchable[s++] = f;

    progress_relay r = {o, "fp-mppca"};
    sf_mppca_opts mo = {.k = o->fp_k, .q = o->fp_q, .max_iter = o->max_iter,
                        .tol = o->tol, .var_floor = o->fp_var_floor, .seed = o->seed,
                        .progress = o->progress ? relay : NULL, .progress_ctx = &r};
    if ((rc = sf_mppca_alloc(&m->fp_model, o->fp_k, F3, o->fp_q, err)) != SF_OK ||
        (rc = sf_mppca_fit(&m->fp_model, m->fp_poses, n, &mo, &m->fp_log_lik,
                           &m->fp_iterations, err)) != SF_OK)
        goto fail;
    if ((rc = train_emission(m, o, err)) != SF_OK)
        goto fail;
    sf_dual_opts dual = o->dual;
    if (dual.q_fp > n - 1) dual.q_fp = n - 1;
    if (dual.q_mesh > n - 1) dual.q_mesh = n - 1;
    m->opts.dual = dual;
    if ((rc = sf_dual_ppca_fit(&m->dual, m->fp_poses, F3, c->poses, V3, n, &dual,
                               err)) != SF_OK ||
        (rc = sf_regions_build(&m->regions, m, err)) != SF_OK ||
        (rc = sf_morph_basis_build(&m->morph, m, err)) != SF_OK)
        goto fail;
    m->train_seconds = now_seconds() - t0;
    return SF_OK;
fail:
    sf_model_free(m);
    return rc;
}

sf_code sf_model_prepare(sf_model *m, sf_error *err)
{
    sf_code rc = sf_gmm_prepare(&m->emission, err);
    if (rc == SF_OK)
        rc = sf_dual_ppca_prepare(&m->dual, err);
    if (rc == SF_OK) {
        sf_regions_free(&m->regions); /* prepared again */
        sf_morph_basis_free(&m->morph);
        rc = sf_regions_build(&m->regions, m, err);
        if (rc == SF_OK)
            rc = sf_morph_basis_build(&m->morph, m, err);
    }
    return rc;
}

sf_code sf_model_fps_to_mesh(const sf_model *m, const double *fps,
                             double *vertices, sf_error *err)
{
    return sf_dual_ppca_map(&m->dual, fps, vertices, NULL, err);
}

void sf_model_feature_normals(const sf_model *m, double *normals)
{
    /* Faces within NORMAL_RADIUS_CM of the FP: an FP on a rim (eyelid, inner
     * lip) sits where the surface turns into the eye or mouth, and only the
     * skin around it says which way the feature faces. */
    const double r2 = NORMAL_RADIUS_CM * NORMAL_RADIUS_CM;
    const sf_character *c = &m->character;
    memset(normals, 0, sizeof *normals * 3 * c->n_features);
    for (int f = 0; f < c->n_faces; f++) {
        int a = c->face_start[f], b = c->face_start[f + 1];
        /* Newell's method: twice the polygon's area-weighted normal. */
        double n[3] = {0, 0, 0}, mid[3] = {0, 0, 0};
        for (int i = a; i < b; i++) {
            const double *p = m->neutral + 3 * c->face_vertices[i];
            const double *q = m->neutral + 3 * c->face_vertices[i + 1 < b ? i + 1 : a];
            n[0] += (p[1] - q[1]) * (p[2] + q[2]);
            n[1] += (p[2] - q[2]) * (p[0] + q[0]);
            n[2] += (p[0] - q[0]) * (p[1] + q[1]);
            for (int j = 0; j < 3; j++)
                mid[j] += p[j] / (b - a);
        }
        for (int k = 0; k < c->n_features; k++) {
            const double *v = m->neutral + 3 * c->features[k].vertex;
            double d2 = (v[0] - mid[0]) * (v[0] - mid[0]) + (v[1] - mid[1]) * (v[1] - mid[1]) +
                        (v[2] - mid[2]) * (v[2] - mid[2]);
            if (d2 < r2)
                for (int j = 0; j < 3; j++)
                    normals[3 * k + j] += n[j];
        }
    }
    /* Winding order is the artist's: orient the normals outward, away
     * from the mesh's centroid, whichever way the faces turn. */
    double centroid[3] = {0, 0, 0}, outward = 0.0;
    for (int v = 0; v < c->n_vertices; v++)
        for (int j = 0; j < 3; j++)
            centroid[j] += m->neutral[3 * v + j] / c->n_vertices;
    for (int k = 0; k < c->n_features; k++) {
        const double *p = m->neutral + 3 * c->features[k].vertex, *n = normals + 3 * k;
        outward += n[0] * (p[0] - centroid[0]) + n[1] * (p[1] - centroid[1]) + n[2] * (p[2] - centroid[2]);
    }
    for (int k = 0; k < c->n_features; k++) {
        double *n = normals + 3 * k, len = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        if (outward < 0.0)
            len = -len;
        for (int j = 0; j < 3 && len != 0.0; j++)
            n[j] /= len;
    }
}

void sf_model_free(sf_model *m)
{
    sf_character_free(&m->character);
    free(m->neutral);
    free(m->fp_poses);
    free(m->sketchable);
    sf_mppca_free(&m->fp_model);
    sf_gmm_free(&m->emission);
    sf_dual_ppca_free(&m->dual);
    sf_regions_free(&m->regions);
    sf_morph_basis_free(&m->morph);
    memset(m, 0, sizeof *m);
}

double *sf_model_training_mesh(const sf_model *m, int pose, sf_error *err)
{
    size_t n = 3 * (size_t)m->character.n_vertices;
    double *v = malloc(sizeof *v * n);
    if (!v) {
        sf_fail(err, SF_ERR_NOMEM, "out of memory");
        return NULL;
    }
    if (pose <= 0) {
        memcpy(v, m->neutral, sizeof *v * n);
        return v;
    }
    const double *fps = m->fp_poses + (size_t)pose * 3 * m->character.n_features;
    if (sf_model_fps_to_mesh(m, fps, v, err) != SF_OK) {
        free(v);
        return NULL;
    }
    return v;
}
