/* The per-FP precisions of the default labelling (labeling_runs.c): what one
 * sketched FP adds to a hypothesis under each FP-model component in a view,
 * prepared once per view - at load for the front view (l->front_obs), else
 * on first use within a request. */
#include <stdlib.h>

#include "completion.h"
#include "labeling_internal.h"

sf_code lab_fp_obs_init(const sf_labeler *l, const sf_view *view, int comp, int state,
                        lab_fp_obs *o, sf_error *err)
{
    const sf_model *m = l->model;
    const sf_ppca *p = &m->fp_model.comp[comp];
    sf_code rc = sf_obs_info_init(&o->prec, m->fp_model.q, err);
    if (rc != SF_OK)
        return rc;
    if ((rc = sf_view_rows_init(&o->rows, p, m->sketchable[state], STROKE_NOISE, view, err)) != SF_OK) {
        sf_obs_info_free(&o->prec);
        return rc;
    }
    sf_fp_obs obs = {.kind = SF_OBS_VIEW, .noise = STROKE_NOISE};
    sf_obs_info_add_fp_precision(&o->prec, p, m->sketchable[state], &obs, view);
    return SF_OK;
}

void lab_fp_obs_free(lab_fp_obs *o)
{
    sf_obs_info_free(&o->prec);
    sf_view_rows_free(&o->rows);
}

/* The view l->front_obs is built for: view.c's front. */
static sf_view front_view(void)
{
    sf_view v;
    sf_view_named("front", &v, NULL);
    return v;
}

/* Whether a request's view is that one, however it was given (by name or
 * by the same axes). */
static int is_front(const sf_view *v)
{
    sf_view front = front_view();
    return sf_view_same(v, &front);
}

sf_code lab_front_obs_build(sf_labeler *l, sf_error *err)
{
    int k = l->model->fp_model.k, S = l->n_states;
    sf_view front = front_view();
    if (!(l->front_obs = calloc((size_t)k * S + 1, sizeof *l->front_obs)))
        return sf_fail(err, SF_ERR_NOMEM, "labeler: out of memory");
    for (int c = 0; c < k; c++)
        for (int st = 0; st < S; st++) {
            sf_code rc = lab_fp_obs_init(l, &front, c, st, &l->front_obs[(size_t)c * S + st], err);
            if (rc != SF_OK)
                return rc;
        }
    return SF_OK;
}

void lab_front_obs_free(sf_labeler *l)
{
    if (!l->front_obs)
        return;
    size_t n = (size_t)l->model->fp_model.k * l->n_states;
    for (size_t i = 0; i < n; i++)
        lab_fp_obs_free(&l->front_obs[i]);
    free(l->front_obs);
    l->front_obs = NULL;
}

int lab_fp_precisions_init(const sf_labeler *l, const sf_view *view, lab_fp_precisions *fpp)
{
    size_t n = (size_t)l->model->fp_model.k * l->n_states;
    if (is_front(view) && l->front_obs) {
        fpp->obs = l->front_obs;
        fpp->ready = NULL;
        return 1;
    }
    fpp->own = 1;
    fpp->obs = calloc(n + 1, sizeof *fpp->obs);
    fpp->ready = calloc(n + 1, 1);
    return fpp->obs && fpp->ready;
}

void lab_fp_precisions_free(const sf_labeler *l, lab_fp_precisions *fpp)
{
    if (!fpp->own)
        return;
    size_t n = (size_t)l->model->fp_model.k * l->n_states;
    for (size_t i = 0; fpp->obs && fpp->ready && i < n; i++)
        if (fpp->ready[i])
            lab_fp_obs_free(&fpp->obs[i]);
    free(fpp->obs), free(fpp->ready);
}

const lab_fp_obs *lab_fp_precision(const sf_labeler *l, const sf_view *view,
                                   lab_fp_precisions *fpp, int comp, int st)
{
    size_t i = (size_t)comp * l->n_states + st;
    if (fpp->ready && !fpp->ready[i]) {
        if (lab_fp_obs_init(l, view, comp, st, &fpp->obs[i], NULL) != SF_OK)
            return NULL;
        fpp->ready[i] = 1;
    }
    return &fpp->obs[i];
}
