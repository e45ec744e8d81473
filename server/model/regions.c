#include "regions.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "linalg.h"
#include "model.h"

/* Sketchable groups this close (cm, on the neutral) are one region: the
 * outer and inner lip lines share their corners; a brow and its eye do not. */
#define MERGE_CM 0.8
/* An FP this close to x = 0 is on the midline: no one-sided region takes it. */
#define MIDLINE_CM 0.3
/* Below this share of its motion explained by a region, an FP is its own. */
#define MIN_R2 0.5
/* Principal motions of a region that predict an FP (a fair test for
 * regions with 3 FPs and with 20). */
#define PREDICTORS 6
/* Blend weights: soft-min of edge distance (cm) to each region's seeds,
 * then smoothing steps over the mesh edges; weights below the cut are 0
 * (a seam of at most 1 % of the region's motion, 0.1 mm per cm). */
#define WEIGHT_TAU_CM 0.6
#define SMOOTH_STEPS 10
#define WEIGHT_CUT 1e-2
/* The keep solve: the ridge on Δz relative to ‖F‖², the pull toward
 * motions the other regions' FPs do not share, the weight of a pin, of a
 * given FP (a dragged point lands where it is dropped: within 0.001 cm of
 * a training pose's FPs, against 0.024 cm at weight 1; the whole-sketch
 * figure from exact FPs moves 0.0441 -> 0.0449 cm) and of the along-stroke
 * row of a sketched FP (its place along a stroke is loose), relative to an
 * across-stroke row (prototype study, issue 17). */
#define RIDGE 1e-5
#define OTHER_PULL 1e-3
#define PIN_WEIGHT 1e4
#define GIVEN_WEIGHT 100.0
#define ROW_VARIANCE 1e-4

/* ---- the mesh graph ---- */

typedef struct graph {
    int n;
    int *start, *to; /* CSR */
    double *len;
} graph;

static void graph_free(graph *g)
{
    free(g->start);
    free(g->to);
    free(g->len);
}

/* The edges of c's faces (each polygon's sides), lengths on pos. */
static sf_code graph_build(graph *g, const sf_character *c, const double *pos, sf_error *err)
{
    memset(g, 0, sizeof *g);
    g->n = c->n_vertices;
    int n_sides = c->face_start[c->n_faces];
    int *deg = calloc((size_t)g->n + 1, sizeof *deg);
    g->start = calloc((size_t)g->n + 1, sizeof *g->start);
    g->to = malloc(sizeof *g->to * 2 * (size_t)n_sides);
    g->len = malloc(sizeof *g->len * 2 * (size_t)n_sides);
    if (!deg || !g->start || !g->to || !g->len) {
        free(deg);
        graph_free(g);
        return sf_fail(err, SF_ERR_NOMEM, "regions: out of memory");
    }
    for (int f = 0; f < c->n_faces; f++)
        for (int k = c->face_start[f]; k < c->face_start[f + 1]; k++) {
            deg[c->face_vertices[k]]++;
            deg[c->face_vertices[k + 1 < c->face_start[f + 1] ? k + 1 : c->face_start[f]]]++;
        }
    for (int v = 0; v < g->n; v++)
        g->start[v + 1] = g->start[v] + deg[v];
    memset(deg, 0, sizeof *deg * (size_t)g->n);
    for (int f = 0; f < c->n_faces; f++)
        for (int k = c->face_start[f]; k < c->face_start[f + 1]; k++) {
            int a = c->face_vertices[k];
            int b = c->face_vertices[k + 1 < c->face_start[f + 1] ? k + 1 : c->face_start[f]];
            double l = sqrt((pos[3 * a] - pos[3 * b]) * (pos[3 * a] - pos[3 * b]) +
                            (pos[3 * a + 1] - pos[3 * b + 1]) * (pos[3 * a + 1] - pos[3 * b + 1]) +
                            (pos[3 * a + 2] - pos[3 * b + 2]) * (pos[3 * a + 2] - pos[3 * b + 2]));
            int ia = g->start[a] + deg[a]++, ib = g->start[b] + deg[b]++;
            g->to[ia] = b, g->len[ia] = l;
            g->to[ib] = a, g->len[ib] = l;
        }
    free(deg);
    return SF_OK;
}

