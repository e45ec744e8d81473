#include "feature_proposal.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "linalg.h"

/* The face region sampled for the alignment: reference vertices this close
 * to an FP (cm), at most this many of them. */
#define FACE_RADIUS_CM 4.0
#define MAX_SAMPLES 3000
/* Each FP's own fit: the reference vertices this close to it (cm). */
#define LOCAL_RADIUS_CM 1.5
/* A correspondence needs normals this alike (cosine): an upper lip's inside
 * never matches the lower lip's, nor the front of the face the back. */
#define MIN_NORMAL_COS 0.5
/* The share of correspondences kept, the nearest (trimmed ICP). */
#define KEEP 0.8
/* Confidence falls to e^-1/2 at this local residual or snap distance (cm). */
#define SIGMA_FIT_CM 0.15
#define SIGMA_SNAP_CM 0.3
/* ... and with how freely the neighbourhood could slide along itself: the
 * second eigenvalue of its normals' scatter over the first (0 on a plane or
 * a ridge, where ICP cannot tell where along it a point belongs; a brow on
 * a smooth forehead) below this. */
#define PINNED_RATIO 0.3
/* A face that fits the reference's no better than this (cm, RMS of the
 * nearest 80%) is not taken for one: two human faces fit to ~0.1-0.15. */
#define MAX_FIT_CM 0.35

/* ---- nearest vertex: a uniform grid over the target's vertices ---- */

typedef struct grid {
    const double *pts, *normals;
    double lo[3], h;
    int n[3];
    int *start, *items;
} grid;

static int cell_of(const grid *g, const double *p, int axis)
{
    int i = (int)floor((p[axis] - g->lo[axis]) / g->h);
    return i < 0 ? 0 : i >= g->n[axis] ? g->n[axis] - 1 : i;
}

static int grid_build(grid *g, const double *pts, const double *normals, int n)
{
    double hi[3] = {-DBL_MAX, -DBL_MAX, -DBL_MAX};
    for (int j = 0; j < 3; j++)
        g->lo[j] = DBL_MAX;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < 3; j++) {
            g->lo[j] = fmin(g->lo[j], pts[3 * i + j]);
            hi[j] = fmax(hi[j], pts[3 * i + j]);
        }
    double extent = fmax(fmax(hi[0] - g->lo[0], hi[1] - g->lo[1]), hi[2] - g->lo[2]);
    g->h = fmax(extent / 96.0, 1e-6); /* ~1 vertex per cell on a face scan */
    size_t cells = 1;
    for (int j = 0; j < 3; j++) {
        g->n[j] = (int)((hi[j] - g->lo[j]) / g->h) + 1;
        cells *= (size_t)g->n[j];
    }
    g->pts = pts;
    g->normals = normals;
    g->start = calloc(cells + 1, sizeof *g->start);
    g->items = malloc(sizeof *g->items * (size_t)(n ? n : 1));
    if (!g->start || !g->items)
        return 0;
    for (int i = 0; i < n; i++) {
        const double *p = pts + 3 * i;
        g->start[((size_t)cell_of(g, p, 2) * g->n[1] + cell_of(g, p, 1)) * g->n[0] +
                 cell_of(g, p, 0) + 1]++;
    }
    for (size_t c = 0; c < cells; c++)
        g->start[c + 1] += g->start[c];
    int *fill = malloc(sizeof *fill * cells);
    if (!fill)
        return 0;
    memcpy(fill, g->start, sizeof *fill * cells);
    for (int i = 0; i < n; i++) {
        const double *p = pts + 3 * i;
        g->items[fill[((size_t)cell_of(g, p, 2) * g->n[1] + cell_of(g, p, 1)) * g->n[0] +
                      cell_of(g, p, 0)]++] = i;
    }
    free(fill);
    return 1;
}

static void grid_free(grid *g)
{
    free(g->start);
    free(g->items);
}

static double dist2(const double *a, const double *b)
{
    double dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
    return dx * dx + dy * dy + dz * dz;
}

