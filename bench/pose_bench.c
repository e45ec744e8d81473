/* sketchface-pose-bench: the cost of one posing request on one core, by
 * stage: 4 strokes of 50 points (upper and lower outer lip, right brow,
 * right upper lid) drawn over each training pose with noise, 100+ different
 * stroke sets, many repetitions; plus the memory a loaded model takes.
 *   sketchface-pose-bench MODEL_FILE [REPEATS [POINTS_PER_STROKE [--json]]]
 * --json: one JSON line instead of the table (bench/run.sh collects it). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "model_file.h"
#include "posing.h"
#include "stroke_sets.h"

#ifndef SKETCHFACE_VERSION
#define SKETCHFACE_VERSION "unknown"
#endif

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

int main(int argc, char **argv)
{
    static const char usage[] = "usage: sketchface-pose-bench MODEL_FILE [REPEATS [POINTS [--json]]]\n";
    if (argc == 2 && (strcmp(argv[1], "-h") == 0 || strcmp(argv[1], "--help") == 0))
        return fputs(usage, stdout), 0;
    if (argc == 2 && strcmp(argv[1], "--version") == 0)
        return printf("sketchface-pose-bench %s\n", SKETCHFACE_VERSION), 0;
    if (argc < 2) {
        fputs(usage, stderr);
        return 2;
    }
    int repeats = argc > 2 ? atoi(argv[2]) : 20;
    int points = argc > 3 ? atoi(argv[3]) : 50;
    int json = argc > 4 && strcmp(argv[4], "--json") == 0;
    if (repeats < 1 || points < 2 || points > 10000) {
        fprintf(stderr, "sketchface-pose-bench: REPEATS >= 1, POINTS 2-10000\n");
        return 2;
    }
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
    enum { WANT = STROKE_SET_STROKES };
    stroke_sets ss;
    if (stroke_sets_make(&m, points, &ss) != 0 || ss.n_sets == 0) {
        fprintf(stderr, "sketchface-pose-bench: no stroke sets\n");
        return 1;
    }
    int n_sets = ss.n_sets;
    sf_view front;
    sf_view_named("front", &front, NULL);
    int total = n_sets * repeats;
    double *t[4];
    for (int k = 0; k < 4; k++)
        t[k] = malloc(sizeof *t[k] * total);
    for (int i = 0; i < total; i++) {
        sf_stroke in[WANT];
        for (int k = 0; k < WANT; k++)
            in[k] = (sf_stroke){points, stroke_sets_stroke(&ss, i % n_sets, k)};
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
    const char *names[4] = {"labelling (4 strokes)", "completion + refinement", "FPs to mesh", "total"};
    static const char *keys[4] = {"labelling", "completion", "mesh", "total"};
    double p50[4], p99[4], mean[4];
    for (int k = 0; k < 4; k++) {
        mean[k] = 0;
        for (int i = 0; i < total; i++)
            mean[k] += t[k][i] / total;
        qsort(t[k], total, sizeof(double), cmp);
        p50[k] = t[k][total / 2];
        p99[k] = t[k][(int)(0.99 * total)];
    }
    double rss_mb = (after - before) / 1024.0;
    if (json) {
        printf("{\"points_per_stroke\":%d,\"strokes\":%d,\"vertices\":%d,\"requests\":%d,"
               "\"model_rss_mb\":%.1f", points, WANT, c->n_vertices, total, rss_mb);
        for (int k = 0; k < 4; k++)
            printf(",\"%s\":{\"p50_ms\":%.4f,\"p99_ms\":%.4f,\"mean_ms\":%.4f}", keys[k], p50[k],
                   p99[k], mean[k]);
        printf("}\n");
    } else {
        printf("posing, one request = %d strokes x %d points, front view; %d stroke sets x %d = %d "
               "requests, one thread; %d vertices\n\n", WANT, points, n_sets, repeats, total,
               c->n_vertices);
        printf("| stage | p50 (ms) | p99 (ms) | mean (ms) |\n|---|---|---|---|\n");
        for (int k = 0; k < 4; k++)
            printf("| %s | %.3f | %.3f | %.3f |\n", names[k], p50[k], p99[k], mean[k]);
        printf("\nmemory: model file %s loaded + poser: %.1f MB resident\n", argv[1], rss_mb);
    }
    for (int k = 0; k < 4; k++)
        free(t[k]);
    stroke_sets_free(&ss);
    sf_poser_free(&poser);
    sf_model_free(&m);
    return 0;
}
