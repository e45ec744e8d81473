#include "labeling.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "completion.h"

#define SIGMA_S 0.3          /* paper: transition width in FP steps */
#define GAMMA_ACROSS 1000.0  /* paper: "large" path length across groups */
#define SPREAD_FLOOR 0.01    /* cm²: per-FP Gaussians are at least this wide */
#define STROKE_NOISE 0.01    /* cm²: sketched position noise in the joint search */
#define MAX_RUN 64           /* FPs in one sketchable group (checked at init) */
#define MAX_COORD 1e6        /* cm: stroke coordinates beyond this are refused */
#define HIDDEN_COS -0.2      /* FP normal·view direction below this: facing away */
#define LOG_2PI 1.8378770664093453

/* hypot() guards against overflow, which coordinates bounded by MAX_COORD
 * cannot reach, and is slow. */
static inline double dist2d(double dx, double dy)
{
    return sqrt(dx * dx + dy * dy);
}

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

sf_code sf_labeler_init(sf_labeler *l, const sf_model *m, sf_error *err)
{
    memset(l, 0, sizeof *l);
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
    if (!build_runs(l)) {
        sf_labeler_free(l);
        return sf_fail(err, SF_ERR_NOMEM, "labeler: out of memory");
    }
    return SF_OK;
}

void sf_stroke_labels_free(sf_stroke_labels *s)
{
    free(s->point_feature);
    free(s->placed);
    free(s->curve);
    memset(s, 0, sizeof *s);
}

/* A 3-D Gaussian seen in the view: mean (u, v) and the inverse of its 2×2
 * covariance, plus log of the normaliser. */
typedef struct gauss2 {
    double mu[2], inv[3]; /* inv: [a b; b c] as a, b, c */
    double log_norm;
} gauss2;

