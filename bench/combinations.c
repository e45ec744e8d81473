/* sketchface-combinations: does the region model reach faces no example
 * shows (issue 17)? Each test face puts one side's brow from one example,
 * the other side's eye from a second and the mouth from a third onto the
 * neutral. The parts are blended on the mesh independently of the model's
 * own regions (regions.c): a soft-min, τ = 1 cm, of the straight distance
 * on the neutral to each part's FPs, the nose's bridge and tip a part that
 * stays. Every FP of the face is given exactly, and the mean vertex error
 * against the composed mesh is measured for
 *  - the region model: "rest": "keep" from the neutral (regions.h);
 *  - the global model: "rest": "infer" (the paper's map from FPs to mesh);
 *  - least squares over the examples' displacements at the FPs.
 * Two settings: the three examples trained on (the combination is new, its
 * parts are not), and left out of training (the parts are new too).
 *   sketchface-combinations CHARACTER_DIR [N [SEED]]
 * N: faces per setting (default 100; the second setting trains a model
 * per face). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "baselines.h"
#include "character.h"
#include "posing.h"

#ifndef SKETCHFACE_VERSION
#define SKETCHFACE_VERSION "unknown"
#endif

#define PART_TAU_CM 1.0
#define MOVES_CM 0.2 /* an example moves a part: its FPs this far on average */

enum { BROW_R, BROW_L, EYE_R, EYE_L, MOUTH, STILL, N_PARTS };
static const char *const part_names[N_PARTS] = {"brow_r", "brow_l", "eye_r", "eye_l", "mouth", ""};

/* Which part an FP belongs to, by its group and name: brows, eyes (with
 * their cheekbones), the nose's bridge and tip still, the rest (lips, chin,
 * jaw, nostrils, cheeks) the mouth. */
static int part_of(const sf_character *c, int f)
{
    const char *g = c->groups[c->features[f].group].name, *n = c->features[f].name;
    for (int p = BROW_R; p <= EYE_L; p++)
        if (!strcmp(g, part_names[p]))
            return p;
    if (!strcmp(n, "cheekbone_r"))
        return EYE_R;
    if (!strcmp(n, "cheekbone_l"))
        return EYE_L;
    if (!strcmp(n, "nose_bridge") || !strcmp(n, "nose_tip"))
        return STILL;
    return MOUTH;
}

/* Per vertex and part, the part's blend weight (nv × N_PARTS). */
static double *part_weights(const sf_character *c)
{
    int nv = c->n_vertices;
    double *w = malloc(sizeof *w * (size_t)nv * N_PARTS);
    if (!w)
        return NULL;
    for (int v = 0; v < nv; v++) {
        double d[N_PARTS], lo = INFINITY, sum = 0.0;
        for (int p = 0; p < N_PARTS; p++)
            d[p] = INFINITY;
        for (int f = 0; f < c->n_features; f++) {
            const double *a = c->poses + 3 * (size_t)v, *b = c->poses + 3 * (size_t)c->features[f].vertex;
            double e = sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                            (a[2] - b[2]) * (a[2] - b[2]));
            int p = part_of(c, f);
            d[p] = e < d[p] ? e : d[p];
        }
        for (int p = 0; p < N_PARTS; p++)
            lo = d[p] < lo ? d[p] : lo;
        for (int p = 0; p < N_PARTS; p++)
            sum += (d[p] = exp(-(d[p] - lo) / PART_TAU_CM));
        for (int p = 0; p < N_PARTS; p++)
            w[(size_t)v * N_PARTS + p] = d[p] / sum;
    }
    return w;
}

/* How far example e moves part p's FPs, on average (cm). */
static double part_motion(const sf_character *c, int e, int p)
{
    size_t V3 = 3 * (size_t)c->n_vertices;
    double total = 0.0;
    int n = 0;
    for (int f = 0; f < c->n_features; f++) {
        if (part_of(c, f) != p)
            continue;
        const double *a = c->poses + 3 * (size_t)c->features[f].vertex;
        const double *b = a + (size_t)e * V3;
        total += sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                      (a[2] - b[2]) * (a[2] - b[2]));
        n++;
    }
    return n ? total / n : 0.0;
}