/* Edge distance from the seeds to every vertex (Dijkstra, binary heap). */
static sf_code distances(const graph *g, const int *seeds, int n_seeds, double *dist,
                         sf_error *err)
{
    int *heap = malloc(sizeof *heap * (size_t)g->n), *at = malloc(sizeof *at * (size_t)g->n);
    if (!heap || !at) {
        free(heap);
        free(at);
        return sf_fail(err, SF_ERR_NOMEM, "regions: out of memory");
    }
    int size = 0;
    for (int v = 0; v < g->n; v++)
        dist[v] = INFINITY, at[v] = -1;
#define SWAP(i, j) do { int t_ = heap[i]; heap[i] = heap[j]; heap[j] = t_; \
                        at[heap[i]] = i; at[heap[j]] = j; } while (0)
#define UP(i) do { int i_ = (i); while (i_ > 0 && dist[heap[(i_ - 1) / 2]] > dist[heap[i_]]) { \
                       SWAP(i_, (i_ - 1) / 2); i_ = (i_ - 1) / 2; } } while (0)
    for (int s = 0; s < n_seeds; s++) {
        int v = seeds[s];
        if (at[v] >= 0)
            continue;
        dist[v] = 0;
        heap[size] = v, at[v] = size++;
        UP(size - 1);
    }
    while (size > 0) {
        int v = heap[0];
        SWAP(0, size - 1);
        at[v] = -2; /* settled */
        size--;
        for (int i = 0;;) { /* sift down */
            int l = 2 * i + 1, r = l + 1, m = i;
            if (l < size && dist[heap[l]] < dist[heap[m]])
                m = l;
            if (r < size && dist[heap[r]] < dist[heap[m]])
                m = r;
            if (m == i)
                break;
            SWAP(i, m);
            i = m;
        }
        for (int e = g->start[v]; e < g->start[v + 1]; e++) {
            int u = g->to[e];
            double d = dist[v] + g->len[e];
            if (at[u] == -2 || d >= dist[u])
                continue;
            dist[u] = d;
            if (at[u] < 0)
                heap[size] = u, at[u] = size++;
            UP(at[u]);
        }
    }
#undef UP
#undef SWAP
    free(heap);
    free(at);
    return SF_OK;
}

/* ---- which FPs make a region ---- */

static int side_of(double x) { return x > MIDLINE_CM ? 1 : x < -MIDLINE_CM ? -1 : 0; }

static double fp_distance(const sf_model *m, int a, int b)
{
    const double *p = m->fp_poses + 3 * a, *q = m->fp_poses + 3 * b;
    return sqrt((p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]) +
                (p[2] - q[2]) * (p[2] - q[2]));
}

/* Share of FP f's motion over the examples that region r's first
 * PREDICTORS principal motions explain (least squares, R²). */
static double explained(const sf_regions *rs, const sf_region *r, int f, double *work)
{
    int n = rs->n_ex, rows = 3 * r->n_fps;
    double *X = work, *s = X + (size_t)rows * n, *Vt = s + n, *B = Vt + (size_t)n * n;
    for (int i = 0; i < r->n_fps; i++)
        memcpy(X + (size_t)3 * i * n, rs->F + (size_t)3 * r->fps[i] * n, sizeof *X * 3 * (size_t)n);
    int k = rows < n ? rows : n;
    if (la_svd_thin(rows, n, X, s, NULL, Vt) != 0)
        return 0.0;
    int p = k < PREDICTORS ? k : PREDICTORS;
    while (p > 0 && s[p - 1] <= 1e-9 * s[0])
        p--;
    /* The predictors' directions over the examples are orthonormal rows of
     * Vt: the fit of each target row is its projection on them. */
    double total = 0.0, left = 0.0;
    for (int c = 0; c < 3; c++) {
        const double *y = rs->F + (size_t)(3 * f + c) * n;
        memcpy(B, y, sizeof *B * (size_t)n);
        for (int j = 0; j < p; j++) {
            double dot = 0.0;
            for (int i = 0; i < n; i++)
                dot += Vt[(size_t)j * n + i] * y[i];
            for (int i = 0; i < n; i++)
                B[i] -= dot * Vt[(size_t)j * n + i];
        }
        for (int i = 0; i < n; i++)
            total += y[i] * y[i], left += B[i] * B[i];
    }
    return total > 0.0 ? 1.0 - left / total : 1.0;
}

static sf_region *add_region(sf_regions *rs, const char *name, int cap)
{
    sf_region *r = &rs->r[rs->n++];
    memset(r, 0, sizeof *r);
    snprintf(r->name, sizeof r->name, "%s", name);
    r->fps = malloc(sizeof *r->fps * (size_t)cap);
    return r->fps ? r : NULL;
}

/* +1 when all of r's FPs are on the subject's left, -1 on the right, 0
 * for a region on or across the midline. */
