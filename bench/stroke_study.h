/* One fold of the synthetic-stroke study, shared by sketchface-strokes and
 * the posing test: draw a scenario's strokes over a known pose, pose from
 * them, and tally how many FPs were placed right and how far the mesh is. */
#ifndef SF_STROKE_STUDY_H
#define SF_STROKE_STUDY_H

#include <stdio.h>

#include "posing.h"

typedef struct stroke_scenario {
    const char *name;
    double right[3], up[3];
    int mid_feature;  /* strokes start at the middle FP of their arc */
    int visible_only; /* skip arcs facing away from the view */
} stroke_scenario;

/* front from a corner, front from mid-feature, oblique 35°, left side. */
extern const stroke_scenario stroke_scenarios[];
extern const int n_stroke_scenarios;

typedef struct stroke_tally {
    long hit, expected;       /* FPs placed within 0.3 cm (in the view) by the
                                 stroke that drew them, counted per stroke */
    long hit_any, expected_any; /* FPs placed within 0.3 cm by any stroke, counted
                                   once: the measure (closed-mouth halves
                                   that coincide in the view may swap strokes) */
    long posed_hit;           /* FPs the strokes pass whose posed position (the
                                 returned FP, in the view) is within 0.3 cm */
    double uv_sum, fp3d_sum;  /* final FP errors: in the view, in 3-D */
    long fp_n;
    double mesh_sum;          /* mean vertex error, summed over poses */
    long mesh_n;
} stroke_tally;

/* σ (cm) of the synthetic strokes' point noise, as the issue sets it. */
#define STROKE_STUDY_NOISE 0.05

/* Pose from the scenario's strokes over the pose with FPs tfps and mesh
 * truth, with `method`, adding to t. normals: the model's FP normals;
 * noise: σ (cm) of the strokes' point noise (STROKE_STUDY_NOISE but in
 * the study of what the noise costs). debug (may be NULL) gets a line for
 * every stroke labelled otherwise than it was drawn. */
sf_code stroke_study_run(const sf_poser *ps, const double *tfps, const double *truth,
                         const double *normals, const stroke_scenario *sc,
                         sf_method method, unsigned seed, double noise, stroke_tally *t,
                         FILE *debug, sf_error *err);

/* Mean distance between corresponding vertices of two meshes (nv×3). */
double mean_vertex_error(const double *a, const double *b, int nv);

#endif