static void project_gauss(const sf_view *v, const double *mu3, const double *S3,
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

static double maha2(const gauss2 *g, const double *p)
{
    double dx = p[0] - g->mu[0], dy = p[1] - g->mu[1];
    return g->inv[0] * dx * dx + 2.0 * g->inv[1] * dx * dy + g->inv[2] * dy * dy;
}

static sf_code alloc_labels(sf_stroke_labels *out, int n_points, int n_placed,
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

/* ---- the paper's HMM ---- */

static sf_code label_paper(const sf_labeler *l, const sf_view *view,
                           const double *uv, int n, sf_stroke_labels *out,
                           sf_error *err)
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
        project_gauss(view, m->emission.means + 3 * s, m->emission.covs + 9 * s, 0.0, &g[s]);
        g[s].log_norm += log(m->emission.weights[s] > 0 ? m->emission.weights[s] : 1e-300);
    }
    for (int t = 0; t < n; t++) {
        double *row = lr + (size_t)t * S, mx = -INFINITY, sum = 0.0;
        for (int s = 0; s < S; s++) {
            row[s] = g[s].log_norm - 0.5 * maha2(&g[s], uv + 2 * t);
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
    if ((rc = alloc_labels(out, n, S, err)) != SF_OK)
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

/* ---- default: runs placed by arc length, decoded jointly ---- */

/* A stroke prepared for matching: resampled by arc length at about
 * RESAMPLE_CM and smoothed, so its length and shape are not inflated by
 * jitter. */
typedef struct prepared {
    int n;
    double *uv, *cum; /* n×2 points, cumulative length */
    double len;
    double raw_len;
    const double *raw_uv;
    int raw_n;
} prepared;

#define RESAMPLE_CM 0.25
#define CANDIDATES 20      /* hypotheses per stroke kept for the joint search */
#define W_INDEP 0.5       /* weight of the per-FP term in the joint objective */
#define CONFLICT 1000.0   /* two strokes claiming one FP (other than shared ends) */

/* Point at arc length s along a polyline (cum: cumulative lengths). */
static void polyline_at(const double *uv, const double *cum, int n, double s,
                        double *out)
{
    int lo = 0, hi = n - 1;
    if (s <= 0.0) {
        out[0] = uv[0], out[1] = uv[1];
        return;
    }
    if (s >= cum[n - 1]) {
        out[0] = uv[2 * (n - 1)], out[1] = uv[2 * (n - 1) + 1];
        return;
    }
    while (hi - lo > 1) {
        int mid = (lo + hi) / 2;
        if (cum[mid] <= s)
            lo = mid;
        else
            hi = mid;
    }
    double seg = cum[hi] - cum[lo], a = seg > 0 ? (s - cum[lo]) / seg : 0.0;
    out[0] = uv[2 * lo] + a * (uv[2 * hi] - uv[2 * lo]);
    out[1] = uv[2 * lo + 1] + a * (uv[2 * hi + 1] - uv[2 * lo + 1]);
}

static void cumulative(const double *uv, int n, double *cum)
{
    cum[0] = 0.0;
    for (int t = 1; t < n; t++)
        cum[t] = cum[t - 1] + dist2d(uv[2 * t] - uv[2 * t - 2], uv[2 * t + 1] - uv[2 * t - 1]);
}

static int prepare(const double *uv, int n, prepared *p)
{
    memset(p, 0, sizeof *p);
    p->raw_uv = uv;
    p->raw_n = n;
    double *raw_cum = malloc(sizeof *raw_cum * n);
    if (!raw_cum)
        return 0;
    cumulative(uv, n, raw_cum);
    p->raw_len = raw_cum[n - 1];
    int m = (int)(p->raw_len / RESAMPLE_CM) + 1;
    m = m < 8 ? 8 : m > 256 ? 256 : m;
    p->n = m;
    p->uv = malloc(sizeof *p->uv * 2 * m);
    p->cum = malloc(sizeof *p->cum * m);
    double *tmp = malloc(sizeof *tmp * 2 * m);
    if (!p->uv || !p->cum || !tmp) {
        free(raw_cum), free(tmp);
        return 0;
    }
    for (int i = 0; i < m; i++)
        polyline_at(uv, raw_cum, n, p->raw_len * i / (m - 1), p->uv + 2 * i);
    for (int pass = 0; pass < 2; pass++) {
        memcpy(tmp, p->uv, sizeof *tmp * 2 * m);
        for (int i = 1; i + 1 < m; i++)
            for (int j = 0; j < 2; j++)
                p->uv[2 * i + j] = 0.25 * tmp[2 * i - 2 + j] + 0.5 * tmp[2 * i + j] +
                                   0.25 * tmp[2 * i + 2 + j];
    }
    cumulative(p->uv, m, p->cum);
    p->len = p->cum[m - 1];
    free(raw_cum), free(tmp);
    return 1;
}

static void release(prepared *p)
{
    free(p->uv);
    free(p->cum);
}

/* Arc-length fractions of a run's FPs along its mean shape in this view;
 * returns the run's length (0 if degenerate). */
static double run_fractions(const sf_labeler *l, const sf_run *r, const gauss2 *g,
                            double *frac)
{
    const int *st = l->run_states + r->first;
    frac[0] = 0.0;
    for (int j = 1; j < r->length; j++)
        frac[j] = frac[j - 1] + dist2d(g[st[j]].mu[0] - g[st[j - 1]].mu[0],
                                      g[st[j]].mu[1] - g[st[j - 1]].mu[1]);
    double len = frac[r->length - 1];
    if (len < 1e-9)
        return 0.0;
    for (int j = 1; j < r->length; j++)
        frac[j] /= len;
    return len;
}

static double length_term(double stroke_len, double run_len)
{
    double z = (stroke_len - run_len) / (0.25 * run_len + 0.1);
    return z * z;
}

/* One hypothesis for one stroke: a run, its FPs placed on the stroke, its
 * own scores and its observations in information form (per component). */
typedef struct candidate {
    int run;
    double indep, length;
    double *uv;         /* run length × 2 */
    sf_obs_info *info;  /* one per FP-model component, filled on first use */
    int info_ready;
} candidate;

typedef struct stroke_cands {
    int n;
    candidate c[CANDIDATES];
} stroke_cands;

static void free_cands(stroke_cands *sc, int n_strokes, int k)
{
    for (int s = 0; s < n_strokes; s++)
        for (int i = 0; i < sc[s].n; i++) {
            for (int c = 0; c < k && sc[s].c[i].info; c++)
                sf_obs_info_free(&sc[s].c[i].info[c]);
            free(sc[s].c[i].info);
            free(sc[s].c[i].uv);
        }
    free(sc);
}

/* A run with an FP whose surface faces away from the viewer: in a side
 * view the far brow projects onto the near one, and only the near one can
 * be drawn on. */
static int run_hidden(const sf_labeler *l, const sf_run *r, const sf_view *view)
{
    for (int j = 0; j < r->length; j++) {
        const double *n = l->fp_normal + 3 * l->run_states[r->first + j];
        if (n[0] * view->toward[0] + n[1] * view->toward[1] + n[2] * view->toward[2] < HIDDEN_COS)
            return 1;
    }
    return 0;
}

/* Score every run on its own (per-FP plausibility + length) and keep the
 * best CANDIDATES for the joint search; runs facing away only if nothing
 * else fits. */
static sf_code find_candidates(const sf_labeler *l, const sf_view *view,
                               const prepared *p, const gauss2 *g, double *frac,
                               stroke_cands *out, sf_error *err)
{
    const sf_model *m = l->model;
    struct { int run; double indep, length; } top[CANDIDATES];
    int n_top = 0;
    double pt[2];
    for (int pass = 0; pass < 2 && n_top == 0; pass++)
    for (int i = 0; i < l->n_runs; i++) {
        const sf_run *r = &l->runs[i];
        double run_len = run_fractions(l, r, g, frac);
        if (run_len <= 0.0 || (pass == 0 && run_hidden(l, r, view)))
            continue;
        double d2 = 0.0;
        for (int j = 0; j < r->length; j++) {
            polyline_at(p->uv, p->cum, p->n, frac[j] * p->len, pt);
            d2 += maha2(&g[l->run_states[r->first + j]], pt);
        }
        double indep = d2 / r->length, len = length_term(p->len, run_len);
        int pos;
        if (n_top < CANDIDATES)
            pos = n_top++;
        else if (indep + len < top[CANDIDATES - 1].indep + top[CANDIDATES - 1].length)
            pos = CANDIDATES - 1;
        else
            continue;
        while (pos > 0 && top[pos - 1].indep + top[pos - 1].length > indep + len) {
            top[pos] = top[pos - 1];
            pos--;
        }
        top[pos].run = i;
        top[pos].indep = indep;
        top[pos].length = len;
    }
    if (n_top == 0)
        return sf_fail(err, SF_ERR_INVALID, "stroke matches no feature in this view");
    int k = m->fp_model.k;
    for (int i = 0; i < n_top; i++) {
        candidate *c = &out->c[out->n++];
        const sf_run *r = &l->runs[top[i].run];
        c->run = top[i].run;
        c->indep = top[i].indep;
        c->length = top[i].length;
        c->uv = malloc(sizeof *c->uv * 2 * r->length);
        c->info = calloc(k, sizeof *c->info);
        if (!c->uv || !c->info)
            return sf_fail(err, SF_ERR_NOMEM, "labeling: out of memory");
        run_fractions(l, r, g, frac);
        for (int j = 0; j < r->length; j++)
            polyline_at(p->uv, p->cum, p->n, frac[j] * p->len, c->uv + 2 * j);
        for (int comp = 0; comp < k; comp++) {
            sf_code rc = sf_obs_info_init(&c->info[comp], m->fp_model.q, err);
            if (rc != SF_OK)
                return rc;
        }
    }
    return SF_OK;
}

/* One partial labelling in the beam: a candidate for each of the first
 * `depth` strokes (in search order), its observations summed per component,
 * and which FPs it has claimed (1: inside a run, 2: at a run's end). */
typedef struct beam_entry {
    int *choice;
    sf_obs_info *info;   /* per component */
    unsigned char *claim;
    double *pos;         /* n_states×2: where claimed FPs were placed */
    double own, score;
    double maha;         /* the joint Mahalanobis² part of score, unnormalised */
} beam_entry;

/* Order the training poses never break: margin[a][b] = smallest
 * (height of FP a − height of FP b) in the view over the training poses. A
 * clearly positive margin says a is always above b - the inner upper lip
 * never rises over the outer one - and a labelling that reverses such a pair
 * by more than ORDER_TOL is penalised. */
#define ORDER_TOL 0.1   /* cm */
#define ORDER_SCALE 0.1 /* cm: a violation of this much costs 1 */
#define ORDER_MARGIN 0.2 /* cm: only pairs this clearly ordered in training */

typedef struct order_margins {
    int n;
    double *up; /* n×n */
} order_margins;

static int build_margins(const sf_labeler *l, const sf_view *view, order_margins *om)
{
    const sf_model *m = l->model;
    int n = l->n_states, np = m->character.n_poses, F3 = 3 * m->character.n_features;
    om->n = n;
    om->up = malloc(sizeof *om->up * (size_t)n * n);
    double *h = malloc(sizeof *h * (size_t)n * np); /* h[a][p]: height of FP a in pose p */
    if (!om->up || !h) {
        free(h);
        return 0;
    }
    const double *u = view->up;
    for (int a = 0; a < n; a++)
        for (int p = 0; p < np; p++) {
            const double *x = m->fp_poses + (size_t)p * F3 + 3 * m->sketchable[a];
            h[(size_t)a * np + p] = u[0] * x[0] + u[1] * x[1] + u[2] * x[2];
        }
    for (int a = 0; a < n; a++)
        for (int b = 0; b < n; b++) {
            const double *ha = h + (size_t)a * np, *hb = h + (size_t)b * np;
            double mu = INFINITY;
            for (int p = 0; p < np; p++) {
                double d = ha[p] - hb[p];
                mu = d < mu ? d : mu;
            }
            om->up[a * n + b] = mu;
        }
    free(h);
    return 1;
}

#define BEAM 8

/* Whether candidate c can join claims: an FP may be shared only by the
 * ends of two runs (a lip corner closes the upper and the lower lip). */
static int compatible(const sf_labeler *l, const candidate *c, const unsigned char *claim)
{
    const sf_run *r = &l->runs[c->run];
    for (int j = 0; j < r->length; j++) {
        int st = l->run_states[r->first + j], end = j == 0 || j == r->length - 1;
        if (claim[st] && !(end && claim[st] == 2))
            return 0;
    }
    return 1;
}

static void claim_run(const sf_labeler *l, const candidate *c, unsigned char *claim)
{
    const sf_run *r = &l->runs[c->run];
    for (int j = 0; j < r->length; j++) {
        int st = l->run_states[r->first + j], end = j == 0 || j == r->length - 1;
        claim[st] = claim[st] ? 1 : end ? 2 : 1;
    }
}

/* Cost of FP a at pa against FP b at pb: vertical order only - along a
 * lip, placement errors are mostly horizontal, and left/right is settled by
 * the runs themselves. */
static double pair_cost(const order_margins *om, int a, const double *pa, int b,
                        const double *pb)
{
    double d = pa[1] - pb[1], v = 0.0;
    if (om->up[a * om->n + b] > ORDER_MARGIN && d < -ORDER_TOL)
        v = (-d - ORDER_TOL) / ORDER_SCALE;
    else if (om->up[b * om->n + a] > ORDER_MARGIN && -d < -ORDER_TOL)
        v = (d - ORDER_TOL) / ORDER_SCALE;
    return v * v;
}

/* Order cost of adding candidate c to entry e: against the FPs e holds and
 * among c's own FPs. */
static double run_order_cost(const sf_labeler *l, const order_margins *om,
                             const beam_entry *e, const candidate *c)
{
    const sf_run *r = &l->runs[c->run];
    const int *st = l->run_states + r->first;
    double cost = 0.0;
    for (int j = 0; j < r->length; j++) {
        for (int b = 0; b < om->n; b++)
            if (e->claim[b] && b != st[j])
                cost += pair_cost(om, st[j], c->uv + 2 * j, b, e->pos + 2 * b);
        for (int k = 0; k < j; k++)
            cost += pair_cost(om, st[j], c->uv + 2 * j, st[k], c->uv + 2 * k);
    }
    return cost;
}

/* Joint score of an entry: the FP pose model's per-coordinate
 * Mahalanobis² of all placed FPs (best component) plus the strokes' own
 * terms, averaged over the strokes placed so far. */
static double joint_score(const sf_mppca *fm, beam_entry *e, int depth, double *work)
{
    double best = INFINITY;
    e->maha = INFINITY;
    for (int comp = 0; comp < fm->k; comp++) {
        double maha;
        if (fm->weights[comp] > 0.0 && sf_obs_info_solve(&e->info[comp], NULL, &maha, NULL, work) == 0 &&
            maha / e->info[comp].rows < best) {
            best = maha / e->info[comp].rows;
            e->maha = maha;
        }
    }
    return best + e->own / depth;
}

static int alloc_entry(beam_entry *e, int n_strokes, int k, int q, int n_states)
{
    e->choice = calloc(n_strokes, sizeof *e->choice);
    e->info = calloc(k, sizeof *e->info);
    e->claim = calloc(n_states, 1);
    e->pos = calloc(2 * (size_t)n_states, sizeof *e->pos);
    if (!e->choice || !e->info || !e->claim || !e->pos)
        return 0;
    for (int c = 0; c < k; c++)
        if (sf_obs_info_init(&e->info[c], q, NULL) != SF_OK)
            return 0;
    return 1;
}

static void free_entry(beam_entry *e, int k)
{
    for (int c = 0; e->info && c < k; c++)
        sf_obs_info_free(&e->info[c]);
    free(e->info), free(e->choice), free(e->claim), free(e->pos);
}

static void copy_entry(beam_entry *dst, const beam_entry *src, int n_strokes, int k, int n_states)
{
    memcpy(dst->choice, src->choice, sizeof *dst->choice * n_strokes);
    memcpy(dst->claim, src->claim, n_states);
    memcpy(dst->pos, src->pos, sizeof *dst->pos * 2 * n_states);
    for (int c = 0; c < k; c++) {
        int q = src->info[c].q;
        memcpy(dst->info[c].P, src->info[c].P, sizeof(double) * ((size_t)q * q + q));
        dst->info[c].rr = src->info[c].rr;
        dst->info[c].logdet = src->info[c].logdet;
        dst->info[c].rows = src->info[c].rows;
    }
    dst->own = src->own;
    dst->score = src->score;
    dst->maha = src->maha;
}

/* The candidate's observations in information form, built the first time
 * the search needs them: most candidates are pruned before that. */
static const sf_obs_info *candidate_info(const sf_labeler *l, const sf_view *view,
                                         candidate *c)
{
    const sf_model *m = l->model;
    const sf_run *r = &l->runs[c->run];
    if (!c->info_ready) {
        for (int comp = 0; comp < m->fp_model.k; comp++)
            for (int j = 0; j < r->length; j++) {
                sf_fp_obs o = {.kind = SF_OBS_VIEW, .noise = STROKE_NOISE,
                               .value = {c->uv[2 * j], c->uv[2 * j + 1]}};
                sf_obs_info_add_fp(&c->info[comp], &m->fp_model.comp[comp],
                                   m->sketchable[l->run_states[r->first + j]], &o, view);
            }
        c->info_ready = 1;
    }
    return c->info;
}

/* Beam search over the strokes, most confident first: extend every entry
 * by every compatible candidate of the next stroke and keep the BEAM best.
 * If no compatible extension exists the conflict is allowed (and costed),
 * so a labelling always results. choice gets one candidate per stroke. */
static sf_code joint_search(const sf_labeler *l, const sf_view *view,
                            stroke_cands *sc, int n_strokes, int *choice,
                            double *score, sf_error *err)
{
    const sf_mppca *fm = &l->model->fp_model;
    int k = fm->k, q = fm->q, S = l->n_states;
    int *order = malloc(sizeof *order * n_strokes);
    beam_entry *cur = calloc(BEAM, sizeof *cur), *next = calloc(BEAM, sizeof *next);
    beam_entry trial = {0};
    double *work = malloc(sizeof *work * ((size_t)q * q + q));
    order_margins om = {0};
    sf_code rc = SF_OK;
    int ok = order && cur && next && work && build_margins(l, view, &om) &&
             alloc_entry(&trial, n_strokes, k, q, S);
    for (int i = 0; ok && i < BEAM; i++)
        ok = alloc_entry(&cur[i], n_strokes, k, q, S) && alloc_entry(&next[i], n_strokes, k, q, S);
    if (!ok) {
        rc = sf_fail(err, SF_ERR_NOMEM, "labeling: out of memory");
        goto done;
    }
    /* Most confident first: the widest gap between a stroke's best two. */
    for (int s = 0; s < n_strokes; s++)
        order[s] = s;
    for (int a = 1; a < n_strokes; a++)
        for (int b = a; b > 0; b--) {
            const stroke_cands *x = &sc[order[b]], *y = &sc[order[b - 1]];
            double gx = x->n > 1 ? x->c[1].indep + x->c[1].length - x->c[0].indep - x->c[0].length : 1e9;
            double gy = y->n > 1 ? y->c[1].indep + y->c[1].length - y->c[0].indep - y->c[0].length : 1e9;
            if (gx <= gy)
                break;
            int t = order[b];
            order[b] = order[b - 1];
            order[b - 1] = t;
        }
    int n_cur = 1;
    for (int c = 0; c < k; c++)
        sf_obs_info_clear(&cur[0].info[c]);
    memset(cur[0].claim, 0, S);
    cur[0].own = 0.0;
    cur[0].maha = 0.0;
    for (int depth = 0; depth < n_strokes; depth++) {
        int s = order[depth], n_next = 0;
        for (int pass = 0; pass < 2 && n_next == 0; pass++) /* pass 1 allows conflicts */
            for (int e = 0; e < n_cur; e++)
                for (int i = 0; i < sc[s].n; i++) {
                    candidate *c = &sc[s].c[i];
                    int fits = compatible(l, c, cur[e].claim);
                    if (pass == 0 && !fits)
                        continue;
                    double own = cur[e].own + c->length + W_INDEP * c->indep +
                                 run_order_cost(l, &om, &cur[e], c) + (fits ? 0.0 : CONFLICT);
                    /* Adding rows never lowers the Mahalanobis², so this bounds
                     * the score from below: skip the solve if it cannot enter. */
                    int rows = cur[e].info[0].rows + 2 * l->runs[c->run].length;
                    if (n_next == BEAM &&
                        cur[e].maha / rows + own / (depth + 1) >= next[BEAM - 1].score)
                        continue;
                    copy_entry(&trial, &cur[e], n_strokes, k, S);
                    trial.choice[s] = i;
                    const sf_obs_info *ci = candidate_info(l, view, c);
                    for (int comp = 0; comp < k; comp++)
                        sf_obs_info_accumulate(&trial.info[comp], &ci[comp]);
                    const sf_run *r = &l->runs[c->run];
                    for (int j = 0; j < r->length; j++) {
                        int st = l->run_states[r->first + j];
                        trial.pos[2 * st] = c->uv[2 * j];
                        trial.pos[2 * st + 1] = c->uv[2 * j + 1];
                    }
                    claim_run(l, c, trial.claim);
                    trial.own = own;
                    trial.score = joint_score(fm, &trial, depth + 1, work);
                    int pos;
                    if (n_next < BEAM)
                        pos = n_next++;
                    else if (trial.score < next[BEAM - 1].score)
                        pos = BEAM - 1;
                    else
                        continue;
                    /* Insert keeping next sorted: rotate the displaced entry's
                     * buffers into the slot that falls off. */
                    beam_entry spare = next[pos];
                    while (pos > 0 && next[pos - 1].score > trial.score) {
                        next[pos] = next[pos - 1];
                        pos--;
                    }
                    next[pos] = trial;
                    trial = spare;
                }
        beam_entry *t = cur;
        cur = next;
        next = t;
        n_cur = n_next;
    }
    memcpy(choice, cur[0].choice, sizeof *choice * n_strokes);
    *score = cur[0].score;
done:
    for (int i = 0; cur && i < BEAM; i++)
        free_entry(&cur[i], k);
    for (int i = 0; next && i < BEAM; i++)
        free_entry(&next[i], k);
    free_entry(&trial, k);
    free(cur), free(next), free(order), free(work), free(om.up);
    return rc;
}

static sf_code label_default(const sf_labeler *l, const sf_view *view,
                             const sf_stroke *strokes, int n_strokes, const gauss2 *g,
                             sf_stroke_labels *out, sf_error *err)
{
    const sf_model *m = l->model;
    int maxlen = 0;
    for (int i = 0; i < l->n_runs; i++)
        maxlen = l->runs[i].length > maxlen ? l->runs[i].length : maxlen;
    prepared *prep = calloc(n_strokes, sizeof *prep);
    stroke_cands *sc = calloc(n_strokes, sizeof *sc);
    double *frac = malloc(sizeof *frac * (maxlen + 1));
    int *choice = calloc(n_strokes, sizeof *choice);
    sf_code rc = SF_OK;
    if (!prep || !sc || !frac || !choice) {
        rc = sf_fail(err, SF_ERR_NOMEM, "labeling: out of memory");
        goto done;
    }
    for (int s = 0; s < n_strokes; s++) {
        if (!prepare(strokes[s].uv, strokes[s].n, &prep[s])) {
            rc = sf_fail(err, SF_ERR_NOMEM, "labeling: out of memory");
            goto done;
        }
        if ((rc = find_candidates(l, view, &prep[s], g, frac, &sc[s], err)) != SF_OK) {
            char why[sizeof err->message];
            memcpy(why, err->message, sizeof why);
            rc = sf_fail(err, rc, "stroke %d: %s", s, why);
            goto done;
        }
    }
    double cur = 0.0;
    if ((rc = joint_search(l, view, sc, n_strokes, choice, &cur, err)) != SF_OK)
        goto done;
    for (int s = 0; s < n_strokes; s++) {
        const candidate *c = &sc[s].c[choice[s]];
        const sf_run *r = &l->runs[c->run];
        sf_stroke_labels *o = &out[s];
        if ((rc = alloc_labels(o, strokes[s].n, r->length, err)) != SF_OK)
            goto done;
        run_fractions(l, r, g, frac);
        for (int j = 0; j < r->length; j++) {
            sf_placed_fp *pf = &o->placed[o->n_placed++];
            pf->feature = m->sketchable[l->run_states[r->first + j]];
            pf->uv[0] = c->uv[2 * j];
            pf->uv[1] = c->uv[2 * j + 1];
            pf->weight = 1.0;
            pf->arc = frac[j] * prep[s].len;
        }
        o->curve_n = prep[s].n;
        o->curve = prep[s].uv;
        prep[s].uv = NULL; /* handed over */
        /* Each raw point takes the FP nearest to it along the stroke. */
        double cum = 0.0;
        for (int t = 0, j = 0; t < strokes[s].n; t++) {
            if (t > 0)
                cum += dist2d(strokes[s].uv[2 * t] - strokes[s].uv[2 * t - 2],
                             strokes[s].uv[2 * t + 1] - strokes[s].uv[2 * t - 1]);
            double f = cum / prep[s].raw_len;
            while (j + 1 < r->length && fabs(frac[j + 1] - f) <= fabs(frac[j] - f))
                j++;
            o->point_feature[t] = o->placed[j].feature;
        }
        o->group = r->group;
        o->score = cur;
    }
done:
    for (int s = 0; prep && s < n_strokes; s++)
        release(&prep[s]);
    if (sc)
        free_cands(sc, n_strokes, m->fp_model.k);
    free(prep), free(frac), free(choice);
    return rc;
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

sf_code sf_label_strokes(const sf_labeler *l, const sf_view *view,
                         const sf_stroke *strokes, int n_strokes, sf_method method,
                         sf_stroke_labels *out, sf_error *err)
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
        project_gauss(view, l->fp_mean + 3 * s, l->fp_cov + 9 * s, SPREAD_FLOOR, &g[s]);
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
    if (rc == SF_OK && method == SF_METHOD_PAPER)
        for (int k = 0; k < n_strokes && rc == SF_OK; k++)
            rc = label_paper(l, view, strokes[k].uv, strokes[k].n, &out[k], err);
    else if (rc == SF_OK)
        rc = label_default(l, view, strokes, n_strokes, g, out, err);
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
