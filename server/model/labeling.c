#include "labeling.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "labeling_internal.h"

#define SIGMA_S 0.3          /* paper: transition width in FP steps */
#define GAMMA_ACROSS 1000.0  /* paper: "large" path length across groups */
#define SPREAD_FLOOR 0.01    /* cm²: per-FP Gaussians are at least this wide */
#define MAX_RUN 64           /* FPs in one sketchable group (checked at init) */
#define MAX_COORD SF_MAX_COORD_CM /* cm: stroke coordinates beyond this are refused */

const char *sf_method_name(sf_method m)
{
    return m == SF_METHOD_PAPER ? "paper" : "default";
}

sf_code sf_method_parse(const char *name, sf_method *m, sf_error *err)
{
    if (strcmp(name, "default") == 0)
        *m = SF_METHOD_DEFAULT;
    else if (strcmp(name, "paper") == 0)
        *m = SF_METHOD_PAPER;
    else
        return sf_fail(err, SF_ERR_INVALID, "unknown method '%s' (default, paper)", name);
    return SF_OK;
}

void sf_labeler_free(sf_labeler *l)
{
    free(l->state_of_fp);
    free(l->log_trans);
    free(l->fp_mean);
    free(l->fp_cov);
    free(l->fp_radius);
    free(l->fp_normal);
    free(l->order_up_y);
    lab_front_obs_free(l);
    free(l->runs);
    free(l->run_states);
    memset(l, 0, sizeof *l);
}

/* Steps between two FPs of one group along its path (around it for loops). */
static int path_steps(const sf_feature_group *g, int order_a, int order_b)
{
    int d = abs(order_a - order_b);
    return g->closed && g->count - d < d ? g->count - d : d;
}

static void build_transitions(sf_labeler *l)
{
    const sf_character *c = &l->model->character;
    int n = l->n_states;
    for (int a = 0; a < n; a++) {
        const sf_feature *fa = &c->features[l->model->sketchable[a]];
        double *row = l->log_trans + (size_t)a * n;
        for (int b = 0; b < n; b++) {
            const sf_feature *fb = &c->features[l->model->sketchable[b]];
            double gamma = fa->group == fb->group
                               ? path_steps(&c->groups[fa->group], fa->order, fb->order)
                               : GAMMA_ACROSS;
            double z = (gamma - 1.0) / SIGMA_S;
            row[b] = -0.5 * z * z;
        }
        double lse = -INFINITY, mx = -INFINITY;
        for (int b = 0; b < n; b++)
            mx = row[b] > mx ? row[b] : mx;
        double s = 0.0;
        for (int b = 0; b < n; b++)
            s += exp(row[b] - mx);
        lse = mx + log(s);
        for (int b = 0; b < n; b++)
            row[b] -= lse;
    }
}

/* Every run of ≥ 2 consecutive FPs of every sketchable group, both ways. */
static int build_runs(sf_labeler *l)
{
    const sf_character *c = &l->model->character;
    size_t cap_runs = 0, cap_states = 0; /* n ≤ MAX_RUN per group, checked by the caller */
    for (int g = 0; g < c->n_groups; g++)
        if (c->groups[g].sketchable) {
            size_t n = (size_t)c->groups[g].count;
            cap_runs += 2 * n * n;
            cap_states += 2 * n * n * n;
        }
    l->runs = malloc(sizeof *l->runs * (cap_runs + 1));
    l->run_states = malloc(sizeof *l->run_states * (cap_states + 1));
    if (!l->runs || !l->run_states)
        return 0;
    int used = 0;
    for (int g = 0; g < c->n_groups; g++) {
        const sf_feature_group *gr = &c->groups[g];
        if (!gr->sketchable)
            continue;
        int n = gr->count;
        for (int start = 0; start < n; start++)
            for (int dir = -1; dir <= 1; dir += 2)
                for (int len = 2; len <= n; len++) {
                    if (!gr->closed && (start + dir * (len - 1) < 0 || start + dir * (len - 1) >= n))
                        continue;
                    sf_run *r = &l->runs[l->n_runs++];
                    r->group = g;
                    r->first = used;
                    r->length = len;
                    for (int j = 0; j < len; j++) {
                        int order = ((start + dir * j) % n + n) % n;
                        l->run_states[used++] = l->state_of_fp[gr->first + order];
                    }
                }
    }
    return 1;
}

