/* A trained character model: everything posing needs, held in memory by
 * the server and stored in one model file (model_file.h). */
#ifndef SF_MODEL_H
#define SF_MODEL_H

#include <stdint.h>

#include "character.h"
#include "dual_ppca.h"
#include "gmm.h"
#include "morph_basis.h"
#include "mppca.h"
#include "regions.h"
#include "sf_error.h"

/* The fewest example poses (the neutral counted) a character trains with. */
#define SF_MIN_POSES 4

/* Progress of training: stage ("fp-mppca", "emission-gmm"), EM iteration and
 * log-likelihood. */
typedef void (*sf_train_progress)(void *ctx, const char *stage, int iteration,
                                  double log_lik);

typedef struct sf_train_opts {
    int fp_k, fp_q;           /* FP pose MPPCA: components, latent dimension */
    sf_var_floor fp_var_floor;/* lower bound on each component's σ² */
    int emission_max_iter;    /* EM iterations for the emission GMM (0: none) */
    double emission_var_floor;/* cm², eigenvalue floor of each FP cluster */
    sf_dual_opts dual;        /* dual PPCA latent sizes and mapping mixture */
    int max_iter;             /* EM iterations for the FP MPPCA */
    double tol;               /* EM stop: log-likelihood gain per sample */
    uint64_t seed;
    sf_train_progress progress;
    void *progress_ctx;
} sf_train_opts;

/* The defaults documented in README.md (chosen by leave-one-out). */
void sf_train_opts_default(sf_train_opts *o);

typedef struct sf_model {
    sf_character character; /* topology, FP table, pose names; .poses = NULL */
    double *neutral;        /* n_vertices×3 */
    double *fp_poses;       /* n_poses × 3·n_features training FP coordinates */
    int n_sketchable;
    int *sketchable;        /* n_sketchable feature indices, table order */
    sf_mppca fp_model;      /* over the 3·n_features FP pose vectors */
    sf_gmm emission;        /* n_sketchable 3-D clusters, one per FP */
    sf_dual_ppca dual;      /* FP latent ↔ mesh latent */
    sf_regions regions;     /* for local edits; derived (sf_model_prepare), not stored */
    sf_morph_basis morph;   /* every posed mesh as weights of fixed targets; derived */
    /* Training record (stored in the model file, for summaries). */
    sf_train_opts opts;
    double fp_log_lik, emission_log_lik;
    int fp_iterations, emission_iterations;
    double train_seconds;
} sf_model;

sf_code sf_model_train(const sf_character *c, const sf_train_opts *opts,
                       sf_model *m, sf_error *err);

/* Derive everything that does not depend on a request (after training or
 * loading). */
sf_code sf_model_prepare(sf_model *m, sf_error *err);

/* All 3·n_features FP coordinates → n_vertices×3 mesh positions. */
/* A training pose's mesh (pose <= 0: the neutral, as trained): from its
 * FPs, which gives the training OBJ back to within 1e-5 cm. Caller frees;
 * NULL with err set on failure. */
double *sf_model_training_mesh(const sf_model *m, int pose, sf_error *err);

sf_code sf_model_fps_to_mesh(const sf_model *m, const double *fps,
                             double *vertices, sf_error *err);

/* Outward unit normals of the neutral surface around each FP
 * (n_features×3): area-weighted over the faces within 1 cm. */
void sf_model_feature_normals(const sf_model *m, double *normals);

void sf_model_free(sf_model *m);

#endif
