#include "baselines.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "linalg.h"

void vertex_errors(const double *a, const double *b, int nv, double *mean, double *max)
{
    double s = 0, mx = 0;
    for (int v = 0; v < nv; v++) {
        double e = sqrt((a[3 * v] - b[3 * v]) * (a[3 * v] - b[3 * v]) +
                        (a[3 * v + 1] - b[3 * v + 1]) * (a[3 * v + 1] - b[3 * v + 1]) +
                        (a[3 * v + 2] - b[3 * v + 2]) * (a[3 * v + 2] - b[3 * v + 2]));
        s += e;
        mx = e > mx ? e : mx;
    }
    *mean = s / nv;
    *max = mx;
}

int loo_without_poses(const sf_character *c, const int *out, int n_out, sf_character *sub)
{
    size_t V3 = 3 * (size_t)c->n_vertices;
    *sub = *c;
    sub->n_poses = c->n_poses;
    for (int p = 0; p < c->n_poses; p++)
        for (int k = 0; k < n_out; k++)
            if (out[k] == p) {
                sub->n_poses--;
                break;
            }
    sub->poses = malloc(sizeof *sub->poses * V3 * (size_t)(sub->n_poses ? sub->n_poses : 1));
    if (!sub->poses)
        return 0;
    for (int p = 0, q = 0; p < c->n_poses; p++) {
        int kept = 1;
        for (int k = 0; k < n_out; k++)
            kept &= out[k] != p;
        if (kept)
            memcpy(sub->poses + V3 * q++, c->poses + V3 * p, sizeof *sub->poses * V3);
    }
    return 1;
}

int loo_without_pose(const sf_character *c, int out, sf_character *sub)
{
    return loo_without_poses(c, &out, 1, sub);
}

void baseline_least_squares(const sf_character *sub, const double *fps,
                                   const double *target_fps,
                                   const unsigned char *obs, double *mesh)
{
    int F3 = 3 * sub->n_features, n = sub->n_poses - 1, m = 0;
    size_t V3 = 3 * (size_t)sub->n_vertices;
    for (int j = 0; j < F3; j++)
        m += obs[j];
    double *A = malloc(sizeof *A * (size_t)m * n), *b = malloc(sizeof *b * (m > n ? m : n));
    double *s = malloc(sizeof *s * n);
    for (int j = 0, r = 0; j < F3; j++) {
        if (!obs[j])
            continue;
        for (int i = 0; i < n; i++)
            A[(size_t)r * n + i] = fps[(size_t)(i + 1) * F3 + j] - fps[j];
        b[r++] = target_fps[j] - fps[j];
    }
    double *At = malloc(sizeof *At * (size_t)m * n);
    memcpy(At, A, sizeof *At * (size_t)m * n);
    /* Minimum-norm least squares via pseudo-inverse: w = V Σ⁺ Uᵀ b. */
    double *U = malloc(sizeof *U * (size_t)m * n), *Vt = malloc(sizeof *Vt * (size_t)n * n);
    la_svd_thin(m, n, At, s, U, Vt);
    double *c = calloc(n, sizeof *c), *w = calloc(n, sizeof *w);
    for (int k = 0; k < n; k++) {
        if (s[k] <= 1e-9 * s[0])
            continue;
        double d = 0.0;
        for (int r = 0; r < m; r++)
            d += U[(size_t)r * n + k] * b[r];
        c[k] = d / s[k];
    }
    for (int i = 0; i < n; i++)
        for (int k = 0; k < n; k++)
            w[i] += Vt[(size_t)k * n + i] * c[k];
    memcpy(mesh, sub->poses, sizeof *mesh * V3);
    for (int i = 0; i < n; i++)
        for (size_t j = 0; j < V3; j++)
            mesh[j] += w[i] * (sub->poses[(i + 1) * V3 + j] - sub->poses[j]);
    free(A), free(b), free(s), free(At), free(U), free(Vt), free(c), free(w);
}

int baseline_nearest_pose(const double *fps, int n, int F3, const double *target,
                        const unsigned char *obs)
{
    int best = 0;
    double bd = DBL_MAX;
    for (int p = 0; p < n; p++) {
        double d = 0.0;
        for (int j = 0; j < F3; j++)
            if (obs[j]) {
                double t = fps[(size_t)p * F3 + j] - target[j];
                d += t * t;
            }
        if (d < bd) {
            bd = d;
            best = p;
        }
    }
    return best;
}

