/* sketchface-stream-encode: the cost of one pose stream frame in process
 * (sf_draco_stream_encode_raw, as stateless requests get it, or with
 * ENTROPY 1 sf_draco_stream_encode, as sessions do, over every training
 * pose of a character, many
 * rounds): mean and p50 microseconds and bytes, the figure the server's
 * /metrics "encoding" stage should match at one connection.
 *   sketchface-stream-encode CHARACTER_DIR [ROUNDS] [BITS] [ENTROPY]
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "character.h"
#include "draco_codec.h"

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}

static int by_value(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv)
{
    if (argc < 2 || argc > 5) {
        fprintf(stderr, "usage: sketchface-stream-encode CHARACTER_DIR [ROUNDS] [BITS] [ENTROPY]\n");
        return 2;
    }
    int rounds = argc > 2 ? atoi(argv[2]) : 20, bits = argc > 3 ? atoi(argv[3]) : 14,
        entropy = argc > 4 && atoi(argv[4]);
    sf_character c;
    sf_error err = {0};
    if (rounds < 1 || sf_character_load(argv[1], &c, &err) != SF_OK) {
        fprintf(stderr, "sketchface-stream-encode: %s\n", rounds < 1 ? "bad ROUNDS" : err.message);
        return 1;
    }
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    sf_draco_box_grow(c.poses, (size_t)c.n_poses * c.n_vertices, lo, hi);
    sf_draco_opts o = {.position_bits = bits, .speed = 5, .stream_entropy = entropy};
    sf_draco_stream *s = sf_draco_stream_new(&c, c.poses, lo, hi, &o, &err);
    if (!s) {
        fprintf(stderr, "sketchface-stream-encode: %s\n", err.message);
        return 1;
    }
    int n = rounds * c.n_poses;
    size_t nv3 = 3 * (size_t)c.n_vertices;
    double *t = malloc(sizeof *t * (size_t)n), *posed = malloc(sizeof *posed * nv3), sum = 0, bytes = 0;
    for (int i = 0; i < n; i++) {
        /* The server encodes the mesh it just computed: warm in cache. */
        memcpy(posed, c.poses + (size_t)(i % c.n_poses) * nv3, sizeof *posed * nv3);
        const double *v = posed;
        const unsigned char *data;
        size_t size;
        double t0 = now();
        if ((entropy ? sf_draco_stream_encode : sf_draco_stream_encode_raw)(s, v, &data, &size, &err) !=
            SF_OK) {
            fprintf(stderr, "sketchface-stream-encode: %s\n", err.message);
            return 1;
        }
        t[i] = now() - t0;
        sum += t[i];
        bytes += (double)size;
    }
    qsort(t, (size_t)n, sizeof *t, by_value);
    printf("{\"frames\":%d,\"bits\":%d,\"entropy\":%d,\"templated\":%d,\"mean_us\":%.1f,"
           "\"p50_us\":%.1f,\"mean_bytes\":%.0f}\n",
           n, bits, entropy, sf_draco_stream_templated(s), sum / n * 1e6, t[n / 2] * 1e6, bytes / n);
    free(t);
    free(posed);
    sf_draco_stream_free(s);
    sf_character_free(&c);
    return 0;
}
