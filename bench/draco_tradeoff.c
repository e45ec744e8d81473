/* sketchface-draco: the size/error/time trade-off of Draco position
 * quantisation and encoder speed, over every training pose of a character.
 * Chooses sketchfaced's default (--draco-bits, --draco-speed). Mesh rows
 * time sf_draco_encode as the server runs it (the templated writer where it
 * holds for the setting) and Draco's own encoder (the same bytes).
 *   sketchface-draco CHARACTER_DIR [--json]   (--json: one JSON line per row) */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "character.h"
#include "draco_codec.h"

#ifndef SKETCHFACE_VERSION
#define SKETCHFACE_VERSION "unknown"
#endif

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}

/* Largest distance from a decoded point to its nearest input vertex (Draco
 * may reorder points). Brute force: it runs once per setting. */
static double max_error(const sf_character *c, const double *v, const float *pos, int n)
{
    double worst = 0;
    for (int i = 0; i < n; i++) {
        double best = DBL_MAX;
        for (int j = 0; j < c->n_vertices; j++) {
            double dx = pos[3 * i] - v[3 * j], dy = pos[3 * i + 1] - v[3 * j + 1],
                   dz = pos[3 * i + 2] - v[3 * j + 2];
            double d = dx * dx + dy * dy + dz * dz;
            if (d < best)
                best = d;
        }
        if (best > worst)
            worst = best;
    }
    return sqrt(worst);
}

/* One row of the table, as Markdown or as a JSON line (bench/run.sh). */
/* draco_s < 0: no Draco-encoder column (stream frames); templated: the
 * mesh writer in use (-1: not a mesh row). */
static void print_row(int json, const char *connectivity, int bits, int speed, double bytes, double raw,
                      double enc_s, double draco_s, int templated, double dec_s, double error)
{
    char draco[32] = "–";
    if (draco_s >= 0)
        snprintf(draco, sizeof draco, "%.2f", draco_s * 1e3);
    const char *writer = templated < 0 ? "–" : templated ? "template" : "Draco";
    if (json)
        printf("{\"connectivity\":\"%s\",\"bits\":%d,\"speed\":%d,\"mean_bytes\":%.0f,"
               "\"ratio_to_raw\":%.3f,\"encode_ms\":%.3f,\"draco_encode_ms\":%.3f,\"templated\":%d,"
               "\"decode_ms\":%.3f,\"max_error_cm\":%.5f}\n",
               connectivity, bits, speed, bytes, bytes / raw, enc_s * 1e3,
               draco_s >= 0 ? draco_s * 1e3 : enc_s * 1e3, templated, dec_s * 1e3, error);
    else
        printf("| %s | %d | %d | %.0f | %.3f | %.2f | %s | %s | %.2f | %.4f |\n", connectivity, bits, speed,
               bytes, bytes / raw, enc_s * 1e3, draco, writer, dec_s * 1e3, error);
}

