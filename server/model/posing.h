/* The online pipeline (paper §4.3-4.5): strokes and/or explicit FPs →
 * labelled FPs → completed pose → mesh. */
#ifndef SF_POSING_H
#define SF_POSING_H

#include "labeling.h"
#include "model.h"
#include "sf_error.h"
#include "view.h"

#define SF_MAX_STROKES 64

typedef struct sf_fixed_fp {
    int feature;      /* index into the FP table */
    double xyz[3];
} sf_fixed_fp;

/* An FP moved by hand to a point of the view; its depth follows the model. */
typedef struct sf_dragged_fp {
    int feature;
    double uv[2];
} sf_dragged_fp;

/* What becomes of the FPs a request says nothing about. */
typedef enum sf_rest {
    SF_REST_DEFAULT = 0, /* keep with a base, infer without */
    SF_REST_INFER,       /* the whole expression the examples pair with the input (the paper) */
    SF_REST_KEEP,        /* as in the base, but for the regions the input touches (regions.h) */
} sf_rest;

typedef struct sf_pose_request {
    sf_view view;
    sf_method method;
    int n_strokes;
    const sf_stroke *strokes;
    int n_fixed;          /* explicit 3-D FPs; they win over strokes */
    const sf_fixed_fp *fixed;
    int n_dragged;        /* FPs put at points of the view; they win over strokes */
    const sf_dragged_fp *dragged;
    int want_mesh;        /* 0: FPs only */
    int want_weights;     /* 1: the mesh's morph weights too (morph_basis.h) */
    int want_alternatives; /* 1: rank each stroke's readings (labeling.h); costs labelling time */
    sf_rest rest;
    const double *base;   /* the pose edited: 3·n_features FPs; NULL: the neutral */
    /* With keep: the base's region coefficients on top of base (its
     * origin; sf_pose_layered); NULL: none. */
    const double *base_coeffs;
    const unsigned char *pinned; /* per FP, 1: must not move (keep only); NULL: none */
    /* Per stroke, a reading forced on it (group < 0: free; labeling.h,
     * sf_label_strokes_forced); NULL: none. Default method only. */
    const sf_reading *labels;
} sf_pose_request;

typedef struct sf_pose_result {
    double *fps;          /* 3·n_features, FP table order */
    double *vertices;     /* 3·n_vertices (NULL unless want_mesh) */
    float *weights;       /* morph.n_targets (NULL unless want_weights): the mesh is
                             neutral + Σ weights·targets, with or without want_mesh */
    int component;        /* FP pose model component used */
    double *coeffs;       /* keep: the base's region coefficients plus the edit's
                             (sf_regions_n_coeffs); NULL for infer */
    int n_strokes;
    sf_stroke_labels *labels; /* per stroke */
    /* Wall time of each stage (labelling, completion with refinement,
     * mesh), for metrics and benchmarks. */
    double stage_seconds[3];
} sf_pose_result;

/* Everything per model that posing needs beyond the model itself. */
typedef struct sf_poser {
    const sf_model *model;
    sf_labeler labeler;
} sf_poser;

sf_code sf_poser_init(sf_poser *p, const sf_model *m, sf_error *err);
void sf_poser_free(sf_poser *p);

sf_code sf_pose(const sf_poser *p, const sf_pose_request *req,
                sf_pose_result *out, sf_error *err);
void sf_pose_result_free(sf_pose_result *r);

/* The pose of origin (3·n_features FPs; NULL: the neutral) with region
 * coefficients coeffs on top (NULL: none): fps = origin + F_r z_r over each
 * region's FPs, vertices = the mesh of origin + Σ_r w_r ⊙ (D z_r). The
 * neutral's FPs give the neutral mesh itself (the global map only to
 * rounding). fps or vertices may be NULL. */
sf_code sf_pose_layered(const sf_model *m, const double *origin, const double *coeffs,
                        double *fps, double *vertices, sf_error *err);

/* The rest mode a request gets (SF_REST_DEFAULT resolved). */
sf_rest sf_pose_rest(const sf_pose_request *req);

/* FP index of an id such as "8.3", or -1. */
int sf_model_feature_index(const sf_model *m, const char *id);

#endif