static int region_side(const sf_model *m, const sf_region *r)
{
    int side = side_of(m->fp_poses[3 * r->fps[0]]);
    for (int i = 1; i < r->n_fps; i++)
        if (side_of(m->fp_poses[3 * r->fps[i]]) != side)
            return 0;
    return side;
}

/* A region with SIDE_FPS or more FPs on each side of the midline (the
 * mouth) is split into its left half (_l), its right half (_r) and its
 * midline FPs (keeping the name): one corner of a smile, or a lip drawn on
 * one side, moves that side only. */
#define SIDE_FPS 3

static sf_code split_sides(sf_regions *rs, const sf_model *m, sf_error *err)
{
    int n = rs->n;
    for (int k = 0; k < n; k++) {
        int left = 0, right = 0;
        for (int i = 0; i < rs->r[k].n_fps; i++) {
            int side = side_of(m->fp_poses[3 * rs->r[k].fps[i]]);
            left += side > 0, right += side < 0;
        }
        if (left < SIDE_FPS || right < SIDE_FPS)
            continue;
        char name[SF_NAME_LEN];
        snprintf(name, sizeof name, "%.*s_l", SF_NAME_LEN - 3, rs->r[k].name);
        if (!add_region(rs, name, left))
            return sf_fail(err, SF_ERR_NOMEM, "regions: out of memory");
        snprintf(name, sizeof name, "%.*s_r", SF_NAME_LEN - 3, rs->r[k].name);
        if (!add_region(rs, name, right))
            return sf_fail(err, SF_ERR_NOMEM, "regions: out of memory");
        sf_region *mid = &rs->r[k], *l = &rs->r[rs->n - 2], *r = &rs->r[rs->n - 1];
        int kept = 0;
        for (int i = 0; i < mid->n_fps; i++) {
            int f = mid->fps[i], side = side_of(m->fp_poses[3 * f]);
            sf_region *to = side > 0 ? l : side < 0 ? r : NULL;
            if (to) {
                to->fps[to->n_fps++] = f;
                rs->fp_region[f] = (int)(to - rs->r);
            } else {
                mid->fps[kept++] = f;
            }
        }
        mid->n_fps = kept;
    }
    return SF_OK;
}

/* Sketchable groups, merged where they touch, then each other FP where the
 * examples say it moves: with the region that explains it best, unless
 * that is a one-sided region and the FP is on the midline, or nothing
 * explains it (then it is a region of its own). */
static sf_code assign_fps(sf_regions *rs, const sf_model *m, sf_error *err)
{
    const sf_character *c = &m->character;
    int nf = c->n_features;
    int *group_region = malloc(sizeof *group_region * (size_t)c->n_groups);
    int *side = malloc(sizeof *side * (size_t)nf);
    double *work = malloc(sizeof *work * ((size_t)3 * nf * rs->n_ex + (size_t)rs->n_ex * (rs->n_ex + 2)));
    rs->r = calloc((size_t)nf, sizeof *rs->r);
    rs->fp_region = malloc(sizeof *rs->fp_region * (size_t)nf);
    sf_code rc = SF_OK;
    if (!group_region || !side || !work || !rs->r || !rs->fp_region) {
        rc = sf_fail(err, SF_ERR_NOMEM, "regions: out of memory");
        goto done;
    }
    for (int f = 0; f < nf; f++)
        rs->fp_region[f] = -1;
    for (int g = 0; g < c->n_groups; g++) {
        group_region[g] = -1;
        if (!c->groups[g].sketchable)
            continue;
        const sf_feature_group *gr = &c->groups[g];
        for (int h = 0; h < g && group_region[g] < 0; h++) {
            if (group_region[h] < 0)
                continue;
            for (int a = gr->first; a < gr->first + gr->count && group_region[g] < 0; a++)
                for (int b = c->groups[h].first; b < c->groups[h].first + c->groups[h].count; b++)
                    if (fp_distance(m, a, b) < MERGE_CM) {
                        group_region[g] = group_region[h];
                        break;
                    }
        }
        int is_lips = strncmp(gr->name, "lips", 4) == 0;
        if (group_region[g] < 0) {
            if (!add_region(rs, is_lips ? "mouth" : gr->name, nf)) {
                rc = sf_fail(err, SF_ERR_NOMEM, "regions: out of memory");
                goto done;
            }
            group_region[g] = rs->n - 1;
        } else if (is_lips) { /* the lip lines and what touches them: the mouth */
            snprintf(rs->r[group_region[g]].name, SF_NAME_LEN, "mouth");
        }
        sf_region *r = &rs->r[group_region[g]];
        for (int f = gr->first; f < gr->first + gr->count; f++)
            r->fps[r->n_fps++] = f, rs->fp_region[f] = group_region[g];
    }
    int n_sketch_regions = rs->n;
    for (int k = 0; k < n_sketch_regions; k++)
        side[k] = region_side(m, &rs->r[k]);
    for (int f = 0; f < nf; f++) {
        if (rs->fp_region[f] >= 0)
            continue;
        int best = -1;
        double best_r2 = MIN_R2;
        for (int k = 0; k < n_sketch_regions; k++) {
            if (side[k] != 0 && side_of(m->fp_poses[3 * f]) == 0)
                continue;
            double r2 = explained(rs, &rs->r[k], f, work);
            if (r2 > best_r2)
                best = k, best_r2 = r2;
        }
        if (best < 0) {
            if (!add_region(rs, c->features[f].name, 1)) {
                rc = sf_fail(err, SF_ERR_NOMEM, "regions: out of memory");
                goto done;
            }
            best = rs->n - 1;
        }
        sf_region *r = &rs->r[best];
        r->fps[r->n_fps++] = f;
        rs->fp_region[f] = best;
    }
    if ((rc = split_sides(rs, m, err)) != SF_OK)
        goto done;
    for (int k = 0; k < rs->n; k++) { /* table order */
        sf_region *r = &rs->r[k];
        for (int i = 1; i < r->n_fps; i++)
            for (int j = i; j > 0 && r->fps[j - 1] > r->fps[j]; j--) {
                int t = r->fps[j];
                r->fps[j] = r->fps[j - 1];
                r->fps[j - 1] = t;
            }
    }
done:
    free(group_region);
    free(side);
    free(work);
    return rc;
}