/* The vertex nearest q whose normal is within MIN_NORMAL_COS of nq (NULL:
 * any), within max_d; -1 if none. Rings of cells outwards, until the ring
 * can't hold anything nearer than the best found. */
static int grid_nearest(const grid *g, const double *q, const double *nq, double max_d, double *d)
{
    int c[3] = {cell_of(g, q, 0), cell_of(g, q, 1), cell_of(g, q, 2)};
    int most = g->n[0] > g->n[1] ? g->n[0] : g->n[1];
    most = most > g->n[2] ? most : g->n[2];
    int best = -1, rings = max_d / g->h < most ? (int)(max_d / g->h) + 1 : most;
    double best2 = max_d * max_d;
    for (int r = 0; r <= rings; r++) {
        if (best >= 0 && (r - 1) * g->h > sqrt(best2))
            break;
        for (int z = c[2] - r; z <= c[2] + r; z++)
            for (int y = c[1] - r; y <= c[1] + r; y++) {
                if (z < 0 || y < 0 || z >= g->n[2] || y >= g->n[1])
                    continue;
                /* Only the ring's shell: its inside was searched before. */
                int face = abs(z - c[2]) == r || abs(y - c[1]) == r, step = face || !r ? 1 : 2 * r;
                for (int x = c[0] - r; x <= c[0] + r; x += step) {
                    if (x < 0 || x >= g->n[0])
                        continue;
                    size_t cell = ((size_t)z * g->n[1] + y) * g->n[0] + x;
                    for (int k = g->start[cell]; k < g->start[cell + 1]; k++) {
                        int i = g->items[k];
                        double e = dist2(q, g->pts + 3 * i);
                        if (e >= best2)
                            continue;
                        const double *ni = g->normals + 3 * i;
                        if (nq && ni[0] * nq[0] + ni[1] * nq[1] + ni[2] * nq[2] < MIN_NORMAL_COS)
                            continue;
                        best2 = e, best = i;
                    }
                }
            }
    }
    if (d)
        *d = sqrt(best2);
    return best;
}

/* ---- geometry ---- */

/* c's vertex normals at positions p, allocated (NULL: out of memory). */
static double *vertex_normals(const sf_character *c, const double *p)
{
    double *n = malloc(sizeof *n * 3 * (size_t)c->n_vertices);
    if (n)
        sf_character_vertex_normals(c, p, n);
    return n;
}

/* y = s R x + t, and its normal R n. */
typedef struct similarity {
    double s, R[9], t[3];
} similarity;

static void apply(const similarity *T, const double *x, double *y)
{
    for (int i = 0; i < 3; i++)
        y[i] = T->s * (T->R[3 * i] * x[0] + T->R[3 * i + 1] * x[1] + T->R[3 * i + 2] * x[2]) +
               T->t[i];
}

static void rotate(const similarity *T, const double *x, double *y)
{
    for (int i = 0; i < 3; i++)
        y[i] = T->R[3 * i] * x[0] + T->R[3 * i + 1] * x[1] + T->R[3 * i + 2] * x[2];
}

/* Umeyama: the s, R, t minimising Σ |y - (s R x + t)|² over n pairs (x, y)
 * (with_scale 0: s = 1). 0 if degenerate. */
