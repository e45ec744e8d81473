/* K-means (Lloyd) with k-means++ seeding from a fixed seed, so training is
 * reproducible. Used to initialise the mixture models. */
#ifndef SF_KMEANS_H
#define SF_KMEANS_H

#include <stdint.h>

#include "sf_error.h"

typedef struct sf_kmeans_opts {
    int k;
    int max_iter;   /* Lloyd iterations per restart */
    int restarts;   /* best of this many seeded runs (lowest inertia) */
    uint64_t seed;
} sf_kmeans_opts;

/* Cluster n points of dimension d. centres (k×d) and labels (n) are outputs;
 * inertia (sum of squared distances to the assigned centre) may be NULL.
 * Requires 1 <= k <= n. No cluster is left empty. */
sf_code sf_kmeans(const double *X, int n, int d, const sf_kmeans_opts *opts,
                  double *centres, int *labels, double *inertia, sf_error *err);

#endif