sf_reading sf_run_reading(const sf_labeler *l, int r)
{
    const sf_run *run = &l->runs[r];
    const sf_character *c = &l->model->character;
    const int *st = l->run_states + run->first;
    int a = l->model->sketchable[st[0]], b = l->model->sketchable[st[run->length - 1]];
    const sf_feature_group *g = &c->groups[run->group];
    int n = g->count, o0 = a - g->first, o1 = l->model->sketchable[st[1]] - g->first;
    int forward = ((o1 - o0) % n + n) % n == 1;
    return (sf_reading){.group = run->group, .first = forward ? a : b, .last = forward ? b : a};
}

int sf_reading_fps(const sf_character *c, const sf_reading *r, int *fps)
{
    const sf_feature_group *g = &c->groups[r->group];
    int n = 0;
    for (int f = r->first; n < g->count; f = f + 1 < g->first + g->count ? f + 1 : g->first) {
        fps[n++] = f;
        if (f == r->last)
            break;
    }
    return n;
}

sf_reading sf_reading_of_sequence(const sf_character *c, int first, int second, int last)
{
    int group = c->features[first].group;
    const sf_feature_group *g = &c->groups[group];
    int forward = g->closed ? second < 0 || (second - first + g->count) % g->count == 1
                            : last >= first;
    return forward ? (sf_reading){.group = group, .first = first, .last = last}
                   : (sf_reading){.group = group, .first = last, .last = first};
}

sf_code sf_labeler_init(sf_labeler *l, const sf_model *m, sf_error *err)
{
    memset(l, 0, sizeof *l);
    l->reach_cm = SF_STROKE_REACH_CM;
    const sf_character *c = &m->character;
    int n = m->n_sketchable, np = c->n_poses, F3 = 3 * c->n_features;
    l->model = m;
    l->n_states = n;
    l->state_of_fp = malloc(sizeof *l->state_of_fp * c->n_features);
    l->log_trans = malloc(sizeof *l->log_trans * (size_t)n * n);
    l->fp_mean = calloc((size_t)n * 3, sizeof *l->fp_mean);
    l->fp_cov = calloc((size_t)n * 9, sizeof *l->fp_cov);
    l->fp_radius = calloc(n, sizeof *l->fp_radius);
    l->fp_normal = malloc(sizeof *l->fp_normal * 3 * (n + 1));
    double *normals = malloc(sizeof *normals * 3 * c->n_features);
    if (!l->state_of_fp || !l->log_trans || !l->fp_mean || !l->fp_cov || !l->fp_radius ||
        !l->fp_normal || !normals) {
        free(normals);
        sf_labeler_free(l);
        return sf_fail(err, SF_ERR_NOMEM, "labeler: out of memory");
    }
    for (int g = 0; g < c->n_groups; g++)
        if (c->groups[g].sketchable && c->groups[g].count > MAX_RUN) {
            free(normals);
            sf_labeler_free(l);
            return sf_fail(err, SF_ERR_INVALID, "group '%s' has %d FPs; at most %d can be sketched",
                           c->groups[g].name, c->groups[g].count, MAX_RUN);
        }
    for (int f = 0; f < c->n_features; f++)
        l->state_of_fp[f] = -1;
    sf_model_feature_normals(m, normals);
    for (int s = 0; s < n; s++)
        memcpy(l->fp_normal + 3 * s, normals + 3 * m->sketchable[s], sizeof(double) * 3);
    free(normals);
    for (int s = 0; s < n; s++) {
        int f = m->sketchable[s];
        l->state_of_fp[f] = s;
        double *mu = l->fp_mean + 3 * s, *S = l->fp_cov + 9 * s;
        for (int p = 0; p < np; p++)
            for (int j = 0; j < 3; j++)
                mu[j] += m->fp_poses[(size_t)p * F3 + 3 * f + j] / np;
        for (int p = 0; p < np; p++) {
            const double *x = m->fp_poses + (size_t)p * F3 + 3 * f;
            double r2 = 0.0;
            for (int a = 0; a < 3; a++) {
                r2 += (x[a] - mu[a]) * (x[a] - mu[a]);
                for (int b = 0; b < 3; b++)
                    S[3 * a + b] += (x[a] - mu[a]) * (x[b] - mu[b]) / np;
            }
            if (sqrt(r2) > l->fp_radius[s])
                l->fp_radius[s] = sqrt(r2);
        }
    }
    for (int g = 0; g < c->n_groups; g++)
        for (int j = 0; c->groups[g].sketchable && j < c->groups[g].count; j++)
            if (l->state_of_fp[c->groups[g].first + j] < 0) {
                sf_labeler_free(l);
                return sf_fail(err, SF_ERR_INVALID,
                               "group '%s' is sketchable but its FP %d is not",
                               c->groups[g].name, c->groups[g].first + j);
            }
    build_transitions(l);
    static const double up_y[3] = {0, 1, 0};
    if (!(l->order_up_y = malloc(sizeof *l->order_up_y * ((size_t)n * n + 1))) || !build_runs(l)) {
        sf_labeler_free(l);
        return sf_fail(err, SF_ERR_NOMEM, "labeler: out of memory");
    }
    lab_order_margins(l, up_y, l->order_up_y);
    sf_code rc = lab_front_obs_build(l, err);
    if (rc != SF_OK)
        sf_labeler_free(l);
    return rc;
}