static int fit_similarity(const double *x, const double *y, int n, int with_scale, similarity *T)
{
    if (n < 3)
        return 0;
    double mx[3] = {0}, my[3] = {0}, S[9] = {0}, var = 0;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < 3; j++)
            mx[j] += x[3 * i + j] / n, my[j] += y[3 * i + j] / n;
    for (int i = 0; i < n; i++)
        for (int a = 0; a < 3; a++) {
            var += (x[3 * i + a] - mx[a]) * (x[3 * i + a] - mx[a]) / n;
            for (int b = 0; b < 3; b++)
                S[3 * a + b] += (y[3 * i + a] - my[a]) * (x[3 * i + b] - mx[b]) / n;
        }
    double sv[3], U[9], Vt[9];
    if (var <= 0 || la_svd_thin(3, 3, S, sv, U, Vt) != 0)
        return 0;
    double detU = U[0] * (U[4] * U[8] - U[5] * U[7]) - U[1] * (U[3] * U[8] - U[5] * U[6]) +
                  U[2] * (U[3] * U[7] - U[4] * U[6]);
    double detV = Vt[0] * (Vt[4] * Vt[8] - Vt[5] * Vt[7]) - Vt[1] * (Vt[3] * Vt[8] - Vt[5] * Vt[6]) +
                  Vt[2] * (Vt[3] * Vt[7] - Vt[4] * Vt[6]);
    double d[3] = {1, 1, detU * detV < 0 ? -1 : 1};
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++) {
            T->R[3 * a + b] = 0;
            for (int k = 0; k < 3; k++)
                T->R[3 * a + b] += U[3 * a + k] * d[k] * Vt[3 * k + b];
        }
    T->s = with_scale ? (sv[0] * d[0] + sv[1] * d[1] + sv[2] * d[2]) / var : 1.0;
    double rm[3];
    rotate(T, mx, rm);
    for (int j = 0; j < 3; j++)
        T->t[j] = my[j] - T->s * rm[j];
    return 1;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Trimmed ICP of the reference points idx[0..n) (positions p, normals pn)
 * onto the grid, from T: each round pairs every point with its nearest
 * compatible target vertex, keeps the nearest KEEP of the pairs and refits.
 * Returns the RMS of the kept pairs (cm), or -1 if too few paired. */
static double icp(const grid *g, const double *p, const double *pn, const int *idx, int n,
                  int with_scale, int rounds, double max_d, similarity *T, double *work)
{
    double *x = work, *y = work + 3 * (size_t)n, *d = work + 6 * (size_t)n,
           *sorted = work + 7 * (size_t)n;
    double rms = -1;
    for (int round = 0; round < rounds; round++) {
        int m = 0;
        for (int i = 0; i < n; i++) {
            double q[3], nq[3], e;
            apply(T, p + 3 * idx[i], q);
            rotate(T, pn + 3 * idx[i], nq);
            int v = grid_nearest(g, q, nq, max_d, &e);
            if (v < 0)
                continue;
            memcpy(x + 3 * m, p + 3 * idx[i], sizeof(double) * 3);
            memcpy(y + 3 * m, g->pts + 3 * v, sizeof(double) * 3);
            d[m] = sorted[m] = e;
            m++;
        }
        if (m < 8)
            return -1;
        qsort(sorted, (size_t)m, sizeof *sorted, cmp_double);
        double cut = sorted[(int)(KEEP * (m - 1))], sum = 0;
        int k = 0;
        for (int i = 0; i < m; i++)
            if (d[i] <= cut) {
                memmove(x + 3 * k, x + 3 * i, sizeof(double) * 3);
                memmove(y + 3 * k, y + 3 * i, sizeof(double) * 3);
                sum += d[i] * d[i];
                k++;
            }
        rms = sqrt(sum / k);
        similarity next = *T;
        if (!fit_similarity(x, y, k, with_scale, &next))
            break;
        *T = next;
        max_d = fmax(fmin(max_d, 4 * cut), 0.5); /* closer as the fit settles */
    }
    return rms;
}

/* How well the surface around an FP pins it down along the surface, in
 * [0, 1]: from the scatter of the patch's normals (idx[0..n)), √(min(1,
 * (λ2/λ1)/PINNED_RATIO)). A corner or a curved feature scores 1. */
static double pinned(const double *normals, const int *idx, int n)
{
    double C[9] = {0}, w[3];
    for (int i = 0; i < n; i++)
        for (int a = 0; a < 3; a++)
            for (int b = 0; b < 3; b++)
                C[3 * a + b] += normals[3 * idx[i] + a] * normals[3 * idx[i] + b];
    if (n < 3 || la_sym_eig_desc(3, C, w) != 0 || !(w[0] > 0))
        return 1.0; /* nothing to say: the fit and snap decide */
    return sqrt(fmin(1.0, w[1] / w[0] / PINNED_RATIO));
}

/* ---- the proposal ---- */

void sf_fp_proposal_free(sf_fp_proposal *p)
{
    free(p->confidence);
    p->confidence = NULL;
}

