/* The default labelling (SF_METHOD_DEFAULT): runs of FPs placed on the
 * stroke by arc length, decoded jointly over a request's strokes by a beam
 * search, as labeling.h describes. */
#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "completion.h"
#include "labeling_internal.h"

/* A stroke prepared for matching: resampled by arc length at about
 * RESAMPLE_CM and smoothed, so its length and shape are not inflated by
 * jitter. */
typedef struct prepared {
    int n;
    double *uv, *cum; /* n×2 points, cumulative length */
    /* Each point's position along the chord from the first point to the
     * last (0 to 1), kept non-decreasing (its running maximum); NULL where
     * the stroke's ends nearly meet. */
    double *along;
    double len;
    double raw_len;
    const double *raw_uv;
    int raw_n;
} prepared;

#define RESAMPLE_CM 0.25
/* FPs go where the stroke is as far along its chord as they are along the
 * run's mean shape: a jaw opening deepens the lower lip's curve and moves
 * its FPs down, hardly sideways, so their place along the chord keeps while
 * their share of the arc length does not (jaw_open's 8.7 is 17 % of the way
 * along the neutral's lower lip, 47 % along its own). Runs and strokes whose
 * ends come closer than this share of their length (a lid and more) keep
 * arc-length fractions. */
#define CHORD_MIN 0.5
#define CANDIDATES 20      /* hypotheses per stroke kept for the joint search */
#define W_INDEP 0.5       /* weight of the per-FP term in the joint objective */
#define CONFLICT 1000.0   /* two strokes claiming one FP (other than shared ends) */

/* Point at arc length s along a polyline (cum: cumulative lengths). The
 * search starts where s would fall if the points were evenly spaced, which
 * a prepared stroke nearly is, so it takes a step or two. */
static inline void polyline_at(const double *uv, const double *cum, int n, double s,
                               double *out)
{
    if (s <= 0.0) {
        out[0] = uv[0], out[1] = uv[1];
        return;
    }
    if (s >= cum[n - 1]) {
        out[0] = uv[2 * (n - 1)], out[1] = uv[2 * (n - 1) + 1];
        return;
    }
    int lo = (int)(s / cum[n - 1] * (n - 1));
    lo = lo < 0 ? 0 : lo > n - 2 ? n - 2 : lo;
    while (lo > 0 && cum[lo] > s)
        lo--;
    while (lo + 2 < n && cum[lo + 1] <= s)
        lo++;
    double seg = cum[lo + 1] - cum[lo], a = seg > 0 ? (s - cum[lo]) / seg : 0.0;
    out[0] = uv[2 * lo] + a * (uv[2 * lo + 2] - uv[2 * lo]);
    out[1] = uv[2 * lo + 1] + a * (uv[2 * lo + 3] - uv[2 * lo + 1]);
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
    const double *a = p->uv, *b = p->uv + 2 * (m - 1);
    double d[2] = {b[0] - a[0], b[1] - a[1]}, chord2 = d[0] * d[0] + d[1] * d[1];
    if (chord2 < CHORD_MIN * CHORD_MIN * p->len * p->len)
        return 1;
    if (!(p->along = malloc(sizeof *p->along * m)))
        return 0;
    for (int i = 0; i < m; i++) {
        double t = ((p->uv[2 * i] - a[0]) * d[0] + (p->uv[2 * i + 1] - a[1]) * d[1]) / chord2;
        p->along[i] = i > 0 && t < p->along[i - 1] ? p->along[i - 1] : t;
    }
    return 1;
}

static void release(prepared *p)
{
    free(p->uv);
    free(p->cum);
    free(p->along);
}

/* Arc length along the stroke where its chord position first reaches t. */
static double arc_at_along(const prepared *p, double t)
{
    if (t <= p->along[0])
        return 0.0;
    int lo = 0, hi = p->n - 1;
    if (t >= p->along[hi])
        return p->len;
    while (hi - lo > 1) {
        int mid = (lo + hi) / 2;
        if (p->along[mid] < t)
            lo = mid;
        else
            hi = mid;
    }
    double span = p->along[hi] - p->along[lo], a = span > 0 ? (t - p->along[lo]) / span : 0.0;
    return p->cum[lo] + a * (p->cum[hi] - p->cum[lo]);
}

/* Arc-length fractions of a run's FPs along its mean shape in this view
 * (frac), and where they are along its chord (along: increasing from 0 to
 * 1, or NAN throughout where the shape doubles back or its ends nearly
 * meet); returns the run's length (0 if degenerate). */