/* A random example (1..n_poses-1) that moves part p, not in taken[0..k). */
static int pick(const sf_character *c, int p, const int *taken, int k, unsigned *seed)
{
    int cand[256], n = 0;
    for (int e = 1; e < c->n_poses && n < 256; e++) {
        int used = 0;
        for (int i = 0; i < k; i++)
            used |= taken[i] == e;
        if (!used && part_motion(c, e, p) > MOVES_CM)
            cand[n++] = e;
    }
    return n ? cand[rand_r(seed) % n] : -1;
}

/* The composed face: the neutral plus, per part, its example's
 * displacement (none: 0) weighted by the part's blend weights. */
static void compose(const sf_character *c, const double *w, const int *example, double *mesh)
{
    size_t V3 = 3 * (size_t)c->n_vertices;
    memcpy(mesh, c->poses, sizeof *mesh * V3);
    for (int v = 0; v < c->n_vertices; v++)
        for (int p = 0; p < N_PARTS; p++) {
            if (example[p] <= 0)
                continue;
            const double *ex = c->poses + (size_t)example[p] * V3;
            for (int k = 0; k < 3; k++)
                mesh[3 * v + k] += w[(size_t)v * N_PARTS + p] * (ex[3 * v + k] - c->poses[3 * v + k]);
        }
}

typedef struct errors {
    double sum[3], worst[3]; /* region, global, least squares */
    int n;
} errors;

/* One face through the three methods, every FP given exactly; sub: the
 * character ps's model was trained on. */
static int measure(const sf_character *sub, const sf_poser *ps, const double *mesh, errors *e)
{
    const sf_character *c = sub;
    int nf = c->n_features, nv = c->n_vertices;
    const double *train = ps->model->fp_poses; /* the training FPs, as least squares fits them */
    sf_fixed_fp *fx = malloc(sizeof *fx * (size_t)nf);
    double *target = malloc(sizeof *target * 3 * (size_t)nf);
    double *lsq = malloc(sizeof *lsq * 3 * (size_t)nv);
    unsigned char *obs = malloc(3 * (size_t)nf);
    if (!fx || !target || !lsq || !obs)
        return fprintf(stderr, "sketchface-combinations: out of memory\n"), -1;
    for (int f = 0; f < nf; f++) {
        fx[f].feature = f;
        memcpy(fx[f].xyz, mesh + 3 * (size_t)c->features[f].vertex, sizeof fx[f].xyz);
        memcpy(target + 3 * f, fx[f].xyz, sizeof fx[f].xyz);
    }
    memset(obs, 1, 3 * (size_t)nf);
    for (int method = 0; method < 3; method++) {
        double mean, max;
        if (method < 2) {
            sf_pose_request req = {.n_fixed = nf, .fixed = fx, .want_mesh = 1,
                                   .rest = method == 0 ? SF_REST_KEEP : SF_REST_INFER};
            sf_view_named("front", &req.view, NULL);
            sf_pose_result r;
            sf_error err = {0};
            if (sf_pose(ps, &req, &r, &err) != SF_OK)
                return fprintf(stderr, "sketchface-combinations: %s\n", err.message), -1;
            vertex_errors(r.vertices, mesh, nv, &mean, &max);
            sf_pose_result_free(&r);
        } else {
            baseline_least_squares(sub, train, target, obs, lsq);
            vertex_errors(lsq, mesh, nv, &mean, &max);
        }
        if (getenv("SF_DEBUG"))
            fprintf(stderr, "  method %d: %.6f\n", method, mean);
        e->sum[method] += mean;
        e->worst[method] = mean > e->worst[method] ? mean : e->worst[method];
    }
    e->n++;
    free(fx), free(target), free(lsq), free(obs);
    return 0;
}

static void report(const char *setting, const errors *e)
{
    double m[3];
    for (int k = 0; k < 3; k++)
        m[k] = e->n ? e->sum[k] / e->n : 0.0;
    printf("%-30s %7.4f (%.4f)  %7.4f (%.4f)  %7.4f (%.4f)   %5.1f %%   %5.1f %%\n", setting, m[0],
           e->worst[0], m[1], e->worst[1], m[2], e->worst[2], 100.0 * (1.0 - m[0] / m[1]),
           100.0 * (1.0 - m[0] / m[2]));
}

