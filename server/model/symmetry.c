#include "symmetry.h"

#include <math.h>
#include <string.h>

#include "model.h"

/* An FP this close to the plane (cm) is on the midline. */
#define MIDLINE_CM 0.3

static double plane_of(const sf_model *m)
{
    double c = 0.0;
    for (int f = 0; f < m->character.n_features; f++)
        c += m->fp_poses[3 * f];
    return c / m->character.n_features;
}

int sf_symmetry_side(const sf_model *m, double plane_x, int f)
{
    double d = m->fp_poses[3 * f] - plane_x;
    return d > MIDLINE_CM ? 1 : d < -MIDLINE_CM ? -1 : 0;
}

sf_code sf_symmetry_pairs(const sf_model *m, int *pair, double *plane_x, sf_error *err)
{
    const sf_character *c = &m->character;
    const double *n = m->fp_poses;
    double x0 = plane_of(m);
    for (int f = 0; f < c->n_features; f++) {
        double image[3] = {2 * x0 - n[3 * f], n[3 * f + 1], n[3 * f + 2]}, best = INFINITY;
        int g = -1;
        for (int k = 0; k < c->n_features; k++) {
            double d = hypot(hypot(n[3 * k] - image[0], n[3 * k + 1] - image[1]), n[3 * k + 2] - image[2]);
            if (d < best)
                best = d, g = k;
        }
        int side = sf_symmetry_side(m, x0, f);
        if (best > SF_SYMMETRY_TOLERANCE_CM || (side == 0) != (g == f))
            return sf_fail(err, SF_ERR_INVALID,
                           "the character is not symmetric: the mirror image of FP %s (%s) is "
                           "%.2f cm from the nearest FP", c->features[f].id, c->features[f].name,
                           best);
        pair[f] = g;
    }
    for (int f = 0; f < c->n_features; f++)
        if (pair[pair[f]] != f)
            return sf_fail(err, SF_ERR_INVALID,
                           "the character is not symmetric: FPs %s and %s mirror onto the same FP",
                           c->features[f].id, c->features[pair[pair[f]]].id);
    if (plane_x)
        *plane_x = x0;
    return SF_OK;
}

void sf_symmetry_mirror(const sf_model *m, const int *pair, double plane_x, int side,
                        const double *fps, double *out)
{
    const double *n = m->fp_poses;
    int nf = m->character.n_features;
    memmove(out, fps, sizeof *out * 3 * (size_t)nf);
    for (int f = 0; f < nf; f++) {
        if (sf_symmetry_side(m, plane_x, f) != side)
            continue;
        int p = pair[f];
        out[3 * f] = n[3 * f] - (fps[3 * p] - n[3 * p]);
        out[3 * f + 1] = n[3 * f + 1] + (fps[3 * p + 1] - n[3 * p + 1]);
        out[3 * f + 2] = n[3 * f + 2] + (fps[3 * p + 2] - n[3 * p + 2]);
    }
}