void sf_stroke_labels_free(sf_stroke_labels *s)
{
    free(s->point_feature);
    free(s->placed);
    free(s->curve);
    memset(s, 0, sizeof *s);
}
void lab_project_gauss(const sf_view *v, const double *mu3, const double *S3,
                       double extra, gauss2 *g)
{
    const double *P[2] = {v->right, v->up};
    double S[2][2];
    for (int a = 0; a < 2; a++) {
        g->mu[a] = P[a][0] * mu3[0] + P[a][1] * mu3[1] + P[a][2] * mu3[2];
        for (int b = 0; b < 2; b++) {
            double s = 0.0;
            for (int i = 0; i < 3; i++)
                for (int j = 0; j < 3; j++)
                    s += P[a][i] * S3[3 * i + j] * P[b][j];
            S[a][b] = s;
        }
    }
    S[0][0] += extra;
    S[1][1] += extra;
    double det = S[0][0] * S[1][1] - S[0][1] * S[1][0];
    if (!(det > 1e-300))
        det = 1e-300;
    g->inv[0] = S[1][1] / det;
    g->inv[1] = -S[0][1] / det;
    g->inv[2] = S[0][0] / det;
    g->log_norm = -LOG_2PI - 0.5 * log(det);
}

sf_code lab_alloc_labels(sf_stroke_labels *out, int n_points, int n_placed,
                         sf_error *err)
{
    out->n_points = n_points;
    out->point_feature = malloc(sizeof *out->point_feature * n_points);
    out->placed = calloc(n_placed + 1, sizeof *out->placed);
    if (!out->point_feature || !out->placed) {
        sf_stroke_labels_free(out);
        return sf_fail(err, SF_ERR_NOMEM, "labeling: out of memory");
    }
    return SF_OK;
}

static sf_code check_stroke(const sf_stroke *st, sf_error *err)
{
    int n = st->n;
    if (n < 2)
        return sf_fail(err, SF_ERR_INVALID, "a stroke needs at least 2 points (has %d)", n);
    if (n > SF_STROKE_MAX_POINTS)
        return sf_fail(err, SF_ERR_INVALID, "a stroke has at most %d points (has %d)",
                       SF_STROKE_MAX_POINTS, n);
    double len = 0.0;
    for (int t = 0; t < n; t++) {
        if (!isfinite(st->uv[2 * t]) || !isfinite(st->uv[2 * t + 1]))
            return sf_fail(err, SF_ERR_INVALID, "point %d is not a finite number", t);
        if (fabs(st->uv[2 * t]) > MAX_COORD || fabs(st->uv[2 * t + 1]) > MAX_COORD)
            return sf_fail(err, SF_ERR_INVALID, "point %d is beyond ±%g cm", t, MAX_COORD);
        if (t > 0)
            len += dist2d(st->uv[2 * t] - st->uv[2 * t - 2], st->uv[2 * t + 1] - st->uv[2 * t - 1]);
    }
    if (!(len > 1e-6))
        return sf_fail(err, SF_ERR_INVALID, "stroke has zero length");
    return SF_OK;
}

