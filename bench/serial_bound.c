/* sketchface-serial-bound: the serial lower bound of one pose request with a
 * mesh, in process on one core, for the benchmark's requests (4 strokes x 50
 * points over each training pose with noise, 108 sets, cycled): posing, then
 * the pose stream frame, then the full Draco mesh (our templated writer,
 * then Draco's own encoder: the same bytes), each request's times summed
 * stage by stage. No server, no sockets: what a server's p50 at one
 * connection can at best approach.
 *   sketchface-serial-bound MODEL_FILE CHARACTER_DIR [REPEATS] [--json] */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "character.h"
#include "draco_codec.h"
#include "model_file.h"
#include "posing.h"
#include "stroke_sets.h"

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}

static int cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv)
{
    if (argc < 3 || argc > 5) {
        fprintf(stderr, "usage: sketchface-serial-bound MODEL_FILE CHARACTER_DIR [REPEATS] [--json]\n");
        return 2;
    }
    int repeats = argc > 3 ? atoi(argv[3]) : 5, json = argc > 4 && strcmp(argv[4], "--json") == 0;
    sf_error err = {0};
    sf_model m;
    sf_character c;
    sf_poser poser;
    if (repeats < 1 || sf_model_load(argv[1], &m, &err) != SF_OK ||
        sf_poser_init(&poser, &m, &err) != SF_OK || sf_character_load(argv[2], &c, &err) != SF_OK) {
        fprintf(stderr, "sketchface-serial-bound: %s\n", repeats < 1 ? "bad REPEATS" : err.message);
        return 1;
    }
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    sf_draco_box_grow(c.poses, (size_t)c.n_poses * c.n_vertices, lo, hi);
    sf_draco_opts o = {.position_bits = 14, .speed = 5}; /* sketchfaced's defaults */
    sf_draco_opts own = o;
    own.draco_writer = 1;
    sf_draco_encoder *full = sf_draco_encoder_new(&c, &o, &err);
    sf_draco_encoder *draco = full ? sf_draco_encoder_new(&c, &own, &err) : NULL;
    sf_draco_stream *stream = draco ? sf_draco_stream_new(&c, c.poses, lo, hi, &o, &err) : NULL;
    stroke_sets ss;
    if (!stream || stroke_sets_make(&m, 50, &ss) != 0 || ss.n_sets == 0) {
        fprintf(stderr, "sketchface-serial-bound: %s\n", stream ? "no stroke sets" : err.message);
        return 1;
    }
    sf_view front;
    sf_view_named("front", &front, NULL);
    int total = ss.n_sets * repeats;
    /* posing; posing + stream frame; posing + full mesh (template; Draco) */
    double *t[4];
    for (int k = 0; k < 4; k++)
        t[k] = malloc(sizeof *t[k] * (size_t)total);
    for (int i = 0; i < total; i++) {
        sf_stroke in[STROKE_SET_STROKES];
        for (int k = 0; k < STROKE_SET_STROKES; k++)
            in[k] = (sf_stroke){50, stroke_sets_stroke(&ss, i % ss.n_sets, k)};
        sf_pose_request req = {.view = front, .n_strokes = STROKE_SET_STROKES, .strokes = in,
                               .want_mesh = 1};
        sf_pose_result r;
        const unsigned char *data;
        size_t size;
        double t0 = now();
        if (sf_pose(&poser, &req, &r, &err) != SF_OK) {
            fprintf(stderr, "sketchface-serial-bound: %s\n", err.message);
            return 1;
        }
        double t1 = now();
        sf_code rc = sf_draco_stream_encode_raw(stream, r.vertices, &data, &size, &err);
        double t2 = now();
        rc |= sf_draco_encode(full, r.vertices, &data, &size, &err);
        double t3 = now();
        rc |= sf_draco_encode(draco, r.vertices, &data, &size, &err);
        double t4 = now();
        if (rc != SF_OK) {
            fprintf(stderr, "sketchface-serial-bound: %s\n", err.message);
            return 1;
        }
        t[0][i] = (t1 - t0) * 1e3;
        t[1][i] = (t2 - t0) * 1e3;
        t[2][i] = (t1 - t0 + t3 - t2) * 1e3;
        t[3][i] = (t1 - t0 + t4 - t3) * 1e3;
        sf_pose_result_free(&r);
    }
    static const char *keys[4] = {"pose", "pose_stream", "pose_draco", "pose_draco_encoder"};
    if (json)
        printf("{\"requests\":%d,\"templated\":%d,\"mesh_templated\":%d", total,
               sf_draco_stream_templated(stream), sf_draco_templated(full));
    else
        printf("in process, one core, %d requests (4 strokes x 50 points), 14 bits, speed 5\n\n"
               "(pose_draco: our templated writer, %s; pose_draco_encoder: Draco's encoder)\n\n"
               "| work | p50 ms | mean ms |\n|---|---|---|\n", total,
               sf_draco_templated(full) ? "in use" : "NOT in use (Draco's encoder)");
    for (int k = 0; k < 4; k++) {
        double mean = 0;
        for (int i = 0; i < total; i++)
            mean += t[k][i] / total;
        qsort(t[k], (size_t)total, sizeof(double), cmp);
        if (json)
            printf(",\"%s\":{\"p50_ms\":%.4f,\"mean_ms\":%.4f}", keys[k], t[k][total / 2], mean);
        else
            printf("| %s | %.3f | %.3f |\n", keys[k], t[k][total / 2], mean);
        free(t[k]);
    }
    if (json)
        printf("}\n");
    stroke_sets_free(&ss);
    sf_draco_stream_free(stream);
    sf_draco_encoder_free(full);
    sf_draco_encoder_free(draco);
    sf_character_free(&c);
    sf_poser_free(&poser);
    sf_model_free(&m);
    return 0;
}