static double run_fractions(const sf_labeler *l, const sf_run *r, const gauss2 *g,
                            double *frac, double *along)
{
    const int *st = l->run_states + r->first;
    const double *a = g[st[0]].mu, *b = g[st[r->length - 1]].mu;
    double d[2] = {b[0] - a[0], b[1] - a[1]}, chord2 = d[0] * d[0] + d[1] * d[1];
    frac[0] = 0.0;
    for (int j = 1; j < r->length; j++)
        frac[j] = frac[j - 1] + dist2d(g[st[j]].mu[0] - g[st[j - 1]].mu[0],
                                      g[st[j]].mu[1] - g[st[j - 1]].mu[1]);
    double len = frac[r->length - 1];
    if (len < 1e-9)
        return 0.0;
    int chord_ok = chord2 >= CHORD_MIN * CHORD_MIN * len * len;
    for (int j = 0; j < r->length; j++) {
        frac[j] /= len;
        along[j] = chord_ok ? ((g[st[j]].mu[0] - a[0]) * d[0] + (g[st[j]].mu[1] - a[1]) * d[1]) /
                                  chord2
                            : NAN;
        chord_ok = chord_ok && (j == 0 || along[j] > along[j - 1]);
    }
    for (int j = 0; !chord_ok && j < r->length; j++)
        along[j] = NAN;
    return len;
}

/* Every run's fractions (frac, indexed like run_states) and length (len,
 * 0 for a degenerate run) in this view: they depend on the view only, so
 * they are computed once per request, not once per stroke. */
typedef struct run_shapes {
    double *frac, *along, *len;
    unsigned char *hidden; /* per run: run_hidden() in this view */
} run_shapes;

static int run_hidden(const sf_labeler *l, const sf_run *r, const unsigned char *hidden);

static int build_run_shapes(const sf_labeler *l, const sf_view *view, const gauss2 *g,
                            run_shapes *rs)
{
    size_t total = 0;
    for (int i = 0; i < l->n_runs; i++)
        total += (size_t)l->runs[i].length;
    rs->frac = malloc(sizeof *rs->frac * (total + 1));
    rs->along = malloc(sizeof *rs->along * (total + 1));
    rs->len = malloc(sizeof *rs->len * (l->n_runs + 1));
    rs->hidden = malloc((size_t)l->n_runs + l->n_states + 1);
    if (!rs->frac || !rs->along || !rs->len || !rs->hidden)
        return 0;
    unsigned char *state_hidden = rs->hidden + l->n_runs;
    for (int st = 0; st < l->n_states; st++) {
        const double *n = l->fp_normal + 3 * st;
        state_hidden[st] = n[0] * view->toward[0] + n[1] * view->toward[1] + n[2] * view->toward[2] < HIDDEN_COS;
    }
    for (int i = 0; i < l->n_runs; i++) {
        rs->len[i] = run_fractions(l, &l->runs[i], g, rs->frac + l->runs[i].first,
                                   rs->along + l->runs[i].first);
        rs->hidden[i] = (unsigned char)run_hidden(l, &l->runs[i], state_hidden);
    }
    return 1;
}