/* A forced reading the character has: a sketchable group of 2 FPs or
 * more, first and last two of its FPs (any two: an open group's stretch
 * between them, a closed group's from first round to last). */
static sf_code check_reading(const sf_labeler *l, const sf_reading *r, sf_error *err)
{
    const sf_character *c = &l->model->character;
    if (r->group >= c->n_groups)
        return sf_fail(err, SF_ERR_INVALID, "forced reading: no feature group %d", r->group);
    const sf_feature_group *g = &c->groups[r->group];
    if (!g->sketchable || g->count < 2)
        return sf_fail(err, SF_ERR_INVALID, "forced reading: group %s cannot be sketched", g->name);
    const int ends[2] = {r->first, r->last};
    for (int e = 0; e < 2; e++)
        if (ends[e] < 0 || ends[e] >= c->n_features)
            return sf_fail(err, SF_ERR_INVALID, "forced reading: FP index %d out of range", ends[e]);
        else if (ends[e] < g->first || ends[e] >= g->first + g->count)
            return sf_fail(err, SF_ERR_INVALID,
                           "forced reading: FP %s is not of group %s (its FPs: %s to %s)",
                           c->features[ends[e]].id, g->name, c->features[g->first].id,
                           c->features[g->first + g->count - 1].id);
    if (r->first == r->last)
        return sf_fail(err, SF_ERR_INVALID,
                       "forced reading: a run of %s needs two FPs (first and last are both %s)",
                       g->name, c->features[r->first].id);
    return SF_OK;
}

sf_code sf_label_strokes(const sf_labeler *l, const sf_view *view,
                         const sf_stroke *strokes, int n_strokes, sf_method method,
                         sf_stroke_labels *out, sf_error *err)
{
    return sf_label_strokes_forced(l, view, strokes, n_strokes, method, NULL, 1, out, err);
}

sf_code sf_label_strokes_forced(const sf_labeler *l, const sf_view *view,
                                const sf_stroke *strokes, int n_strokes, sf_method method,
                                const sf_reading *forced, int alternatives, sf_stroke_labels *out, sf_error *err)
{
    sf_error local;
    if (!err)
        err = &local; /* messages are prefixed with the stroke below */
    memset(out, 0, sizeof *out * n_strokes);
    int S = l->n_states;
    gauss2 *g = malloc(sizeof *g * S);
    if (!g)
        return sf_fail(err, SF_ERR_NOMEM, "labeling: out of memory");
    for (int s = 0; s < S; s++)
        lab_project_gauss(view, l->fp_mean + 3 * s, l->fp_cov + 9 * s, SPREAD_FLOOR, &g[s]);
    sf_code rc = SF_OK;
    for (int k = 0; k < n_strokes && rc == SF_OK; k++) {
        if ((rc = check_stroke(&strokes[k], err)) != SF_OK) {
            char why[sizeof err->message];
            memcpy(why, err->message, sizeof why);
            rc = sf_fail(err, rc, "stroke %d: %s", k, why);
            break;
        }
        /* Refuse a stroke far from every FP's range of motion in this view. */
        double nearest = INFINITY;
        for (int s = 0; s < S; s++)
            for (int t = 0; t < strokes[k].n; t++) {
                double d = dist2d(strokes[k].uv[2 * t] - g[s].mu[0],
                                 strokes[k].uv[2 * t + 1] - g[s].mu[1]) - l->fp_radius[s];
                nearest = d < nearest ? d : nearest;
            }
        if (nearest > SF_STROKE_FAR_CM)
            rc = sf_fail(err, SF_ERR_INVALID,
                         "stroke %d: %.1f cm from every sketchable feature point's range",
                         k, nearest);
    }
    int any_forced = 0;
    for (int k = 0; forced && k < n_strokes && rc == SF_OK; k++) {
        if (forced[k].group < 0)
            continue;
        any_forced = 1;
        if (method == SF_METHOD_PAPER) {
            rc = sf_fail(err, SF_ERR_INVALID,
                         "stroke %d: a forced reading needs the default method", k);
        } else if ((rc = check_reading(l, &forced[k], err)) != SF_OK) {
            char why[sizeof err->message];
            memcpy(why, err->message, sizeof why);
            rc = sf_fail(err, rc, "stroke %d: %s", k, why);
        }
    }
    if (!any_forced)
        forced = NULL;
    if (rc == SF_OK && method == SF_METHOD_PAPER)
        for (int k = 0; k < n_strokes && rc == SF_OK; k++)
            rc = lab_label_paper(l, view, strokes[k].uv, strokes[k].n, &out[k], err);
    else if (rc == SF_OK)
        rc = lab_label_runs(l, view, strokes, n_strokes, g, forced, alternatives, out, err);
    if (rc != SF_OK)
        for (int k = 0; k < n_strokes; k++)
            sf_stroke_labels_free(&out[k]);
    free(g);
    return rc;
}

