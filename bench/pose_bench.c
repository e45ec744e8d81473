/* sketchface-pose-bench: the cost of one posing request on one core, by
 * stage: 4 strokes of 50 points (upper and lower outer lip, right brow,
 * right upper lid) drawn over each training pose with noise, 100+ different
 * stroke sets, many repetitions; plus the memory a loaded model takes.
 *   sketchface-pose-bench MODEL_FILE [REPEATS] */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "model_file.h"
#include "posing.h"
#include "synthetic_strokes.h"

static long rss_kb(void)
{
    FILE *f = fopen("/proc/self/statm", "r");
    long pages = 0, resident = 0;
    if (f) {
        if (fscanf(f, "%ld %ld", &pages, &resident) != 2)
            resident = 0;
        fclose(f);
    }
    return resident * (sysconf(_SC_PAGESIZE) / 1024);
}

static int cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Resample a stroke to exactly n points (by index interpolation). */
static void resample(const synth_stroke *s, int n, double *out)
{
    for (int i = 0; i < n; i++) {
        double t = (double)i * (s->n - 1) / (n - 1);
        int a = (int)t, b = a + 1 < s->n ? a + 1 : a;
        double f = t - a;
        for (int j = 0; j < 2; j++)
            out[2 * i + j] = s->uv[2 * a + j] + f * (s->uv[2 * b + j] - s->uv[2 * a + j]);
    }
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        fprintf(stderr, "usage: sketchface-pose-bench MODEL_FILE [REPEATS]\n");
        return 2;
    }
    int repeats = argc > 2 ? atoi(argv[2]) : 20;
    sf_error err = {0};
    sf_model m;
    long before = rss_kb();
    if (sf_model_load(argv[1], &m, &err) != SF_OK) {
        fprintf(stderr, "%s\n", err.message);
        return 1;
    }
    sf_poser poser;
    if (sf_poser_init(&poser, &m, &err) != SF_OK) {
        fprintf(stderr, "%s\n", err.message);
        return 1;
    }
    long after = rss_kb();
    const sf_character *c = &m.character;
    double *normals = malloc(sizeof *normals * 3 * c->n_features);
    sf_model_feature_normals(&m, normals);
    sf_view front;
    sf_view_named("front", &front, NULL);
    /* Stroke sets: for every training pose, 3 noise seeds. */
    enum { POINTS = 50, WANT = 4 };
    int sets = 3 * c->n_poses;
    double (*uv)[WANT][2 * POINTS] = malloc(sizeof *uv * sets);
    int n_sets = 0;
    for (int p = 0; p < c->n_poses; p++)
        for (int seed = 0; seed < 3; seed++) {
            synth_opts so = {.spacing = 0.15, .noise = 0.05, .seed = 7919u * p + seed};
            synth_stroke st[32];
            int ns = synth_strokes(&m, m.fp_poses + (size_t)p * 3 * c->n_features, normals,
                                   &front, &so, st, 32);
            /* strokes come in group order: brow_r, brow_l, eye_r (2), eye_l (2), lips (2), ... */
            int pick[WANT] = {0, 2, 6, 7};
            for (int k = 0; k < WANT && ns > 7; k++)
                resample(&st[pick[k]], POINTS, uv[n_sets][k]);
            n_sets += ns > 7;
            synth_strokes_free(st, ns);
        }
    int total = n_sets * repeats;
    double *t[4];
    for (int k = 0; k < 4; k++)
        t[k] = malloc(sizeof *t[k] * total);
    for (int i = 0; i < total; i++) {
        sf_stroke in[WANT];
        for (int k = 0; k < WANT; k++)
            in[k] = (sf_stroke){POINTS, uv[i % n_sets][k]};
        sf_pose_request req = {.view = front, .n_strokes = WANT, .strokes = in, .want_mesh = 1};
        sf_pose_result r;
        if (sf_pose(&poser, &req, &r, &err) != SF_OK) {
            fprintf(stderr, "%s\n", err.message);
            return 1;
        }
        for (int k = 0; k < 3; k++)
            t[k][i] = r.stage_seconds[k] * 1e3;
        t[3][i] = (r.stage_seconds[0] + r.stage_seconds[1] + r.stage_seconds[2]) * 1e3;
        sf_pose_result_free(&r);
    }
    const char *names[4] = {"labelling (4 strokes)", "completion + refinement", "FPs to mesh (9409 vertices)", "total"};
    printf("posing, one request = %d strokes x %d points, front view; %d stroke sets x %d = %d requests, one thread\n\n",
           WANT, POINTS, n_sets, repeats, total);
    printf("| stage | p50 (ms) | p99 (ms) | mean (ms) |\n|---|---|---|---|\n");
    for (int k = 0; k < 4; k++) {
        double mean = 0;
        for (int i = 0; i < total; i++)
            mean += t[k][i] / total;
        qsort(t[k], total, sizeof(double), cmp);
        printf("| %s | %.3f | %.3f | %.3f |\n", names[k], t[k][total / 2], t[k][(int)(0.99 * total)], mean);
    }
    printf("\nmemory: model file %s loaded + poser: %.1f MB resident\n", argv[1], (after - before) / 1024.0);
    for (int k = 0; k < 4; k++)
        free(t[k]);
    free(uv), free(normals);
    sf_poser_free(&poser);
    sf_model_free(&m);
    return 0;
}