/* Arc length along stroke p where run i places its FP j. */
static double run_arc(const prepared *p, const run_shapes *rs, int first, int j)
{
    double t = rs->along[first + j];
    return p->along && !isnan(t) ? arc_at_along(p, t) : rs->frac[first + j] * p->len;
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
 * be drawn on. hidden: per state, for this view. */
static int run_hidden(const sf_labeler *l, const sf_run *r, const unsigned char *hidden)
{
    for (int j = 0; j < r->length; j++)
        if (hidden[l->run_states[r->first + j]])
            return 1;
    return 0;
}

/* How far the stroke passes from run r's FPs: the mean over them of the
 * distance (in the view) from where the stroke would place each to the
 * ellipse of REACH_SIGMAS standard deviations of that FP's positions over
 * the examples (its projected Gaussian): where the model can take it. A
 * disc of its range would not do: the lower lip's 3.6 cm of jaw opening
 * would reach up to the eyes. */
#define REACH_SIGMAS 3.0
static double run_distance(const sf_labeler *l, const gauss2 *g, const sf_run *r, const double *pts)
{
    double total = 0.0;
    for (int j = 0; j < r->length; j++) {
        const gauss2 *fp = &g[l->run_states[r->first + j]];
        const double *pt = pts + 2 * j;
        double m2 = lab_maha2(fp, pt);
        if (m2 > REACH_SIGMAS * REACH_SIGMAS)
            total += dist2d(pt[0] - fp->mu[0], pt[1] - fp->mu[1]) * (1.0 - REACH_SIGMAS / sqrt(m2));
    }
    return total / r->length;
}

/* Where stroke p places FP j of run r: out, 2 values. */
static void run_point(const prepared *p, const run_shapes *rs, const sf_run *r, int j, double *out)
{
    polyline_at(p->uv, p->cum, p->n, run_arc(p, rs, r->first, j), out);
}

/* The same for all of run r's FPs: pts, 2 per FP. */
static void run_points(const prepared *p, const run_shapes *rs, const sf_run *r, double *pts)
{
    for (int j = 0; j < r->length; j++)
        run_point(p, rs, r, j, pts + 2 * j);
}

/* Whether run i reads as f (an open group's either way round). */
static int run_matches(const sf_labeler *l, int i, const sf_reading *f)
{
    sf_reading r = sf_run_reading(l, i);
    if (r.group != f->group)
        return 0;
    if (r.first == f->first && r.last == f->last)
        return 1;
    return !l->model->character.groups[f->group].closed && r.first == f->last && r.last == f->first;
}

/* Score every run on its own (per-FP plausibility + length) and keep the
 * best CANDIDATES for the joint search; runs facing away only if nothing
 * else fits, runs the stroke passes farther from than the reach never.
 * forced (may be NULL): only the runs of that reading, facing away or
 * beyond the reach all the same. */
static sf_code find_candidates(const sf_labeler *l, const prepared *p, const gauss2 *g,
                               const run_shapes *rs, const sf_reading *forced,
                               stroke_cands *out, sf_error *err)
{
    const sf_model *m = l->model;
    struct { int run; double indep, length; } top[CANDIDATES];
    int n_top = 0, nearest_run = -1;
    double nearest = INFINITY;
    /* A run's FPs on the stroke, placed once for both its reach and its score. */
    double *pts = malloc(sizeof *pts * 2 * (size_t)(l->n_states ? l->n_states : 1));
    if (!pts)
        return sf_fail(err, SF_ERR_NOMEM, "labeling: out of memory");
    for (int pass = 0; pass < 2 && n_top == 0; pass++)
    for (int i = 0; i < l->n_runs; i++) {
        const sf_run *r = &l->runs[i];
        const double run_len = rs->len[i];
        if (forced ? run_len <= 0.0 || !run_matches(l, i, forced)
                   : run_len <= 0.0 || (pass == 0 && rs->hidden[i]))
            continue;
        /* Once the list is full its worst total bounds what can enter, and
         * both terms only grow as FPs are added: stop as soon as the run
         * cannot (exact, and most runs stop at the length or the first FP).
         * A full list holds runs within reach, so nothing is refused and
         * the nearest run no longer matters. */
        double len = length_term(p->len, run_len), worst = INFINITY, d2 = 0.0;
        if (n_top == CANDIDATES) {
            worst = (top[CANDIDATES - 1].indep + top[CANDIDATES - 1].length - len) * r->length;
            if (worst <= 0.0)
                continue;
        }
        int placed = 0;
        if (!forced && l->reach_cm > 0.0) {
            run_points(p, rs, r, pts);
            placed = r->length;
            double d = run_distance(l, g, r, pts);
            if (d < nearest)
                nearest = d, nearest_run = i;
            if (d > l->reach_cm)
                continue;
        }
        int j = 0;
        for (; j < r->length && d2 < worst; j++) {
            if (j >= placed)
                run_point(p, rs, r, j, pts + 2 * j);
            d2 += lab_maha2(&g[l->run_states[r->first + j]], pts + 2 * j);
        }
        if (j < r->length)
            continue;
        double indep = d2 / r->length;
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
    free(pts);
    if (n_top == 0 && nearest_run >= 0) {
        const sf_run *r = &l->runs[nearest_run];
        const sf_feature *first = &m->character.features[m->sketchable[l->run_states[r->first]]];
        return sf_fail(err, SF_ERR_INVALID,
                       "near no feature: the nearest, %s, is %.1f cm from it "
                       "(strokes are matched within %.1f cm)",
                       m->character.groups[first->group].name, nearest, l->reach_cm);
    }
    if (n_top == 0 && forced)
        return sf_fail(err, SF_ERR_INVALID, "the forced reading of %s from %s to %s has no "
                       "extent in this view", m->character.groups[forced->group].name,
                       m->character.features[forced->first].id, m->character.features[forced->last].id);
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
        run_points(p, rs, r, c->uv);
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
    int repeat_rows;     /* rows observing a non-boundary FP a second time */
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
    const double *up;  /* n×n */
    double *own;       /* up when computed for this request, else NULL */
    /* partner[a*n + i], i < n_partners[a]: the FPs b ordered against a
     * (either way), the only pairs pair_cost can charge. */
    int *partner, *n_partners;
    signed char *above; /* per partner entry: +1 a above b, -1 below */
} order_margins;

void lab_order_margins(const sf_labeler *l, const double up_axis[3], double *up)
{
    const sf_model *m = l->model;
    int n = l->n_states, np = m->character.n_poses, F3 = 3 * m->character.n_features;
    for (int a = 0; a < n; a++)
        for (int b = 0; b < n; b++)
            up[a * n + b] = INFINITY;
    for (int p = 0; p < np; p++) {
        const double *pose = m->fp_poses + (size_t)p * F3;
        for (int a = 0; a < n; a++) {
            const double *xa = pose + 3 * m->sketchable[a];
            double ha = up_axis[0] * xa[0] + up_axis[1] * xa[1] + up_axis[2] * xa[2];
            for (int b = 0; b < n; b++) {
                const double *xb = pose + 3 * m->sketchable[b];
                double d = ha - (up_axis[0] * xb[0] + up_axis[1] * xb[1] + up_axis[2] * xb[2]);
                up[a * n + b] = d < up[a * n + b] ? d : up[a * n + b];
            }
        }
    }
}

/* The margins for this view's up axis: precomputed for the upright views
 * (front, left, right), else computed here. */
static int build_margins(const sf_labeler *l, const sf_view *view, order_margins *om)
{
    int n = l->n_states;
    const double *u = view->up;
    om->n = n;
    om->own = NULL;
    om->partner = malloc(sizeof *om->partner * ((size_t)n * n + n));
    om->above = malloc((size_t)n * n + 1);
    if (!om->partner || !om->above)
        return 0;
    om->n_partners = om->partner + (size_t)n * n;
    if (u[0] == 0.0 && u[1] == 1.0 && u[2] == 0.0) {
        om->up = l->order_up_y;
    } else {
        if (!(om->own = malloc(sizeof *om->own * (size_t)n * n)))
            return 0;
        lab_order_margins(l, u, om->own);
        om->up = om->own;
    }
    for (int a = 0; a < n; a++) {
        om->n_partners[a] = 0;
        for (int b = 0; b < n; b++)
            if (om->up[a * n + b] > ORDER_MARGIN || om->up[b * n + a] > ORDER_MARGIN) {
                om->above[a * n + om->n_partners[a]] = om->up[a * n + b] > ORDER_MARGIN ? 1 : -1;
                om->partner[a * n + om->n_partners[a]++] = b;
            }
    }
    return 1;
}

/* Joint hypotheses kept per stroke step. 8 left search error: 16 finds
 * better optima of the same score (oblique meshes 7-9 % closer, README),
 * 32 finds the same ones as 16 on every seed set. */
#define BEAM 16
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

/* The same for a known ordered pair: above > 0 when a is always above b,
 * < 0 when below (both cannot hold). */
static double ordered_pair_cost(int above, const double *pa, const double *pb)
{
    double d = above > 0 ? pb[1] - pa[1] : pa[1] - pb[1]; /* how far it is reversed */
    if (d <= ORDER_TOL)
        return 0.0;
    double v = (d - ORDER_TOL) / ORDER_SCALE;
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
        const int *partner = om->partner + st[j] * om->n;
        for (int i = 0; i < om->n_partners[st[j]]; i++) {
            int b = partner[i];
            if (e->claim[b] && b != st[j])
                cost += ordered_pair_cost(om->above[st[j] * om->n + i], c->uv + 2 * j,
                                          e->pos + 2 * b);
        }
        for (int k = 0; k < j; k++)
            cost += pair_cost(om, st[j], c->uv + 2 * j, st[k], c->uv + 2 * k);
    }
    return cost;
}

/* Joint score of an entry: the FP pose model's per-coordinate
 * Mahalanobis² of all placed FPs (best component) plus the strokes' own
 * terms, averaged over the strokes placed so far. A non-boundary FP where
 * two strokes meet (a lip drawn in two halves from its middle, or two
 * halves of a closed mouth labelled as one lip) is observed twice at one
 * place: its second observation adds rows but hardly any Mahalanobis², so
 * its rows are not counted in the average - otherwise they would dilute
 * it and favour labellings that constrain fewer FPs. (A shared boundary
 * FP, a lip corner, is counted twice as before.) */
static double joint_score(const sf_mppca *fm, beam_entry *e, int depth, double *work)
{
    double best = INFINITY;
    e->maha = INFINITY;
    for (int comp = 0; comp < fm->k; comp++) {
        double maha;
        int rows = e->info[comp].rows - e->repeat_rows;
        if (fm->weights[comp] > 0.0 && sf_obs_info_solve(&e->info[comp], NULL, &maha, NULL, work) == 0 &&
            maha / rows < best) {
            best = maha / rows;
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
        if (sf_obs_info_alloc(&e->info[c], q, NULL) != SF_OK) /* sf_obs_info_sum or clear fills it */
            return 0;
    return 1;
}

static void free_entry(beam_entry *e, int k)
{
    for (int c = 0; e->info && c < k; c++)
        sf_obs_info_free(&e->info[c]);
    free(e->info), free(e->choice), free(e->claim), free(e->pos);
}

/* The candidate's observations in information form, built the first time
 * the search needs them: most candidates are pruned before that. */
static const sf_obs_info *candidate_info(const sf_labeler *l, const sf_view *view,
                                         lab_fp_precisions *fpp, candidate *c)
{
    const sf_model *m = l->model;
    const sf_run *r = &l->runs[c->run];
    if (!c->info_ready) {
        for (int comp = 0; comp < m->fp_model.k; comp++) {
            if (sf_obs_info_alloc(&c->info[comp], m->fp_model.q, NULL) != SF_OK)
                return NULL;
            for (int j = 0; j < r->length; j++) {
                const lab_fp_obs *fo = lab_fp_precision(l, view, fpp, comp, l->run_states[r->first + j]);
                if (!fo)
                    return NULL;
                if (j == 0)
                    sf_obs_info_set_precision(&c->info[comp], &fo->prec);
                else
                    sf_obs_info_add_precision(&c->info[comp], &fo->prec);
                sf_obs_info_add_view_rhs(&c->info[comp], &fo->rows, c->uv + 2 * j);
            }
        }
        c->info_ready = 1;
    }
    return c->info;
}

/* One extension of the beam (entry e by candidate i of the next stroke),
 * a lower bound of its score without the order cost, and whether the
 * candidate fits the entry's claims (else a costed conflict). */
typedef struct extension {
    double bound;
    short e, i;
    unsigned char fits;
} extension;

static int ext_before(const extension *a, const extension *b)
{
    return a->bound < b->bound || (a->bound == b->bound && (a->e < b->e || (a->e == b->e && a->i < b->i)));
}

/* A binary min-heap of extensions by bound. */
static void ext_sift_down(extension *h, int n, int at)
{
    for (;;) {
        int c = 2 * at + 1;
        if (c >= n)
            return;
        if (c + 1 < n && ext_before(&h[c + 1], &h[c]))
            c++;
        if (!ext_before(&h[c], &h[at]))
            return;
        extension t = h[c];
        h[c] = h[at];
        h[at] = t;
        at = c;
    }
}

/* The heap's least extension, taken out of it (n: its size). */
static extension ext_pop(extension *h, int *n)
{
    extension x = h[0];
    h[0] = h[--*n];
    ext_sift_down(h, *n, 0);
    return x;
}

/* The joint search's state: what every step reads, the two beams (cur is
 * extended into next, then they swap) and the entry being built. */
typedef struct joint {
    const sf_labeler *l;
    const sf_view *view;
    stroke_cands *sc;
    int n_strokes;
    int *order;         /* the strokes in search order */
    beam_entry *cur, *next;
    int n_cur, n_next;
    beam_entry trial;   /* trades buffers with the entry of next it displaces */
    double *work;       /* sf_obs_info_solve's scratch */
    extension *heap;    /* one step's extensions, at most BEAM × CANDIDATES */
    order_margins om;
    lab_fp_precisions fpp;
} joint;

/* All the buffers of the search, allocated once: a step then allocates
 * nothing but a candidate's observations. 0 out of memory (joint_free
 * frees what was allocated). */
static int joint_alloc(joint *js)
{
    const sf_mppca *fm = &js->l->model->fp_model;
    int k = fm->k, q = fm->q, S = js->l->n_states, n = js->n_strokes;
    js->order = malloc(sizeof *js->order * n);
    js->cur = calloc(BEAM, sizeof *js->cur);
    js->next = calloc(BEAM, sizeof *js->next);
    js->work = malloc(sizeof *js->work * sf_obs_info_work(q));
    js->heap = malloc(sizeof *js->heap * BEAM * CANDIDATES);
    int ok = js->order && js->cur && js->next && js->work && js->heap &&
             lab_fp_precisions_init(js->l, js->view, &js->fpp) && build_margins(js->l, js->view, &js->om) &&
             alloc_entry(&js->trial, n, k, q, S);
    for (int i = 0; ok && i < BEAM; i++)
        ok = alloc_entry(&js->cur[i], n, k, q, S) && alloc_entry(&js->next[i], n, k, q, S);
    return ok;
}

static void joint_free(joint *js)
{
    int k = js->l->model->fp_model.k;
    for (int i = 0; js->cur && i < BEAM; i++)
        free_entry(&js->cur[i], k);
    for (int i = 0; js->next && i < BEAM; i++)
        free_entry(&js->next[i], k);
    free_entry(&js->trial, k);
    lab_fp_precisions_free(js->l, &js->fpp);
    free(js->cur), free(js->next), free(js->order), free(js->work), free(js->heap), free(js->om.own),
        free(js->om.partner), free(js->om.above);
}

/* How sure a stroke's best hypothesis is: the gap to its second best (1e9
 * when it has one only). */
static double confidence(const stroke_cands *x)
{
    return x->n > 1 ? x->c[1].indep + x->c[1].length - x->c[0].indep - x->c[0].length : 1e9;
}

/* The search order, most confident first: a stroke that is sure of its
 * run claims its FPs before the doubtful ones compete for them, and the
 * beam is spent where the doubt is. An insertion sort, stable: ties keep
 * the request's order. */
static void confidence_order(const stroke_cands *sc, int n_strokes, int *order)
{
    for (int s = 0; s < n_strokes; s++)
        order[s] = s;
    for (int a = 1; a < n_strokes; a++)
        for (int b = a; b > 0; b--) {
            if (confidence(&sc[order[b]]) <= confidence(&sc[order[b - 1]]))
                break;
            int t = order[b];
            order[b] = order[b - 1];
            order[b - 1] = t;
        }
}

/* The beam before the first stroke: one empty labelling. */
static void beam_start(joint *js)
{
    beam_entry *e = &js->cur[0];
    for (int c = 0; c < js->l->model->fp_model.k; c++)
        sf_obs_info_clear(&e->info[c]);
    memset(e->claim, 0, js->l->n_states);
    e->own = 0.0;
    e->maha = 0.0;
    e->repeat_rows = 0;
    js->n_cur = 1;
}

/* Every extension of the beam by stroke s's candidates into the heap, with
 * the lower bound of its score that orders the step: pass 0 only those that
 * fit their entry's claims, pass 1 all (a conflict costed, so that a
 * labelling always results). Returns how many. */
static int push_extensions(joint *js, int s, int depth, int pass)
{
    const sf_labeler *l = js->l;
    int n_heap = 0;
    for (int e = 0; e < js->n_cur; e++)
        for (int i = 0; i < js->sc[s].n; i++) {
            const beam_entry *b = &js->cur[e];
            const candidate *c = &js->sc[s].c[i];
            int fits = compatible(l, c, b->claim);
            if (pass == 0 && !fits)
                continue;
            double base = b->own + c->length + W_INDEP * c->indep;
            int rows = b->info[0].rows + 2 * l->runs[c->run].length;
            extension *x = &js->heap[n_heap++];
            x->bound = b->maha / rows + (base + (fits ? 0.0 : CONFLICT)) / (depth + 1);
            x->e = (short)e;
            x->i = (short)i;
            x->fits = (unsigned char)fits;
        }
    for (int at = n_heap / 2 - 1; at >= 0; at--)
        ext_sift_down(js->heap, n_heap, at);
    return n_heap;
}

/* js->trial := entry b extended by candidate i (c) of stroke s, whose
 * observations are ci: its choices, claims, placed FPs, summed
 * observations and repeated rows (own and score are the caller's). */
static void build_trial(joint *js, const beam_entry *b, const candidate *c, int s, int i,
                        const sf_obs_info *ci)
{
    const sf_labeler *l = js->l;
    beam_entry *t = &js->trial;
    int k = l->model->fp_model.k, S = l->n_states;
    memcpy(t->choice, b->choice, sizeof *t->choice * js->n_strokes);
    memcpy(t->claim, b->claim, S);
    memcpy(t->pos, b->pos, sizeof *t->pos * 2 * S);
    t->choice[s] = i;
    for (int comp = 0; comp < k; comp++)
        sf_obs_info_sum(&t->info[comp], &b->info[comp], &ci[comp]);
    const sf_run *r = &l->runs[c->run];
    for (int j = 0; j < r->length; j++) {
        int st = l->run_states[r->first + j];
        t->pos[2 * st] = c->uv[2 * j];
        t->pos[2 * st + 1] = c->uv[2 * j + 1];
    }
    t->repeat_rows = b->repeat_rows;
    for (int j = 0; j < r->length; j++) {
        int st = l->run_states[r->first + j];
        if (b->claim[st] && !l->model->character.features[l->model->sketchable[st]].boundary)
            t->repeat_rows += 2;
    }
    claim_run(l, c, t->claim);
}

/* js->trial into next, kept sorted by score with width entries at most, if
 * it is among the best: the entry it displaces lends trial its buffers, so
 * nothing is copied or allocated. */
static void beam_insert(joint *js, int width)
{
    int pos;
    if (js->n_next < width)
        pos = js->n_next++;
    else if (js->trial.score < js->next[width - 1].score)
        pos = width - 1;
    else
        return;
    beam_entry spare = js->next[pos];
    while (pos > 0 && js->next[pos - 1].score > js->trial.score) {
        js->next[pos] = js->next[pos - 1];
        pos--;
    }
    js->next[pos] = js->trial;
    js->trial = spare;
}

/* Extension x of the beam by stroke s, scored in full (the order cost and
 * the joint solve) and put into next if it can enter; 0 out of memory. */
static int try_extension(joint *js, const extension *x, int s, int depth, int width)
{
    const sf_labeler *l = js->l;
    /* x->fits still holds: cur's claims do not change while next is filled
     * (trial and next trade buffers, never cur). */
    const beam_entry *b = &js->cur[x->e];
    candidate *c = &js->sc[s].c[x->i];
    double own = b->own + c->length + W_INDEP * c->indep + run_order_cost(l, &js->om, b, c) +
                 (x->fits ? 0.0 : CONFLICT);
    /* Adding rows never lowers the Mahalanobis² and the average counts at
     * most all rows, so this bounds the score from below: skip the solve if
     * it cannot enter. */
    int rows = b->info[0].rows + 2 * l->runs[c->run].length;
    if (js->n_next == width && b->maha / rows + own / (depth + 1) >= js->next[width - 1].score)
        return 1;
    const sf_obs_info *ci = candidate_info(l, js->view, &js->fpp, c);
    if (!ci)
        return 0;
    build_trial(js, b, c, s, x->i, ci);
    js->trial.own = own;
    js->trial.score = joint_score(&l->model->fp_model, &js->trial, depth + 1, js->work);
    beam_insert(js, width);
    return 1;
}

/* One step: the beam extended by stroke order[depth], best bound first,
 * into next, which then becomes cur. */
static sf_code search_step(joint *js, int depth, sf_error *err)
{
    /* After the last stroke only the best entry is used: keeping one
     * prunes far more candidates, with the same result. */
    int s = js->order[depth], width = depth + 1 == js->n_strokes ? 1 : BEAM;
    js->n_next = 0;
    for (int pass = 0; pass < 2 && js->n_next == 0; pass++) { /* pass 1 allows conflicts */
        int n_heap = push_extensions(js, s, depth, pass);
        while (n_heap > 0) {
            extension x = ext_pop(js->heap, &n_heap);
            /* Bounds come in order: once next is full and this one cannot
             * enter it, no later one can. */
            if (js->n_next == width && x.bound >= js->next[width - 1].score)
                break;
            if (!try_extension(js, &x, s, depth, width))
                return sf_fail(err, SF_ERR_NOMEM, "labeling: out of memory");
        }
    }
    beam_entry *t = js->cur;
    js->cur = js->next;
    js->next = t;
    js->n_cur = js->n_next;
    return SF_OK;
}

/* The joint score of the labelling that reads each stroke s as pick[s],
 * built in the search order exactly as the search builds an entry, so the
 * search's own labelling gets its score bit for bit (in next[0] and
 * trial, free once the search is done). 0 out of memory. */
static int replay_score(joint *js, candidate *const *pick, double *score)
{
    const sf_labeler *l = js->l;
    beam_entry *b = &js->next[0];
    for (int c = 0; c < l->model->fp_model.k; c++)
        sf_obs_info_clear(&b->info[c]);
    memset(b->claim, 0, l->n_states);
    b->own = 0.0;
    b->maha = 0.0;
    b->repeat_rows = 0;
    for (int depth = 0; depth < js->n_strokes; depth++) {
        int s = js->order[depth];
        candidate *c = pick[s];
        int fits = compatible(l, c, b->claim);
        double own = b->own + c->length + W_INDEP * c->indep + run_order_cost(l, &js->om, b, c) +
                     (fits ? 0.0 : CONFLICT);
        const sf_obs_info *ci = candidate_info(l, js->view, &js->fpp, c);
        if (!ci)
            return 0;
        build_trial(js, b, c, s, 0, ci);
        js->trial.own = own;
        beam_entry t = *b;
        *b = js->trial;
        js->trial = t;
    }
    *score = joint_score(&l->model->fp_model, b, js->n_strokes, js->work);
    return 1;
}

/* Each stroke's readings ranked (sf_stroke_labels.alternatives): the
 * chosen one, then the others among its candidates (alt[s] where given:
 * a forced stroke's unforced ones) by the joint score of the labelling
 * with only that stroke read so, relative to the chosen labelling's. */
static int rank_alternatives(joint *js, const int *choice, stroke_cands *alt,
                             sf_stroke_labels *out)
{
    const sf_labeler *l = js->l;
    int n = js->n_strokes;
    candidate **pick = calloc((size_t)n + 1, sizeof *pick);
    if (!pick)
        return 0;
    for (int s = 0; s < n; s++)
        pick[s] = &js->sc[s].c[choice[s]];
    double chosen;
    int ok = replay_score(js, pick, &chosen);
    for (int s = 0; ok && s < n; s++) {
        sf_stroke_labels *o = &out[s];
        candidate *mine = pick[s];
        o->alternatives[0] = (sf_alternative){.reading = sf_run_reading(l, mine->run), .score = 0.0};
        o->n_alternatives = 1;
        stroke_cands *from = alt && alt[s].n ? &alt[s] : &js->sc[s];
        for (int i = 0; ok && i < from->n; i++) {
            sf_reading r = sf_run_reading(l, from->c[i].run);
            int seen = -1;
            for (int a = 0; a < o->n_alternatives && seen < 0; a++)
                if (!memcmp(&o->alternatives[a].reading, &r, sizeof r))
                    seen = a;
            if (seen == 0)
                continue;
            double sc;
            pick[s] = &from->c[i];
            ok = replay_score(js, pick, &sc);
            pick[s] = mine;
            sc -= chosen;
            if (seen > 0) { /* its other direction: the better of the two */
                if (sc >= o->alternatives[seen].score)
                    continue;
                for (int a = seen; a + 1 < o->n_alternatives; a++)
                    o->alternatives[a] = o->alternatives[a + 1];
                o->n_alternatives--;
            }
            int at = o->n_alternatives;
            if (at == SF_STROKE_ALTERNATIVES) {
                if (sc >= o->alternatives[at - 1].score)
                    continue;
                at--;
            } else {
                o->n_alternatives++;
            }
            while (at > 1 && o->alternatives[at - 1].score > sc) {
                o->alternatives[at] = o->alternatives[at - 1];
                at--;
            }
            o->alternatives[at] = (sf_alternative){.reading = r, .score = sc};
        }
    }
    free(pick);
    return ok;
}

/* Beam search over the strokes, most confident first: extend every entry
 * by every compatible candidate of the next stroke and keep the BEAM best.
 * If no compatible extension exists the conflict is allowed (and costed),
 * so a labelling always results. choice gets one candidate per stroke.
 * Extensions are tried in the order of a lower bound of their score (the
 * entry's Mahalanobis², which adding rows never lowers, and the strokes'
 * own terms without the order cost, which is never negative): once the
 * beam is full and the next bound cannot enter it, no later one can. The
 * beam holds the BEAM best extensions whatever the order, so this only
 * saves the order costs and solves of extensions that cannot enter. */
static sf_code joint_search(const sf_labeler *l, const sf_view *view,
                            stroke_cands *sc, stroke_cands *alt, int alternatives, int n_strokes,
                            int *choice, double *score, sf_stroke_labels *out, sf_error *err)
{
    joint js = {.l = l, .view = view, .sc = sc, .n_strokes = n_strokes};
    sf_code rc = SF_OK;
    if (!joint_alloc(&js)) {
        rc = sf_fail(err, SF_ERR_NOMEM, "labeling: out of memory");
    } else {
        confidence_order(sc, n_strokes, js.order);
        beam_start(&js);
        for (int depth = 0; rc == SF_OK && depth < n_strokes; depth++)
            rc = search_step(&js, depth, err);
        if (rc == SF_OK) {
            memcpy(choice, js.cur[0].choice, sizeof *choice * n_strokes);
            *score = js.cur[0].score;
            if (alternatives && !rank_alternatives(&js, choice, alt, out))
                rc = sf_fail(err, SF_ERR_NOMEM, "labeling: out of memory");
        }
    }
    joint_free(&js);
    return rc;
}

sf_code lab_label_runs(const sf_labeler *l, const sf_view *view, const sf_stroke *strokes,
                       int n_strokes, const gauss2 *g, const sf_reading *forced,
                       int alternatives, sf_stroke_labels *out, sf_error *err)
{
    const sf_model *m = l->model;
    prepared *prep = calloc(n_strokes, sizeof *prep);
    stroke_cands *sc = calloc(n_strokes, sizeof *sc);
    /* A forced stroke's unforced candidates, for its alternatives. */
    stroke_cands *alt = forced ? calloc(n_strokes, sizeof *alt) : NULL;
    int *choice = calloc(n_strokes, sizeof *choice);
    run_shapes rs = {0};
    sf_code rc = SF_OK;
    if (!prep || !sc || !choice || (forced && !alt) || !build_run_shapes(l, view, g, &rs)) {
        rc = sf_fail(err, SF_ERR_NOMEM, "labeling: out of memory");
        goto done;
    }
    for (int s = 0; s < n_strokes; s++) {
        if (!prepare(strokes[s].uv, strokes[s].n, &prep[s])) {
            rc = sf_fail(err, SF_ERR_NOMEM, "labeling: out of memory");
            goto done;
        }
        const sf_reading *f = forced && forced[s].group >= 0 ? &forced[s] : NULL;
        if ((rc = find_candidates(l, &prep[s], g, &rs, f, &sc[s], err)) != SF_OK) {
            char why[sizeof err->message];
            memcpy(why, err->message, sizeof why);
            rc = sf_fail(err, rc, "stroke %d: %s", s, why);
            goto done;
        }
        /* Near no feature unforced: its alternatives are the forced one. */
        sf_error ignored;
        if (f && find_candidates(l, &prep[s], g, &rs, NULL, &alt[s], &ignored) == SF_ERR_NOMEM) {
            rc = sf_fail(err, SF_ERR_NOMEM, "labeling: out of memory");
            goto done;
        }
    }
    double cur = 0.0;
    if ((rc = joint_search(l, view, sc, alt, alternatives, n_strokes, choice, &cur, out, err)) !=
        SF_OK)
        goto done;
    for (int s = 0; s < n_strokes; s++) {
        const candidate *c = &sc[s].c[choice[s]];
        const sf_run *r = &l->runs[c->run];
        sf_stroke_labels *o = &out[s];
        if ((rc = lab_alloc_labels(o, strokes[s].n, r->length, err)) != SF_OK)
            goto done;
        for (int j = 0; j < r->length; j++) {
            sf_placed_fp *pf = &o->placed[o->n_placed++];
            pf->feature = m->sketchable[l->run_states[r->first + j]];
            pf->uv[0] = c->uv[2 * j];
            pf->uv[1] = c->uv[2 * j + 1];
            pf->weight = 1.0;
            pf->arc = run_arc(&prep[s], &rs, r->first, j);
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
            double f = cum / prep[s].raw_len * prep[s].len;
            while (j + 1 < r->length &&
                   fabs(o->placed[j + 1].arc - f) <= fabs(o->placed[j].arc - f))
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
    if (alt)
        free_cands(alt, n_strokes, m->fp_model.k);
    free(prep), free(choice), free(rs.frac), free(rs.along), free(rs.len), free(rs.hidden);
    return rc;
}