int main(int argc, char **argv)
{
    static const char usage[] = "usage: sketchface-draco CHARACTER_DIR [--json]\n";
    if (argc == 2 && (strcmp(argv[1], "-h") == 0 || strcmp(argv[1], "--help") == 0))
        return fputs(usage, stdout), 0;
    if (argc == 2 && strcmp(argv[1], "--version") == 0)
        return printf("sketchface-draco %s\n", SKETCHFACE_VERSION), 0;
    int json = argc == 3 && strcmp(argv[2], "--json") == 0;
    if (argc != 2 && !json) {
        fputs(usage, stderr);
        return 2;
    }
    sf_character c;
    sf_error err = {0};
    if (sf_character_load(argv[1], &c, &err) != SF_OK) {
        fprintf(stderr, "sketchface-draco: %s\n", err.message);
        return 1;
    }
    static const int bits[] = {10, 11, 12, 13, 14, 16};
    /* Speed 4: the fastest with edgebreaker's valence connectivity coder
     * (smaller, and as cheap as speed 5 for the templated writer). */
    static const int mesh_speeds[] = {0, 4, 5, 10};
    static const int speeds[] = {0, 5, 10}; /* stream frames */
    const size_t raw = 12u * (size_t)c.n_vertices;
    if (!json) {
        printf("%s, %d poses; raw float32 mesh: %zu bytes. Error: the largest distance of a decoded\n"
               "point from its vertex (neutral pose); time: one encode, mean over the poses.\n\n",
               c.name, c.n_poses, raw);
        printf("| connectivity | bits | speed | mean bytes | ratio to raw | encode ms | Draco's encoder ms "
               "| writer | decode ms | max error (cm) |\n");
        printf("|---|---|---|---|---|---|---|---|---|---|\n");
    }
    for (int seq = 0; seq < 2; seq++)
    for (size_t b = 0; b < sizeof bits / sizeof *bits; b++) {
        if (seq && bits[b] != 12 && bits[b] != 14)
            continue; /* sequential: a few rows suffice to compare */
        for (size_t s = 0; s < sizeof mesh_speeds / sizeof *mesh_speeds; s++) {
            sf_draco_opts o = {.position_bits = bits[b], .speed = mesh_speeds[s], .sequential = seq};
            sf_draco_opts own = o;
            own.draco_writer = 1;
            sf_draco_encoder *e = sf_draco_encoder_new(&c, &o, &err);
            sf_draco_encoder *d = e ? sf_draco_encoder_new(&c, &own, &err) : NULL;
            if (!d) {
                fprintf(stderr, "sketchface-draco: %s\n", err.message);
                return 1;
            }
            double bytes = 0, t_enc = 0, t_draco = 0, t_dec = 0, error = 0;
            for (int p = 0; p < c.n_poses; p++) {
                const double *v = c.poses + (size_t)p * 3 * c.n_vertices;
                const unsigned char *data;
                size_t size;
                double t_d = now();
                if (sf_draco_encode(d, v, &data, &size, &err) != SF_OK) {
                    fprintf(stderr, "sketchface-draco: %s\n", err.message);
                    return 1;
                }
                double t0 = now();
                t_draco += t0 - t_d;
                if (sf_draco_encode(e, v, &data, &size, &err) != SF_OK) {
                    fprintf(stderr, "sketchface-draco: %s\n", err.message);
                    return 1;
                }
                double t1 = now();
                int nv, nt, *tri;
                float *pos;
                if (sf_draco_decode(data, size, &nv, &pos, &nt, &tri, &err) != SF_OK) {
                    fprintf(stderr, "sketchface-draco: %s\n", err.message);
                    return 1;
                }
                t_dec += now() - t1;
                t_enc += t1 - t0;
                bytes += (double)size;
                if (p == 0)
                    error = max_error(&c, v, pos, nv);
                free(pos);
                free(tri);
            }
            int templated = sf_draco_templated(e);
            sf_draco_encoder_free(e);
            sf_draco_encoder_free(d);
            print_row(json, seq ? "sequential" : "edgebreaker", bits[b], mesh_speeds[s], bytes / c.n_poses,
                      (double)raw, t_enc / c.n_poses, t_draco / c.n_poses, templated, t_dec / c.n_poses,
                      error);
        }
    }
    /* Pose stream frames: positions only, in the decoded mesh's point order. */
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    sf_draco_box_grow(c.poses, (size_t)c.n_poses * c.n_vertices, lo, hi);
    for (size_t b = 0; b < sizeof bits / sizeof *bits; b++) {
        if (bits[b] != 12 && bits[b] != 14)
            continue;
        for (size_t s = 0; s < 2 * (sizeof speeds / sizeof *speeds); s++) {
            /* The server's frames (quantised values as they are), then
             * Draco's entropy-coded ones (--draco-stream-entropy). */
            int entropy = s >= sizeof speeds / sizeof *speeds;
            sf_draco_opts o = {.position_bits = bits[b], .speed = speeds[s % (sizeof speeds / sizeof *speeds)],
                               .stream_entropy = entropy};
            sf_draco_stream *e = sf_draco_stream_new(&c, c.poses, lo, hi, &o, &err);
            if (!e) {
                fprintf(stderr, "sketchface-draco: %s\n", err.message);
                return 1;
            }
            const int *order = sf_draco_stream_order(e);
            double bytes = 0, t_enc = 0, t_dec = 0, error = 0;
            for (int p = 0; p < c.n_poses; p++) {
                const double *v = c.poses + (size_t)p * 3 * c.n_vertices;
                const unsigned char *data;
                size_t size;
                double t0 = now();
                if ((entropy ? sf_draco_stream_encode : sf_draco_stream_encode_raw)(e, v, &data, &size,
                                                                                    &err) != SF_OK) {
                    fprintf(stderr, "sketchface-draco: %s\n", err.message);
                    return 1;
                }
                double t1 = now();
                int nv;
                float *pos;
                if (sf_draco_decode_points(data, size, &nv, &pos, &err) != SF_OK) {
                    fprintf(stderr, "sketchface-draco: %s\n", err.message);
                    return 1;
                }
                t_dec += now() - t1;
                t_enc += t1 - t0;
                bytes += (double)size;
                for (int j = 0; j < nv; j++) {
                    double d = 0;
                    for (int k = 0; k < 3; k++)
                        d += (pos[3 * j + k] - v[3 * order[j] + k]) * (pos[3 * j + k] - v[3 * order[j] + k]);
                    error = fmax(error, sqrt(d));
                }
                free(pos);
            }
            sf_draco_stream_free(e);
            print_row(json, entropy ? "stream (points, entropy)" : "stream (points)", bits[b], o.speed,
                      bytes / c.n_poses, (double)raw,
                      t_enc / c.n_poses, -1, -1, t_dec / c.n_poses, error);
        }
    }
    sf_character_free(&c);
    return 0;
}