sf_code sf_features_propose(const sf_character *ref, const double *ref_neutral, sf_character *dst,
                            sf_fp_proposal *out, sf_error *err)
{
    memset(out, 0, sizeof *out);
    if (dst->features || dst->groups)
        return sf_fail(err, SF_ERR_INVALID, "%s has its feature points already", dst->name);
    int nr = ref->n_vertices, nf = ref->n_features;
    double *rn = vertex_normals(ref, ref_neutral), *tn = vertex_normals(dst, dst->poses);
    int *idx = malloc(sizeof *idx * 2 * (size_t)nr); /* samples, then a fifth of them */
    double *work = malloc(sizeof *work * 8 * (size_t)nr);
    out->confidence = calloc((size_t)nf, sizeof *out->confidence);
    grid g = {0};
    sf_code rc = SF_OK;
    if (!rn || !tn || !idx || !work || !out->confidence ||
        !grid_build(&g, dst->poses, tn, dst->n_vertices)) {
        rc = sf_fail(err, SF_ERR_NOMEM, "proposing feature points: out of memory");
        goto done;
    }
    const double *rp = ref_neutral, *tp = dst->poses;
    /* The face region of the reference, thinned to MAX_SAMPLES. */
    int n_face = 0;
    for (int v = 0; v < nr; v++)
        for (int f = 0; f < nf; f++)
            if (dist2(rp + 3 * v, rp + 3 * ref->features[f].vertex) <
                FACE_RADIUS_CM * FACE_RADIUS_CM) {
                idx[n_face++] = v;
                break;
            }
    int stride = n_face / MAX_SAMPLES + 1, n_samples = 0;
    for (int i = 0; i < n_face; i += stride)
        idx[n_samples++] = idx[i];
    if (n_samples < 8) {
        rc = sf_fail(err, SF_ERR_INVALID, "%s has too few vertices near its FPs to align to",
                     ref->name);
        goto done;
    }
    /* Start: same orientation (glTF's Y up, +Z front), the most forward
     * points (the nose tips) together, x centred; a few scales tried. */
    int tip_r = 0, tip_t = 0; /* indices into idx, then vertices */
    double cx_r = 0, cx_t = 0;
    for (int i = 0; i < n_samples; i++)
        if (rp[3 * idx[i] + 2] > rp[3 * idx[tip_r] + 2])
            tip_r = i;
    tip_r = idx[tip_r];
    for (int v = 0; v < dst->n_vertices; v++) {
        if (tp[3 * v + 2] > tp[3 * tip_t + 2])
            tip_t = v;
        cx_t += tp[3 * v] / dst->n_vertices;
    }
    for (int v = 0; v < nr; v++)
        cx_r += rp[3 * v] / nr;
    /* Each start tried on a fifth of the samples; the best refined on all. */
    static const double scales[] = {1.0, 0.8, 1.25, 0.65, 1.5};
    int *coarse = idx + n_samples, n_coarse = 0;
    for (int i = 0; i < n_samples; i += 5)
        coarse[n_coarse++] = idx[i];
    similarity best = {0};
    double best_rms = -1;
    for (size_t k = 0; k < sizeof scales / sizeof *scales; k++) {
        similarity T = {.s = scales[k], .R = {1, 0, 0, 0, 1, 0, 0, 0, 1}};
        T.t[0] = cx_t - T.s * cx_r;
        T.t[1] = tp[3 * tip_t + 1] - T.s * rp[3 * tip_r + 1];
        T.t[2] = tp[3 * tip_t + 2] - T.s * rp[3 * tip_r + 2];
        double rms = icp(&g, rp, rn, coarse, n_coarse, 1, 15, 4.0 * T.s, &T, work);
        if (rms >= 0 && (best_rms < 0 || rms / T.s < best_rms / best.s))
            best = T, best_rms = rms;
    }
    if (best_rms >= 0)
        best_rms = icp(&g, rp, rn, idx, n_samples, 1, 25, 2.0 * best.s, &best, work);
    if (best_rms < 0 || best_rms / best.s > MAX_FIT_CM || best.s < 0.4 || best.s > 2.5) {
        rc = sf_fail(err, SF_ERR_INVALID,
                     "%s does not look like %s's face: their neutrals align to %.2f cm at "
                     "best (faces align to ~0.1; both must be Y up, facing +Z)", dst->name,
                     ref->name, best_rms < 0 ? INFINITY : best_rms / best.s);
        goto done;
    }
    out->fit_rms_cm = best_rms;
    out->scale = best.s;
    dst->n_features = nf;
    dst->n_groups = ref->n_groups;
    dst->features = malloc(sizeof *dst->features * (size_t)nf);
    dst->groups = malloc(sizeof *dst->groups * (size_t)ref->n_groups);
    if (!dst->features || !dst->groups) {
        rc = sf_fail(err, SF_ERR_NOMEM, "proposing feature points: out of memory");
        goto done;
    }
    memcpy(dst->features, ref->features, sizeof *dst->features * (size_t)nf);
    memcpy(dst->groups, ref->groups, sizeof *dst->groups * (size_t)ref->n_groups);
    for (int k = 0; k < dst->n_groups; k++)
        dst->groups[k].contour = NULL, dst->groups[k].contour_n = 0;
    /* Each FP: its neighbourhood refitted rigidly, from the global fit,
     * and the FP carried by that local fit onto the nearest vertex. */
    for (int f = 0; f < nf; f++) {
        const double *fp = rp + 3 * ref->features[f].vertex;
        int n = 0;
        for (int v = 0; v < nr; v++)
            if (dist2(rp + 3 * v, fp) < LOCAL_RADIUS_CM * LOCAL_RADIUS_CM)
                idx[n++] = v;
        similarity T = best;
        double rms = icp(&g, rp, rn, idx, n, 0, 12, 1.0 * best.s, &T, work);
        if (rms < 0) { /* too few matches nearby: the global fit alone */
            T = best;
            rms = 3 * SIGMA_FIT_CM;
        }
        double q[3], nq[3], snap;
        apply(&T, fp, q);
        rotate(&T, rn + 3 * ref->features[f].vertex, nq);
        int v = grid_nearest(&g, q, nq, 3.0 * best.s, &snap);
        if (v < 0) /* no vertex faces that way: the nearest of any */
            v = grid_nearest(&g, q, NULL, 1e300, &snap);
        if (v < 0) {
            rc = sf_fail(err, SF_ERR_INVALID, "%s has no vertices to place FPs on", dst->name);
            goto done;
        }
        dst->features[f].vertex = v;
        double a = rms / (SIGMA_FIT_CM * best.s), b = snap / (SIGMA_SNAP_CM * best.s);
        out->confidence[f] = exp(-0.5 * (a * a + b * b)) * pinned(rn, idx, n);
    }
    /* Two FPs on one vertex: at most one of them is right. */
    for (int f = 0; f < nf; f++)
        for (int h = f + 1; h < nf; h++)
            if (dst->features[f].vertex == dst->features[h].vertex)
                out->confidence[f] = fmin(out->confidence[f], 0.1),
                out->confidence[h] = fmin(out->confidence[h], 0.1);
    rc = sf_features_derive_contours(dst, err);
done:
    if (rc != SF_OK) {
        sf_character_clear_features(dst);
        sf_fp_proposal_free(out);
    }
    grid_free(&g);
    free(rn);
    free(tn);
    free(idx);
    free(work);
    return rc;
}