/* ---- blend weights ---- */

static sf_code build_weights(sf_regions *rs, const sf_model *m, sf_error *err)
{
    const sf_character *c = &m->character;
    int nv = c->n_vertices, nr = rs->n;
    graph g;
    sf_code rc = graph_build(&g, c, m->neutral, err);
    if (rc != SF_OK)
        return rc;
    double *W = malloc(sizeof *W * (size_t)nv * nr), *next = malloc(sizeof *next * (size_t)nv * nr);
    double *dist = malloc(sizeof *dist * (size_t)nv);
    int *seeds = malloc(sizeof *seeds * (size_t)c->n_features);
    unsigned char *pinned = calloc((size_t)nv, 1);
    if (!W || !next || !dist || !seeds || !pinned) {
        rc = sf_fail(err, SF_ERR_NOMEM, "regions: out of memory");
        goto done;
    }
    for (int k = 0; k < nr; k++) {
        const sf_region *r = &rs->r[k];
        for (int i = 0; i < r->n_fps; i++)
            seeds[i] = c->features[r->fps[i]].vertex;
        if ((rc = distances(&g, seeds, r->n_fps, dist, err)) != SF_OK)
            goto done;
        for (int v = 0; v < nv; v++)
            W[(size_t)v * nr + k] = isfinite(dist[v]) ? dist[v] : 1e3;
    }
    for (int v = 0; v < nv; v++) { /* soft-min of the distances */
        double *w = W + (size_t)v * nr, lo = w[0], sum = 0.0;
        for (int k = 1; k < nr; k++)
            lo = w[k] < lo ? w[k] : lo;
        for (int k = 0; k < nr; k++)
            sum += (w[k] = exp(-(w[k] - lo) / WEIGHT_TAU_CM));
        for (int k = 0; k < nr; k++)
            w[k] /= sum;
    }
    for (int f = 0; f < c->n_features; f++) { /* an FP's vertex is its region's alone */
        int v = c->features[f].vertex;
        for (int k = 0; k < nr; k++)
            W[(size_t)v * nr + k] = k == rs->fp_region[f];
        pinned[v] = 1;
    }
    for (int step = 0; step < SMOOTH_STEPS; step++) { /* half a Jacobi step, 1/length weights */
        for (int v = 0; v < nv; v++) {
            double *out = next + (size_t)v * nr;
            const double *own = W + (size_t)v * nr;
            if (pinned[v] || g.start[v] == g.start[v + 1]) {
                memcpy(out, own, sizeof *out * (size_t)nr);
                continue;
            }
            double total = 0.0;
            for (int k = 0; k < nr; k++)
                out[k] = 0.0;
            for (int e = g.start[v]; e < g.start[v + 1]; e++) {
                double a = 1.0 / (g.len[e] > 1e-6 ? g.len[e] : 1e-6);
                total += a;
                for (int k = 0; k < nr; k++)
                    out[k] += a * W[(size_t)g.to[e] * nr + k];
            }
            for (int k = 0; k < nr; k++)
                out[k] = 0.5 * own[k] + 0.5 * out[k] / total;
        }
        double *t = W;
        W = next;
        next = t;
    }
    for (int k = 0; k < nr; k++) {
        sf_region *r = &rs->r[k];
        int n = 0;
        for (int v = 0; v < nv; v++)
            n += W[(size_t)v * nr + k] > WEIGHT_CUT;
        r->support = malloc(sizeof *r->support * (size_t)(n ? n : 1));
        r->weight = malloc(sizeof *r->weight * (size_t)(n ? n : 1));
        if (!r->support || !r->weight) {
            rc = sf_fail(err, SF_ERR_NOMEM, "regions: out of memory");
            goto done;
        }
        for (int v = 0; v < nv; v++) {
            double w = W[(size_t)v * nr + k];
            if (w > WEIGHT_CUT) {
                r->support[r->n_support] = v;
                r->weight[r->n_support++] = (float)w;
            }
        }
    }
done:
    graph_free(&g);
    free(W);
    free(next);
    free(dist);
    free(seeds);
    free(pinned);
    return rc;
}

