/* Pose completion (paper eq. 6-7, generalised): from what a request says
 * about some FPs - full 3-D positions, or the two view-plane coordinates of a
 * sketched FP - the conditional Gaussian of the FP pose model gives every
 * other coordinate: the missing FPs and the depth of the sketched ones. */
#ifndef SF_COMPLETION_H
#define SF_COMPLETION_H

#include <stddef.h>

#include "mppca.h"
#include "sf_error.h"
#include "view.h"

typedef enum sf_obs_kind {
    SF_OBS_NONE = 0,
    SF_OBS_VIEW = 1, /* value[0..1] = (u, v) in the request's view */
    SF_OBS_FULL = 2  /* value[0..2] = x, y, z */
} sf_obs_kind;

typedef struct sf_fp_obs {
    sf_obs_kind kind;
    double value[3];
    double noise; /* variance (cm²) of each observed coordinate; 0: exact */
    /* SF_OBS_VIEW on a stroke: a unit tangent (u, v) and a larger variance
     * along it - a sketched FP is sure across the stroke, less so along it.
     * noise_tangent 0: isotropic. */
    double tangent[2];
    double noise_tangent;
    int dragged;  /* SF_OBS_VIEW put there by hand: as sure as a given FP in a keep edit */
} sf_fp_obs;

typedef struct sf_completion_opts {
    /* 1: observed coordinates come back exactly as given (the paper); 0:
     * every FP is the model's posterior mean, so noisy sketched FPs are
     * pulled toward a plausible face. */
    int keep_observed;
    /* Optional second model, competing with the mixture's components on
     * evidence (the likelihood of the observations): the interpolating
     * PPCA of the training poses, which wins when the observed FPs lie in
     * their span and loses to the regularised mixture when they do not. */
    const sf_ppca *alternative;
    /* 1: the observations' variance as given (σ² + noise); 0: also chosen
     * by evidence among a few multiples of it (completion.c). */
    int fixed_noise;
} sf_completion_opts;

/* obs has one entry per FP (table order); view is used by SF_OBS_VIEW
 * entries. fps (3·n_features) receives the completed pose; *component (may be
 * NULL) the mixture component with the largest πk p(observed | k), or m->k
 * when the alternative model won. */
sf_code sf_complete_pose(const sf_mppca *m, const sf_fp_obs *obs,
                         const sf_view *view, const sf_completion_opts *opts,
                         double *fps, int *component, sf_error *err);

/* Observations of FPs under one PPCA component in information form: with
 * b = Wᵀa per observed row a, v = σ² + noise and r = y − aᵀµ,
 * P = Σ b bᵀ/v, b = Σ b r/v, rr = Σ r²/v. Sums over disjoint sets of rows
 * add, so candidate labellings of several strokes are scored cheaply. */
typedef struct sf_obs_info {
    int q, ld;    /* ld = LA_SMALL_LD(q) */
    double *P;    /* q×ld, zero past column q (upper triangle accumulated,
                   * entries left of the diagonal are scratch) */
    double *b;    /* q (ld, zero past q) */
    double *scratch; /* 3×ld: the rows' Wᵀa while an FP is added */
    double rr, logdet;
    int rows;
} sf_obs_info;

sf_code sf_obs_info_init(sf_obs_info *info, int q, sf_error *err);
/* Like sf_obs_info_init without clearing: for buffers that are overwritten
 * before use (the labelling's search entries), zeroing 4 KB each costs. */
sf_code sf_obs_info_alloc(sf_obs_info *info, int q, sf_error *err);
/* dst = src's precision with no rows (b, rr, logdet, rows zero): a
 * hypothesis' first FP, copied instead of cleared and added. */
void sf_obs_info_set_precision(sf_obs_info *dst, const sf_obs_info *src);
void sf_obs_info_clear(sf_obs_info *info);
void sf_obs_info_free(sf_obs_info *info);
void sf_obs_info_add_fp(sf_obs_info *info, const sf_ppca *p, int fp,
                        const sf_fp_obs *o, const sf_view *view);
/* The precision half of sf_obs_info_add_fp: P depends on which FP is
 * observed and how (the view, the noise), not on the observed value, so
 * the labelling computes it once per FP and adds it with
 * sf_obs_info_add_precision (P only) to each hypothesis placing that FP. */
void sf_obs_info_add_fp_precision(sf_obs_info *info, const sf_ppca *p, int fp,
                                  const sf_fp_obs *o, const sf_view *view);
void sf_obs_info_add_precision(sf_obs_info *dst, const sf_obs_info *src);

/* The two rows of a sketched FP (SF_OBS_VIEW, isotropic noise) under one
 * component, prepared once: Wᵀa, aᵀµ, 1/v and log v, so that adding an
 * observed (u, v) to a hypothesis (sf_obs_info_add_view_rhs: the other
 * half) costs 2q multiply-adds, with the arithmetic sf_obs_info_add_fp
 * gives b, rr and logdet. */
typedef struct sf_view_rows {
    int q;
    double *b;    /* 2×q: Wᵀright, Wᵀup */
    double a_mu[2], inv, log_v;
} sf_view_rows;

sf_code sf_view_rows_init(sf_view_rows *r, const sf_ppca *p, int fp, double noise,
                          const sf_view *view, sf_error *err);
void sf_view_rows_free(sf_view_rows *r);
void sf_obs_info_add_view_rhs(sf_obs_info *info, const sf_view_rows *r, const double uv[2]);
/* dst = a + b (every part); dst may be neither. */
void sf_obs_info_sum(sf_obs_info *dst, const sf_obs_info *a, const sf_obs_info *b);

/* Latent posterior mean x (q, may be NULL), Mahalanobis² of the rows under
 * the component's marginal and its log-likelihood (either may be NULL).
 * work: sf_obs_info_work(q) doubles. Returns 0, or -1 if the precision is
 * singular. */
size_t sf_obs_info_work(int q);
int sf_obs_info_solve(const sf_obs_info *info, double *x, double *maha,
                      double *log_lik, double *work);

#endif
