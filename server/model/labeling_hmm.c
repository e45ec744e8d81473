/* The paper's labelling (SF_METHOD_PAPER): an HMM over the sketchable FPs
 * solved by Viterbi, as labeling.h describes. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "labeling_internal.h"

sf_code lab_label_paper(const sf_labeler *l, const sf_view *view, const double *uv,
                        int n, sf_stroke_labels *out, sf_error *err)
{
    const sf_model *m = l->model;
    int S = l->n_states;
    gauss2 *g = malloc(sizeof *g * S);
    double *lr = malloc(sizeof *lr * (size_t)n * S);   /* log responsibilities */
    double *delta = malloc(sizeof *delta * 2 * S);
    int *back = malloc(sizeof *back * (size_t)n * S);
    int *path = malloc(sizeof *path * n);
    sf_code rc = SF_OK;
    if (!g || !lr || !delta || !back || !path) {
        rc = sf_fail(err, SF_ERR_NOMEM, "labeling: out of memory");
        goto done;
    }
    for (int s = 0; s < S; s++) {
        lab_project_gauss(view, m->emission.means + 3 * s, m->emission.covs + 9 * s, 0.0, &g[s]);
        g[s].log_norm += log(m->emission.weights[s] > 0 ? m->emission.weights[s] : 1e-300);
    }
    for (int t = 0; t < n; t++) {
        double *row = lr + (size_t)t * S, mx = -INFINITY, sum = 0.0;
        for (int s = 0; s < S; s++) {
            row[s] = g[s].log_norm - 0.5 * lab_maha2(&g[s], uv + 2 * t);
            mx = row[s] > mx ? row[s] : mx;
        }
        for (int s = 0; s < S; s++)
            sum += exp(row[s] - mx);
        for (int s = 0; s < S; s++)
            row[s] -= mx + log(sum);
    }
    /* Initial distribution: the first point's responsibilities, one-hot
     * where the most responsible FP is a boundary FP. */
    int first = 0;
    for (int s = 1; s < S; s++)
        if (lr[s] > lr[first])
            first = s;
    int boundary = m->character.features[m->sketchable[first]].boundary;
    double *cur = delta, *nxt = delta + S;
    for (int s = 0; s < S; s++)
        cur[s] = boundary ? (s == first ? 0.0 : -INFINITY) : lr[s];
    for (int t = 1; t < n; t++) {
        for (int s = 0; s < S; s++) {
            int arg = 0;
            double best = -INFINITY;
            for (int r = 0; r < S; r++) {
                double v = cur[r] + l->log_trans[(size_t)r * S + s];
                if (v > best) {
                    best = v;
                    arg = r;
                }
            }
            nxt[s] = best + lr[(size_t)t * S + s];
            back[(size_t)t * S + s] = arg;
        }
        double *tmp = cur;
        cur = nxt;
        nxt = tmp;
    }
    int s_end = 0;
    for (int s = 1; s < S; s++)
        if (cur[s] > cur[s_end])
            s_end = s;
    path[n - 1] = s_end;
    for (int t = n - 1; t > 0; t--)
        path[t - 1] = back[(size_t)t * S + path[t]];
    if ((rc = lab_alloc_labels(out, n, S, err)) != SF_OK)
        goto done;
    /* Of several points on one FP keep the one with the highest emission. */
    for (int s = 0; s < S; s++) {
        int arg = -1;
        for (int t = 0; t < n; t++)
            if (path[t] == s && (arg < 0 || lr[(size_t)t * S + s] > lr[(size_t)arg * S + s]))
                arg = t;
        if (arg < 0)
            continue;
        sf_placed_fp *p = &out->placed[out->n_placed++];
        p->feature = m->sketchable[s];
        p->uv[0] = uv[2 * arg];
        p->uv[1] = uv[2 * arg + 1];
        p->weight = exp(lr[(size_t)arg * S + s]);
    }
    for (int t = 0; t < n; t++)
        out->point_feature[t] = m->sketchable[path[t]];
    out->group = m->character.features[m->sketchable[path[0]]].group;
done:
    free(g), free(lr), free(delta), free(back), free(path);
    return rc;
}
