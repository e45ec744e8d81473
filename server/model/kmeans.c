#include "kmeans.h"

#include <float.h>
#include <stdlib.h>
#include <string.h>

static uint64_t rand_next(uint64_t *state)
{
    uint64_t z = (*state += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
}

static double rand_uniform(uint64_t *state)
{
    return (double)(rand_next(state) >> 11) * 0x1.0p-53;
}

static double sqdist(const double *a, const double *b, int d)
{
    double s = 0.0;
    for (int j = 0; j < d; j++) {
        double t = a[j] - b[j];
        s += t * t;
    }
    return s;
}

/* k-means++: each next centre is drawn with probability ∝ D(x)². */
static void seed_plus_plus(const double *X, int n, int d, int k,
                           uint64_t *rng, double *centres, double *dist)
{
    int first = (int)(rand_uniform(rng) * n);
    memcpy(centres, X + (size_t)first * d, sizeof *centres * d);
    for (int i = 0; i < n; i++)
        dist[i] = sqdist(X + (size_t)i * d, centres, d);
    for (int c = 1; c < k; c++) {
        double total = 0.0;
        for (int i = 0; i < n; i++)
            total += dist[i];
        int pick = n - 1;
        if (total > 0.0) {
            double r = rand_uniform(rng) * total;
            for (int i = 0; i < n; i++) {
                r -= dist[i];
                if (r < 0.0) {
                    pick = i;
                    break;
                }
            }
        } else {
            pick = (int)(rand_uniform(rng) * n); /* all points coincide */
        }
        memcpy(centres + (size_t)c * d, X + (size_t)pick * d,
               sizeof *centres * d);
        for (int i = 0; i < n; i++) {
            double t = sqdist(X + (size_t)i * d, centres + (size_t)c * d, d);
            if (t < dist[i])
                dist[i] = t;
        }
    }
}

/* Lloyd iterations. Ties keep a point's current cluster (so duplicates
 * settle), and an emptied cluster takes the point farthest from its centre,
 * so every cluster stays populated. Returns the inertia. */
static double lloyd(const double *X, int n, int d, int k, int max_iter,
                    double *centres, int *labels, int *counts, double *dist)
{
    for (int it = 0; it <= max_iter; it++) {
        int changed = 0;
        for (int i = 0; i < n; i++) {
            int best = it == 0 ? 0 : labels[i];
            double bd = sqdist(X + (size_t)i * d, centres + (size_t)best * d, d);
            for (int c = 0; c < k; c++) {
                double t = sqdist(X + (size_t)i * d, centres + (size_t)c * d, d);
                if (t < bd) {
                    bd = t;
                    best = c;
                }
            }
            if (it == 0 || labels[i] != best)
                changed = 1;
            labels[i] = best;
            dist[i] = bd;
        }
        memset(counts, 0, sizeof *counts * k);
        for (int i = 0; i < n; i++)
            counts[labels[i]]++;
        for (int c = 0; c < k; c++) {
            if (counts[c] > 0)
                continue;
            int far = -1;
            for (int i = 0; i < n; i++)
                if (counts[labels[i]] > 1 && (far < 0 || dist[i] > dist[far]))
                    far = i;
            counts[labels[far]]--; /* k <= n guarantees a donor exists */
            labels[far] = c;
            counts[c] = 1;
            changed = 1;
        }
        memset(centres, 0, sizeof *centres * (size_t)k * d);
        for (int i = 0; i < n; i++)
            for (int j = 0; j < d; j++)
                centres[(size_t)labels[i] * d + j] += X[(size_t)i * d + j];
        for (int c = 0; c < k; c++)
            for (int j = 0; j < d; j++)
                centres[(size_t)c * d + j] /= counts[c];
        if (!changed)
            break;
    }
    double inertia = 0.0;
    for (int i = 0; i < n; i++)
        inertia += sqdist(X + (size_t)i * d, centres + (size_t)labels[i] * d, d);
    return inertia;
}

sf_code sf_kmeans(const double *X, int n, int d, const sf_kmeans_opts *opts,
                  double *centres, int *labels, double *inertia, sf_error *err)
{
    int k = opts->k;
    if (k < 1 || k > n || d < 1)
        return sf_fail(err, SF_ERR_INVALID,
                       "k-means needs 1 <= k <= n (k=%d, n=%d, d=%d)", k, n, d);
    int restarts = opts->restarts > 0 ? opts->restarts : 1;
    double *trial = malloc(sizeof *trial * (size_t)k * d);
    double *dist = malloc(sizeof *dist * n);
    int *trial_labels = malloc(sizeof *trial_labels * n);
    int *counts = malloc(sizeof *counts * k);
    if (!trial || !dist || !trial_labels || !counts) {
        free(trial), free(dist), free(trial_labels), free(counts);
        return sf_fail(err, SF_ERR_NOMEM, "k-means: out of memory");
    }
    uint64_t rng = opts->seed;
    double best = DBL_MAX;
    for (int r = 0; r < restarts; r++) {
        seed_plus_plus(X, n, d, k, &rng, trial, dist);
        double in = lloyd(X, n, d, k, opts->max_iter, trial, trial_labels,
                          counts, dist);
        if (in < best) {
            best = in;
            memcpy(centres, trial, sizeof *trial * (size_t)k * d);
            memcpy(labels, trial_labels, sizeof *labels * n);
        }
    }
    if (inertia)
        *inertia = best;
    free(trial), free(dist), free(trial_labels), free(counts);
    return SF_OK;
}
