/* sketchface-subdivide: a bench-only character variant with about 4x the
 * vertices, for the mesh-size scaling rows. Midpoint subdivision of every
 * pose: the original vertices keep their indices (so features.tsv still
 * names the same points), then one vertex per edge (its midpoint) and one per
 * face (its centroid); an n-gon becomes n quads. 9409 vertices -> 37 k.
 *   sketchface-subdivide CHARACTER_DIR OUT_DIR */
#include <errno.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "character.h"

static int cmp_u64(const void *a, const void *b)
{
    uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
    return (x > y) - (x < y);
}

static uint64_t edge_key(int a, int b)
{
    return a < b ? (uint64_t)a << 32 | (uint32_t)b : (uint64_t)b << 32 | (uint32_t)a;
}

static long edge_index(const uint64_t *edges, size_t n, int a, int b)
{
    uint64_t k = edge_key(a, b);
    const uint64_t *e = bsearch(&k, edges, n, sizeof *edges, cmp_u64);
    return e ? (long)(e - edges) : -1;
}

static int copy_file(const char *from, const char *to)
{
    FILE *in = fopen(from, "rb"), *out = in ? fopen(to, "wb") : NULL;
    char buf[65536];
    size_t n;
    int ok = in && out;
    while (ok && (n = fread(buf, 1, sizeof buf, in)) > 0)
        ok = fwrite(buf, 1, n, out) == n;
    if (in)
        fclose(in);
    if (out && fclose(out) != 0)
        ok = 0;
    return ok ? 0 : -1;
}

int main(int argc, char **argv)
{
    if (argc != 3) {
        fprintf(stderr, "usage: sketchface-subdivide CHARACTER_DIR OUT_DIR\n");
        return 2;
    }
    const char *src = argv[1], *dst = argv[2];
    sf_character c;
    sf_error err = {0};
    if (sf_character_load(src, &c, &err) != SF_OK) {
        fprintf(stderr, "sketchface-subdivide: %s\n", err.message);
        return 1;
    }
    size_t n_corners = (size_t)c.face_start[c.n_faces];
    uint64_t *edges = malloc(sizeof *edges * n_corners);
    if (!edges)
        return 1;
    for (int f = 0; f < c.n_faces; f++) {
        int s = c.face_start[f], n = c.face_start[f + 1] - s;
        for (int k = 0; k < n; k++)
            edges[s + k] = edge_key(c.face_vertices[s + k], c.face_vertices[s + (k + 1) % n]);
    }
    qsort(edges, n_corners, sizeof *edges, cmp_u64);
    size_t n_edges = 0;
    for (size_t i = 0; i < n_corners; i++)
        if (!n_edges || edges[i] != edges[n_edges - 1])
            edges[n_edges++] = edges[i];
    const long nv = c.n_vertices, n_new = nv + (long)n_edges + c.n_faces;

    char path[4096], line[8192];
    snprintf(path, sizeof path, "%s/poses", dst);
    if ((mkdir(dst, 0755) != 0 && errno != EEXIST) || (mkdir(path, 0755) != 0 && errno != EEXIST)) {
        fprintf(stderr, "sketchface-subdivide: cannot create %s\n", path);
        return 1;
    }
    char from[4096], to[4096];
    snprintf(from, sizeof from, "%s/features.tsv", src);
    snprintf(to, sizeof to, "%s/features.tsv", dst);
    if (copy_file(from, to) != 0) {
        fprintf(stderr, "sketchface-subdivide: cannot copy %s\n", from);
        return 1;
    }
    snprintf(from, sizeof from, "%s/poses.tsv", src);
    snprintf(to, sizeof to, "%s/poses.tsv", dst);
    FILE *index = fopen(from, "r");
    if (!index || copy_file(from, to) != 0) {
        fprintf(stderr, "sketchface-subdivide: cannot copy %s\n", from);
        return 1;
    }
    int p = 0, header = 1;
    for (; fgets(line, sizeof line, index); p++) {
        if (header || line[0] == '\n' || line[0] == '\r') {
            header = 0, p--;
            continue; /* the header, blank lines */
        }
        char *tab1 = strchr(line, '\t'), *tab2 = tab1 ? strchr(tab1 + 1, '\t') : NULL;
        char *file = tab2 ? tab2 + 1 : NULL, *end = file ? strpbrk(file, "\t\r\n") : NULL;
        if (!end || p >= c.n_poses) {
            fprintf(stderr, "sketchface-subdivide: %s: unexpected line %d\n", from, p + 2);
            return 1;
        }
        *end = 0;
        snprintf(path, sizeof path, "%s/%s", dst, file);
        FILE *out = fopen(path, "w");
        if (!out) {
            fprintf(stderr, "sketchface-subdivide: cannot write %s\n", path);
            return 1;
        }
        const double *v = c.poses + (size_t)p * 3 * nv;
        for (long i = 0; i < nv; i++)
            fprintf(out, "v %.6f %.6f %.6f\n", v[3 * i], v[3 * i + 1], v[3 * i + 2]);
        for (size_t e = 0; e < n_edges; e++) {
            long a = (long)(edges[e] >> 32), b = (long)(uint32_t)edges[e];
            fprintf(out, "v %.6f %.6f %.6f\n", (v[3 * a] + v[3 * b]) / 2,
                    (v[3 * a + 1] + v[3 * b + 1]) / 2, (v[3 * a + 2] + v[3 * b + 2]) / 2);
        }
        for (int f = 0; f < c.n_faces; f++) {
            int s = c.face_start[f], n = c.face_start[f + 1] - s;
            double m[3] = {0, 0, 0};
            for (int k = 0; k < n; k++)
                for (int j = 0; j < 3; j++)
                    m[j] += v[3 * c.face_vertices[s + k] + j] / n;
            fprintf(out, "v %.6f %.6f %.6f\n", m[0], m[1], m[2]);
        }
        for (int f = 0; f < c.n_faces; f++) {
            int s = c.face_start[f], n = c.face_start[f + 1] - s;
            const int *fv = c.face_vertices + s;
            long centre = nv + (long)n_edges + f;
            for (int k = 0; k < n; k++) {
                long next = nv + edge_index(edges, n_edges, fv[k], fv[(k + 1) % n]);
                long prev = nv + edge_index(edges, n_edges, fv[(k + n - 1) % n], fv[k]);
                fprintf(out, "f %d %ld %ld %ld\n", fv[k] + 1, next + 1, centre + 1, prev + 1);
            }
        }
        if (fclose(out) != 0) {
            fprintf(stderr, "sketchface-subdivide: cannot write %s\n", path);
            return 1;
        }
    }
    fclose(index);
    fprintf(stderr, "sketchface-subdivide: %s: %d -> %ld vertices, %d -> %zu quads, %d poses\n",
            dst, c.n_vertices, n_new, c.n_faces, n_corners, p);
    free(edges);
    sf_character_free(&c);
    return 0;
}