int main(int argc, char **argv)
{
    static const char usage[] = "usage: sketchface-combinations CHARACTER_DIR [N [SEED]]\n";
    if (argc == 2 && (!strcmp(argv[1], "-h") || !strcmp(argv[1], "--help")))
        return fputs(usage, stdout), 0;
    if (argc == 2 && !strcmp(argv[1], "--version"))
        return printf("sketchface-combinations %s\n", SKETCHFACE_VERSION), 0;
    if (argc < 2 || argc > 4)
        return fputs(usage, stderr), 2;
    int n_faces = argc > 2 ? atoi(argv[2]) : 100;
    unsigned seed = argc > 3 ? (unsigned)atoi(argv[3]) : 1;
    if (n_faces < 1)
        return fputs(usage, stderr), 2;
    sf_character c;
    sf_error err = {0};
    if (sf_character_load(argv[1], &c, &err) != SF_OK) {
        fprintf(stderr, "sketchface-combinations: %s\n", err.message);
        return 1;
    }
    double *w = part_weights(&c);
    double *mesh = malloc(sizeof *mesh * 3 * (size_t)c.n_vertices);
    if (!w || !mesh)
        return fputs("sketchface-combinations: out of memory\n", stderr), 1;
    sf_train_opts o;
    sf_train_opts_default(&o);
    sf_model full;
    sf_poser full_poser;
    if (sf_model_train(&c, &o, &full, &err) != SF_OK ||
        sf_poser_init(&full_poser, &full, &err) != SF_OK) {
        fprintf(stderr, "sketchface-combinations: %s\n", err.message);
        return 1;
    }
    printf("%s: %d faces per setting (seed %u): one side's brow, the other eye and the mouth\n"
           "from three examples; every FP given exactly; mean vertex error, cm (worst face's)\n\n",
           c.name, n_faces, seed);
    printf("%-30s %-16s %-16s %-16s %s\n", "", "region (keep)", "global (infer)", "least squares",
           "region's gain on global, on least squares");
    errors trained = {0}, held_out = {0};
    for (int setting = 0; setting < 2; setting++) {
        unsigned s = seed;
        for (int i = 0; i < n_faces; i++) {
            int side = rand_r(&s) % 2, example[N_PARTS] = {0}, taken[3];
            int brow = side ? BROW_L : BROW_R, eye = side ? EYE_R : EYE_L;
            taken[0] = example[brow] = pick(&c, brow, taken, 0, &s);
            taken[1] = example[eye] = pick(&c, eye, taken, 1, &s);
            taken[2] = example[MOUTH] = pick(&c, MOUTH, taken, 2, &s);
            if (taken[0] < 0 || taken[1] < 0 || taken[2] < 0)
                return fputs("sketchface-combinations: too few examples move a part\n", stderr), 1;
            compose(&c, w, example, mesh);
            if (getenv("SF_DEBUG"))
                fprintf(stderr, "face %d: %s %s, %s %s, mouth %s\n", i, part_names[brow],
                        c.pose_names[example[brow]], part_names[eye], c.pose_names[example[eye]],
                        c.pose_names[example[MOUTH]]);
            if (setting == 0) {
                if (measure(&c, &full_poser, mesh, &trained) != 0)
                    return 1;
                continue;
            }
            sf_character sub;
            sf_model m;
            sf_poser ps;
            if (!loo_without_poses(&c, taken, 3, &sub) || sf_model_train(&sub, &o, &m, &err) != SF_OK ||
                sf_poser_init(&ps, &m, &err) != SF_OK) {
                fprintf(stderr, "sketchface-combinations: face %d: %s\n", i, err.message);
                return 1;
            }
            int rc = measure(&sub, &ps, mesh, &held_out);
            sf_poser_free(&ps);
            sf_model_free(&m);
            free(sub.poses);
            if (rc != 0)
                return 1;
        }
    }
    report("its examples trained on", &trained);
    report("its examples left out", &held_out);
    sf_poser_free(&full_poser);
    sf_model_free(&full);
    free(w), free(mesh);
    sf_character_free(&c);
    return 0;
}