sf_code sf_features_propose_best(const sf_character *const *refs, const double *const *neutrals,
                                 int n, sf_character *dst, sf_fp_proposal *out, int *chosen,
                                 sf_error *err)
{
    /* The best so far: its FP tables, moved out of dst while the next tries. */
    sf_character best = {0};
    sf_fp_proposal best_p = {0};
    *chosen = -1;
    sf_code rc = sf_fail(err, SF_ERR_INVALID, "no reference character to propose from");
    for (int i = 0; i < n; i++) {
        sf_fp_proposal p;
        if ((rc = sf_features_propose(refs[i], neutrals[i], dst, &p, err)) != SF_OK) {
            if (rc == SF_ERR_NOMEM)
                break;
            continue;
        }
        if (*chosen >= 0 && p.fit_rms_cm / p.scale >= best_p.fit_rms_cm / best_p.scale) {
            sf_fp_proposal_free(&p);
            sf_character_clear_features(dst);
            continue;
        }
        sf_character_clear_features(&best);
        sf_fp_proposal_free(&best_p);
        best.features = dst->features, best.groups = dst->groups;
        best.n_features = dst->n_features, best.n_groups = dst->n_groups;
        dst->features = NULL, dst->groups = NULL, dst->n_features = dst->n_groups = 0;
        best_p = p;
        *chosen = i;
    }
    if (*chosen < 0) {
        sf_character_clear_features(&best);
        return rc;
    }
    dst->features = best.features, dst->groups = best.groups;
    dst->n_features = best.n_features, dst->n_groups = best.n_groups;
    *out = best_p;
    return SF_OK;
}

