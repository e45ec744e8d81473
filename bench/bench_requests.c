/* sketchface-bench-requests: writes the benchmark's pose requests as JSON
 * lines (one `POST /v1/characters/{id}/pose` body per line, the shape of
 * `sketchface pose --strokes`), for sketchface-load --requests-file and
 * bench/wrk_pose.lua.
 *   sketchface-bench-requests MODEL_FILE [POINTS_PER_STROKE] > requests.jsonl */
#include <stdio.h>
#include <stdlib.h>

#include "model_file.h"
#include "stroke_sets.h"

int main(int argc, char **argv)
{
    if (argc < 2 || argc > 3) {
        fprintf(stderr, "usage: sketchface-bench-requests MODEL_FILE [POINTS_PER_STROKE]\n");
        return 2;
    }
    int points = argc > 2 ? atoi(argv[2]) : 50;
    if (points < 2 || points > 10000) {
        fprintf(stderr, "sketchface-bench-requests: points per stroke must be 2-10000\n");
        return 2;
    }
    sf_error err = {0};
    sf_model m;
    if (sf_model_load(argv[1], &m, &err) != SF_OK) {
        fprintf(stderr, "sketchface-bench-requests: %s\n", err.message);
        return 1;
    }
    stroke_sets ss;
    if (stroke_sets_make(&m, points, &ss) != 0) {
        fprintf(stderr, "sketchface-bench-requests: out of memory\n");
        return 1;
    }
    for (int s = 0; s < ss.n_sets; s++) {
        fputs("{\"view\": \"front\", \"strokes\": [", stdout);
        for (int k = 0; k < STROKE_SET_STROKES; k++) {
            const double *uv = stroke_sets_stroke(&ss, s, k);
            fputs(k ? ", [" : "[", stdout);
            for (int i = 0; i < points; i++)
                printf("%s[%.4f, %.4f]", i ? ", " : "", uv[2 * i], uv[2 * i + 1]);
            fputs("]", stdout);
        }
        fputs("]}\n", stdout);
    }
    fprintf(stderr, "sketchface-bench-requests: %d requests of %d strokes x %d points\n",
            ss.n_sets, STROKE_SET_STROKES, points);
    stroke_sets_free(&ss);
    sf_model_free(&m);
    return ferror(stdout) ? 1 : 0;
}