/* Per vertex, the regions over it: the mesh pass's table. */
static sf_code build_vertex_regions(sf_regions *rs, int n_vertices, sf_error *err)
{
    size_t total = 0;
    for (int k = 0; k < rs->n; k++)
        total += (size_t)rs->r[k].n_support;
    rs->n_vertices = n_vertices;
    rs->vertex_start = calloc((size_t)n_vertices + 1, sizeof *rs->vertex_start);
    rs->vertex_region = malloc(sizeof *rs->vertex_region * (total ? total : 1));
    rs->vertex_weight = malloc(sizeof *rs->vertex_weight * (total ? total : 1));
    if (!rs->vertex_start || !rs->vertex_region || !rs->vertex_weight)
        return sf_fail(err, SF_ERR_NOMEM, "regions: out of memory");
    for (int k = 0; k < rs->n; k++)
        for (int i = 0; i < rs->r[k].n_support; i++)
            rs->vertex_start[rs->r[k].support[i] + 1]++;
    for (int v = 0; v < n_vertices; v++)
        rs->vertex_start[v + 1] += rs->vertex_start[v];
    int *fill = malloc(sizeof *fill * (size_t)(n_vertices ? n_vertices : 1));
    if (!fill)
        return sf_fail(err, SF_ERR_NOMEM, "regions: out of memory");
    memcpy(fill, rs->vertex_start, sizeof *fill * (size_t)n_vertices);
    for (int k = 0; k < rs->n; k++) /* region order within a vertex: the sum's order */
        for (int i = 0; i < rs->r[k].n_support; i++) {
            int at = fill[rs->r[k].support[i]]++;
            rs->vertex_region[at] = k;
            rs->vertex_weight[at] = rs->r[k].weight[i];
        }
    free(fill);
    return SF_OK;
}

/* ---- the examples ---- */

static sf_code build_examples(sf_regions *rs, const sf_model *m, sf_error *err)
{
    const sf_character *c = &m->character;
    int nf = c->n_features, nv = c->n_vertices, n = rs->n_ex;
    rs->F = malloc(sizeof *rs->F * 3 * (size_t)nf * n);
    rs->ld = (n + 7) & ~7;
    rs->D = calloc(3 * (size_t)nv * rs->ld, sizeof *rs->D);
    if (!rs->F || !rs->D)
        return sf_fail(err, SF_ERR_NOMEM, "regions: out of memory");
    for (int i = 0; i < n; i++) {
        const double *p = m->fp_poses + (size_t)(i + 1) * 3 * nf;
        for (int j = 0; j < 3 * nf; j++)
            rs->F[(size_t)j * n + i] = p[j] - m->fp_poses[j];
        double *v = sf_model_training_mesh(m, i + 1, err);
        if (!v)
            return err && err->code ? err->code : SF_ERR_NOMEM;
        for (int j = 0; j < 3 * nv; j++)
            rs->D[(size_t)j * rs->ld + i] = (float)(v[j] - m->neutral[j]);
        free(v);
    }
    /* DᵀD, for the rig weights. */
    if (!(rs->mesh_gram = calloc((size_t)n * n, sizeof *rs->mesh_gram)))
        return sf_fail(err, SF_ERR_NOMEM, "regions: out of memory");
    for (size_t j = 0; j < 3 * (size_t)nv; j++) {
        const float *row = rs->D + j * rs->ld;
        for (int a = 0; a < n; a++)
            for (int b = a; b < n; b++)
                rs->mesh_gram[(size_t)a * n + b] += (double)row[a] * row[b];
    }
    for (int a = 0; a < n; a++)
        for (int b = 0; b < a; b++)
            rs->mesh_gram[(size_t)a * n + b] = rs->mesh_gram[(size_t)b * n + a];
    /* ‖F‖₂², the scale of the ridge. */
    double *A = malloc(sizeof *A * 3 * (size_t)nf * n), *s = malloc(sizeof *s * (size_t)n);
    double *Vt = malloc(sizeof *Vt * (size_t)n * n);
    sf_code rc = SF_OK;
    if (!A || !s || !Vt)
        rc = sf_fail(err, SF_ERR_NOMEM, "regions: out of memory");
    else {
        memcpy(A, rs->F, sizeof *A * 3 * (size_t)nf * n);
        if (la_svd_thin(3 * nf, n, A, s, NULL, Vt) != 0)
            rc = sf_fail(err, SF_ERR_NUMERIC, "regions: the examples' SVD failed");
        else
            rs->ridge = RIDGE * s[0] * s[0];
    }
    free(A);
    free(s);
    free(Vt);
    return rc;
}