/* ---- contours: shortest edge paths ---- */

typedef struct graph {
    int *start, *to;
    double *len;
} graph;

static int graph_build(const sf_character *c, graph *G)
{
    int n = c->n_vertices, m = c->face_start[c->n_faces]; /* one directed edge per corner, twice */
    G->start = calloc((size_t)n + 1, sizeof *G->start);
    G->to = malloc(sizeof *G->to * 2 * (size_t)m);
    G->len = malloc(sizeof *G->len * 2 * (size_t)m);
    int *fill = malloc(sizeof *fill * ((size_t)n + 1));
    if (!G->start || !G->to || !G->len || !fill) {
        free(fill);
        return 0;
    }
    for (int f = 0; f < c->n_faces; f++)
        for (int k = c->face_start[f]; k < c->face_start[f + 1]; k++) {
            G->start[c->face_vertices[k] + 1]++;
            int next = k + 1 < c->face_start[f + 1] ? k + 1 : c->face_start[f];
            G->start[c->face_vertices[next] + 1]++;
        }
    for (int v = 0; v < n; v++)
        G->start[v + 1] += G->start[v];
    memcpy(fill, G->start, sizeof *fill * ((size_t)n + 1));
    for (int f = 0; f < c->n_faces; f++)
        for (int k = c->face_start[f]; k < c->face_start[f + 1]; k++) {
            int a = c->face_vertices[k];
            int b = c->face_vertices[k + 1 < c->face_start[f + 1] ? k + 1 : c->face_start[f]];
            double l = sqrt(dist2(c->poses + 3 * a, c->poses + 3 * b));
            G->to[fill[a]] = b, G->len[fill[a]++] = l;
            G->to[fill[b]] = a, G->len[fill[b]++] = l;
        }
    free(fill);
    return 1;
}

static void graph_free(graph *G)
{
    free(G->start);
    free(G->to);
    free(G->len);
}

/* Dijkstra's scratch: distances, predecessors and a binary heap of (d, v). */
typedef struct paths {
    double *d, *heap_d;
    int *prev, *heap_v, *touched;
    int n_heap, n_touched;
} paths;

static void heap_push(paths *P, double d, int v)
{
    int i = P->n_heap++;
    while (i > 0 && P->heap_d[(i - 1) / 2] > d) {
        P->heap_d[i] = P->heap_d[(i - 1) / 2], P->heap_v[i] = P->heap_v[(i - 1) / 2];
        i = (i - 1) / 2;
    }
    P->heap_d[i] = d, P->heap_v[i] = v;
}

static int heap_pop(paths *P, double *d)
{
    int top = P->heap_v[0];
    *d = P->heap_d[0];
    double ld = P->heap_d[--P->n_heap];
    int lv = P->heap_v[P->n_heap], i = 0;
    for (;;) {
        int c = 2 * i + 1;
        if (c >= P->n_heap)
            break;
        if (c + 1 < P->n_heap && P->heap_d[c + 1] < P->heap_d[c])
            c++;
        if (P->heap_d[c] >= ld)
            break;
        P->heap_d[i] = P->heap_d[c], P->heap_v[i] = P->heap_v[c];
        i = c;
    }
    P->heap_d[i] = ld, P->heap_v[i] = lv;
    return top;
}