void sf_stroke_curve_tangent(const sf_stroke_labels *s, double arc, double tangent[2])
{
    double acc = 0.0;
    int seg = s->curve_n - 2;
    for (int i = 0; i + 1 < s->curve_n; i++) {
        double len = dist2d(s->curve[2 * i + 2] - s->curve[2 * i], s->curve[2 * i + 3] - s->curve[2 * i + 1]);
        if (acc + len >= arc) {
            seg = i;
            break;
        }
        acc += len;
    }
    /* Chord over the neighbouring segments: smoother than one segment. */
    int a = seg > 0 ? seg - 1 : 0, b = seg + 2 < s->curve_n ? seg + 2 : s->curve_n - 1;
    double tx = s->curve[2 * b] - s->curve[2 * a], ty = s->curve[2 * b + 1] - s->curve[2 * a + 1];
    double n = dist2d(tx, ty);
    tangent[0] = n > 0 ? tx / n : 1.0;
    tangent[1] = n > 0 ? ty / n : 0.0;
}

void sf_stroke_curve_nearest(const sf_stroke_labels *s, const double uv[2],
                             double lo, double hi, double out[2],
                             double tangent[2], double *arc)
{
    double best = INFINITY, acc = 0.0;
    for (int i = 0; i + 1 < s->curve_n; i++) {
        const double *a = s->curve + 2 * i, *b = a + 2;
        double dx = b[0] - a[0], dy = b[1] - a[1], len2 = dx * dx + dy * dy, len = sqrt(len2);
        double t = len2 > 0 ? ((uv[0] - a[0]) * dx + (uv[1] - a[1]) * dy) / len2 : 0.0;
        /* Clamp to the segment and to the allowed arc range. */
        double t_lo = len > 0 ? (lo - acc) / len : 0.0, t_hi = len > 0 ? (hi - acc) / len : 0.0;
        if (t_lo > 1.0 || t_hi < 0.0 || (len == 0.0 && (acc < lo || acc > hi))) {
            acc += len;
            continue;
        }
        t = t < 0 ? 0 : t > 1 ? 1 : t;
        t = t < t_lo ? t_lo : t > t_hi ? t_hi : t;
        double px = a[0] + t * dx, py = a[1] + t * dy, d = dist2d(uv[0] - px, uv[1] - py);
        if (d < best) {
            best = d;
            out[0] = px;
            out[1] = py;
            *arc = acc + t * len;
        }
        acc += len;
    }
    if (best == INFINITY) { /* empty range: the nearer end of it */
        *arc = lo;
        out[0] = s->curve[0], out[1] = s->curve[1];
    }
    sf_stroke_curve_tangent(s, *arc, tangent);
}