static sf_code build_grams(sf_regions *rs, const sf_model *m, sf_error *err)
{
    int nf = m->character.n_features, n = rs->n_ex;
    for (int k = 0; k < rs->n; k++) {
        sf_region *r = &rs->r[k];
        if (!(r->other_gram = calloc((size_t)n * n, sizeof *r->other_gram)))
            return sf_fail(err, SF_ERR_NOMEM, "regions: out of memory");
        for (int f = 0; f < nf; f++) {
            if (rs->fp_region[f] == k)
                continue;
            for (int c = 0; c < 3; c++) {
                const double *row = rs->F + (size_t)(3 * f + c) * n;
                for (int i = 0; i < n; i++)
                    for (int j = 0; j < n; j++)
                        r->other_gram[(size_t)i * n + j] += row[i] * row[j];
            }
        }
    }
    return SF_OK;
}

sf_code sf_regions_build(sf_regions *rs, const sf_model *m, sf_error *err)
{
    memset(rs, 0, sizeof *rs);
    rs->n_ex = m->character.n_poses - 1;
    if (rs->n_ex < 1)
        return sf_fail(err, SF_ERR_INVALID, "regions: the character has no example but the neutral");
    sf_code rc;
    if ((rc = build_examples(rs, m, err)) != SF_OK || (rc = assign_fps(rs, m, err)) != SF_OK ||
        (rc = build_weights(rs, m, err)) != SF_OK ||
        (rc = build_vertex_regions(rs, m->character.n_vertices, err)) != SF_OK ||
        (rc = build_grams(rs, m, err)) != SF_OK)
        sf_regions_free(rs);
    return rc;
}

void sf_regions_free(sf_regions *rs)
{
    for (int k = 0; rs->r && k < rs->n; k++) {
        free(rs->r[k].fps);
        free(rs->r[k].support);
        free(rs->r[k].weight);
        free(rs->r[k].other_gram);
    }
    free(rs->r);
    free(rs->fp_region);
    free(rs->D);
    free(rs->F);
    free(rs->mesh_gram);
    free(rs->vertex_start);
    free(rs->vertex_region);
    free(rs->vertex_weight);
    memset(rs, 0, sizeof *rs);
}