/* The path a → b appended to chain (without a, which is there already);
 * 0 if b can't be reached. */
static int shortest_path(const graph *G, paths *P, int a, int b, int *chain, int *n, int cap)
{
    for (int i = 0; i < P->n_touched; i++)
        P->d[P->touched[i]] = INFINITY, P->prev[P->touched[i]] = -1;
    P->n_touched = P->n_heap = 0;
    P->d[a] = 0, P->touched[P->n_touched++] = a;
    heap_push(P, 0, a);
    while (P->n_heap) {
        double d;
        int v = heap_pop(P, &d);
        if (v == b)
            break;
        if (d > P->d[v])
            continue;
        for (int k = G->start[v]; k < G->start[v + 1]; k++) {
            int w = G->to[k];
            double e = d + G->len[k];
            if (e < P->d[w]) {
                if (P->d[w] == INFINITY)
                    P->touched[P->n_touched++] = w;
                P->d[w] = e, P->prev[w] = v;
                heap_push(P, e, w);
            }
        }
    }
    if (P->d[b] == INFINITY)
        return 0;
    int len = 0;
    for (int v = b; v != a; v = P->prev[v])
        len++;
    if (*n + len > cap)
        return 0;
    for (int v = b, i = len; v != a; v = P->prev[v])
        chain[*n + --i] = v;
    *n += len;
    return 1;
}

sf_code sf_features_derive_contours(sf_character *c, sf_error *err)
{
    int nv = c->n_vertices, edges = 2 * c->face_start[c->n_faces];
    graph G = {0};
    paths P = {0};
    P.d = malloc(sizeof *P.d * (size_t)nv);
    P.prev = malloc(sizeof *P.prev * (size_t)nv);
    P.touched = malloc(sizeof *P.touched * (size_t)nv);
    P.heap_d = malloc(sizeof *P.heap_d * (size_t)(edges + 1));
    P.heap_v = malloc(sizeof *P.heap_v * (size_t)(edges + 1));
    int *chain = malloc(sizeof *chain * (size_t)nv);
    sf_code rc = SF_OK;
    if (!P.d || !P.prev || !P.touched || !P.heap_d || !P.heap_v || !chain || !graph_build(c, &G)) {
        rc = sf_fail(err, SF_ERR_NOMEM, "deriving contours: out of memory");
        goto done;
    }
    for (int v = 0; v < nv; v++)
        P.d[v] = INFINITY, P.prev[v] = -1;
    for (int g = 0; g < c->n_groups; g++) {
        sf_feature_group *gr = &c->groups[g];
        free(gr->contour);
        gr->contour = NULL, gr->contour_n = 0;
        if (!gr->sketchable || gr->count < 2)
            continue;
        int n = 1, ok = 1;
        chain[0] = c->features[gr->first].vertex;
        for (int j = 1; ok && j <= gr->count; j++) {
            if (j == gr->count && !gr->closed)
                break;
            int to = c->features[gr->first + (j % gr->count)].vertex;
            if (to == chain[n - 1])
                continue;
            ok = shortest_path(&G, &P, chain[n - 1], to, chain, &n, nv);
        }
        if (ok && gr->closed && n > 1 && chain[n - 1] == chain[0])
            n--; /* the loop closes by itself */
        if (!ok || !sf_contour_valid(c, g, chain, n, NULL, 0))
            continue; /* none: strokes follow the FP polyline */ /* none: strokes follow the FP polyline */
        if (!(gr->contour = malloc(sizeof *chain * (size_t)n))) {
            rc = sf_fail(err, SF_ERR_NOMEM, "deriving contours: out of memory");
            goto done;
        }
        memcpy(gr->contour, chain, sizeof *chain * (size_t)n);
        gr->contour_n = n;
    }
done:
    graph_free(&G);
    free(P.d);
    free(P.prev);
    free(P.touched);
    free(P.heap_d);
    free(P.heap_v);
    free(chain);
    return rc;
}
