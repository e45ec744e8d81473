/* Realistic pose requests for benchmarks: 4 strokes (upper and lower outer
 * lip, right brow, right upper lid) drawn in the front view over every
 * training pose with 3 noise seeds (108 different sets for the bundled
 * characters), each stroke resampled to a fixed number of points. */
#ifndef SF_STROKE_SETS_H
#define SF_STROKE_SETS_H

#include "model.h"

#define STROKE_SET_STROKES 4

typedef struct stroke_sets {
    int n_sets, points;
    double *uv; /* n_sets × STROKE_SET_STROKES × points × 2, front view */
} stroke_sets;

/* 0 on success, -1 out of memory. points ≥ 2. */
int stroke_sets_make(const sf_model *m, int points, stroke_sets *out);
/* The uv of stroke k of set s. */
const double *stroke_sets_stroke(const stroke_sets *ss, int s, int k);
void stroke_sets_free(stroke_sets *ss);

#endif