sf_code sf_regions_rig_weights(const sf_regions *rs, const double *neutral, const double *vertices,
                               int n_vertices, const double *range, double *w, double *rms_cm,
                               sf_error *err)
{
    int n = rs->n_ex;
    if (n > 64)
        return sf_fail(err, SF_ERR_INVALID, "rig weights: at most 64 examples");
    double b[64] = {0}, dd = 0.0;
    for (size_t j = 0; j < 3 * (size_t)n_vertices; j++) {
        double d = vertices[j] - neutral[j];
        const float *row = rs->D + j * rs->ld;
        for (int i = 0; i < n; i++)
            b[i] += row[i] * d;
        dd += d * d;
    }
    /* min ½ wᵀGw − bᵀw over the box, by projected coordinate descent: the
     * problem is small (n × n) and convex; sweeps until nothing moves. */
    const double *G = rs->mesh_gram;
    double lo[64], hi[64];
    for (int i = 0; i < n; i++) {
        lo[i] = range ? range[2 * i] : 0.0;
        hi[i] = range ? range[2 * i + 1] : 1.0;
        w[i] = 0.0 < lo[i] ? lo[i] : 0.0 > hi[i] ? hi[i] : 0.0; /* the neutral, where it can be */
    }
    for (int sweep = 0; sweep < 500; sweep++) {
        double moved = 0.0;
        for (int i = 0; i < n; i++) {
            if (G[(size_t)i * n + i] <= 0.0)
                continue;
            double g = -b[i];
            for (int k = 0; k < n; k++)
                g += G[(size_t)i * n + k] * w[k];
            double x = w[i] - g / G[(size_t)i * n + i];
            x = x < lo[i] ? lo[i] : x > hi[i] ? hi[i] : x;
            moved = fmax(moved, fabs(x - w[i]));
            w[i] = x;
        }
        if (moved < 1e-10)
            break;
    }
    if (rms_cm) { /* ‖Dw − d‖² = wᵀGw − 2bᵀw + dᵀd */
        double r = dd;
        for (int i = 0; i < n; i++) {
            r -= 2.0 * b[i] * w[i];
            for (int k = 0; k < n; k++)
                r += w[i] * G[(size_t)i * n + k] * w[k];
        }
        *rms_cm = sqrt(fmax(r, 0.0) / n_vertices);
    }
    return SF_OK;
}

int sf_regions_find(const sf_regions *rs, const char *name)
{
    for (int k = 0; k < rs->n; k++)
        if (strcmp(rs->r[k].name, name) == 0)
            return k;
    return -1;
}

/* ---- the keep edit ---- */

size_t sf_regions_n_coeffs(const sf_regions *rs)
{
    return (size_t)rs->n * (size_t)rs->n_ex;
}

void sf_region_add_fps(const sf_regions *rs, int r, const double *z, double *fps)
{
    const sf_region *g = &rs->r[r];
    int n = rs->n_ex;
    for (int i = 0; i < g->n_fps; i++) {
        int f = g->fps[i];
        for (int c = 0; c < 3; c++) {
            const double *row = rs->F + (size_t)(3 * f + c) * n;
            double d = 0.0;
            for (int j = 0; j < n; j++)
                d += row[j] * z[j];
            fps[3 * f + c] += d;
        }
    }
}

typedef float v8f __attribute__((vector_size(32), aligned(4), may_alias));

/* The mesh in float (D is), 8 examples at a time; bz: per region its
 * coefficients as floats (ld of them, zero past n_ex), active: the regions
 * with any, blend: ld floats of scratch. About a million multiply-adds for
 * a lip stroke. */
LA_HOT static void add_mesh(const sf_regions *rs, const float *bz, const unsigned char *active,
                            float *blend, double *vertices)
{
    int ld = rs->ld;
    for (int v = 0; v < rs->n_vertices; v++) {
        const float *c = NULL;
        float scale = 1.0f;
        int k = 0;
        for (int e = rs->vertex_start[v]; e < rs->vertex_start[v + 1]; e++) {
            int r = rs->vertex_region[e];
            if (!active[r])
                continue;
            const float *z = bz + (size_t)r * ld;
            float w = rs->vertex_weight[e];
            if (k == 0) { /* one region: scale its dot product instead */
                c = z, scale = w;
            } else {
                if (k == 1) {
                    for (int j = 0; j < ld; j += 8)
                        *(v8f *)(blend + j) = scale * *(const v8f *)(c + j);
                    c = blend, scale = 1.0f;
                }
                for (int j = 0; j < ld; j += 8)
                    *(v8f *)(blend + j) += w * *(const v8f *)(z + j);
            }
            k++;
        }
        if (k == 0)
            continue;
        for (int a = 0; a < 3; a++) {
            const float *row = rs->D + (size_t)(3 * v + a) * ld;
            v8f acc = {0};
            for (int j = 0; j < ld; j += 8)
                acc += *(const v8f *)(row + j) * *(const v8f *)(c + j);
            float d = acc[0] + acc[1] + acc[2] + acc[3] + acc[4] + acc[5] + acc[6] + acc[7];
            vertices[3 * v + a] += scale * d;
        }
    }
}

sf_code sf_regions_add_mesh(const sf_regions *rs, const double *coeffs, double *vertices,
                            sf_error *err)
{
    size_t nz = (size_t)rs->n * rs->ld;
    float *bz = malloc(sizeof *bz * (nz + (size_t)rs->ld));
    unsigned char *active = calloc((size_t)rs->n + 1, 1);
    int any = 0;
    if (!bz || !active) {
        free(bz), free(active);
        return sf_fail(err, SF_ERR_NOMEM, "regions: out of memory");
    }
    for (int r = 0; r < rs->n; r++) {
        const double *z = coeffs + (size_t)r * rs->n_ex;
        for (int j = 0; j < rs->ld; j++)
            bz[(size_t)r * rs->ld + j] = j < rs->n_ex ? (float)z[j] : 0.0f;
        for (int j = 0; j < rs->n_ex && !active[r]; j++)
            active[r] = z[j] != 0.0;
        any |= active[r];
    }
    if (any)
        add_mesh(rs, bz, active, bz + nz, vertices);
    free(bz), free(active);
    return SF_OK;
}

/* One observed row: weight w on (dir · F_f) Δz = target. */
static void add_row(const sf_regions *rs, int f, const double dir[3], double target, double w,
                    double *H, double *b)
{
    int n = rs->n_ex;
    double a[64];
    for (int i = 0; i < n; i++)
        a[i] = dir[0] * rs->F[(size_t)(3 * f) * n + i] + dir[1] * rs->F[(size_t)(3 * f + 1) * n + i] +
               dir[2] * rs->F[(size_t)(3 * f + 2) * n + i];
    for (int i = 0; i < n; i++) {
        b[i] += w * a[i] * target;
        for (int j = 0; j < n; j++)
            H[(size_t)i * n + j] += w * a[i] * a[j];
    }
}

sf_code sf_region_keep(const sf_regions *rs, int r, const sf_view *view, const sf_fp_obs *obs,
                       const unsigned char *pinned, double *fps, double *dz, sf_error *err)
{
    int n = rs->n_ex;
    if (r < 0 || r >= rs->n)
        return sf_fail(err, SF_ERR_INVALID, "region %d out of range", r);
    if (n > 64)
        return sf_fail(err, SF_ERR_INVALID, "regions: at most 64 examples (the character has %d)", n);
    const sf_region *g = &rs->r[r];
    double H[64 * 64], b[64];
    for (int i = 0; i < n * n; i++)
        H[i] = OTHER_PULL * g->other_gram[i];
    memset(b, 0, sizeof b);
    for (int i = 0; i < n; i++)
        H[i * n + i] += rs->ridge;
    int rows = 0;
    for (int i = 0; i < g->n_fps; i++) {
        int f = g->fps[i];
        const double *base = fps + 3 * f;
        static const double axes[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
        if (pinned && pinned[f]) {
            for (int c = 0; c < 3; c++)
                add_row(rs, f, axes[c], 0.0, PIN_WEIGHT, H, b);
            continue;
        }
        const sf_fp_obs *o = &obs[f];
        if (o->kind == SF_OBS_FULL) {
            for (int c = 0; c < 3; c++)
                add_row(rs, f, axes[c], o->value[c] - base[c], GIVEN_WEIGHT, H, b);
            rows += 3;
        } else if (o->kind == SF_OBS_VIEW) {
            /* Across the stroke it is sure; along it, loose (or both sure);
             * a dragged FP as sure as a given one, both ways. */
            double t[2] = {1, 0}, w_along = 1.0;
            if (o->dragged) {
                w_along = GIVEN_WEIGHT;
            } else if (o->noise_tangent > 0.0) {
                t[0] = o->tangent[0], t[1] = o->tangent[1];
                w_along = ROW_VARIANCE / (ROW_VARIANCE + o->noise_tangent);
            }
            double dirs[2][2] = {{-t[1], t[0]}, {t[0], t[1]}};
            double ws[2] = {o->dragged ? GIVEN_WEIGHT : 1.0, w_along};
            for (int k = 0; k < 2; k++) {
                double d[3], target = 0.0;
                for (int c = 0; c < 3; c++)
                    d[c] = dirs[k][0] * view->right[c] + dirs[k][1] * view->up[c];
                target = dirs[k][0] * o->value[0] + dirs[k][1] * o->value[1] -
                         (d[0] * base[0] + d[1] * base[1] + d[2] * base[2]);
                add_row(rs, f, d, target, ws[k], H, b);
            }
            rows += 2;
        }
    }
    if (rows == 0)
        return SF_OK;
    if (la_cholesky(n, H) != 0 || la_cholesky_solve(n, H, 1, b) != 0)
        return sf_fail(err, SF_ERR_NUMERIC, "region %s: the edit's system is singular", g->name);
    sf_region_add_fps(rs, r, b, fps);
    for (int i = 0; dz && i < n; i++)
        dz[i] += b[i];
    return SF_OK;
}
