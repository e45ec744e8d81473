/* draco_check REPLY.drc REFERENCE.raw: decode a Draco mesh with Draco's own
 * decoder and report how far its points lie from the reference vertices
 * (raw float32 xyz). Draco may reorder points, so each decoded point is
 * matched to its nearest reference vertex. Prints
 * "points N triangles M max_error E" (cm).
 *
 * draco_check --points FRAME.drc REFERENCE: a pose stream frame (a Draco
 * point cloud), point j against point j of REFERENCE — a Draco mesh
 * (decoded) or, with a .raw name, float32 xyz — in order, no matching.
 * Prints "points N max_error E". */
#include <float.h>
#include <stdio.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "draco_codec.h"

static unsigned char *slurp(const char *path, size_t *n)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return NULL;
    fseek(f, 0, SEEK_END);
    long len = ftell(f);
    fseek(f, 0, SEEK_SET);
    unsigned char *d = malloc(len > 0 ? (size_t)len : 1);
    *n = d && len > 0 ? fread(d, 1, (size_t)len, f) : 0;
    fclose(f);
    return d;
}

/* Point j of the frame against point j of the reference. */
static int check_points(const char *frame_path, const char *ref_path)
{
    size_t fn, rn;
    unsigned char *frame = slurp(frame_path, &fn), *ref = slurp(ref_path, &rn);
    if (!frame || !ref) {
        fprintf(stderr, "draco_check: cannot read the inputs\n");
        return 1;
    }
    int n, nr, nt, *tri = NULL;
    float *pos, *rpos;
    sf_error err = {0};
    if (sf_draco_decode_points(frame, fn, &n, &pos, &err) != SF_OK) {
        fprintf(stderr, "draco_check: %s\n", err.message);
        return 1;
    }
    size_t pl = strlen(ref_path);
    if (pl > 4 && strcmp(ref_path + pl - 4, ".raw") == 0) {
        nr = (int)(rn / 12);
        rpos = malloc(rn + 1);
        memcpy(rpos, ref, rn); /* little-endian host */
    } else if (sf_draco_decode(ref, rn, &nr, &rpos, &nt, &tri, &err) != SF_OK) {
        fprintf(stderr, "draco_check: reference: %s\n", err.message);
        return 1;
    }
    if (nr != n) {
        fprintf(stderr, "draco_check: %d points against %d\n", n, nr);
        return 1;
    }
    double worst = 0;
    for (int i = 0; i < 3 * n; i++) {
        double e = fabs((double)pos[i] - rpos[i]);
        worst = e > worst ? e : worst;
    }
    printf("points %d max_error %.6f\n", n, worst);
    free(pos), free(rpos), free(tri), free(frame), free(ref);
    return 0;
}

int main(int argc, char **argv)
{
    if (argc == 4 && strcmp(argv[1], "--points") == 0)
        return check_points(argv[2], argv[3]);
    if (argc != 3) {
        fprintf(stderr, "usage: draco_check REPLY.drc REFERENCE.raw\n");
        return 2;
    }
    size_t dn, rn;
    unsigned char *drc = slurp(argv[1], &dn), *raw = slurp(argv[2], &rn);
    if (!drc || !raw) {
        fprintf(stderr, "draco_check: cannot read the inputs\n");
        return 1;
    }
    int nv, nt, *tri;
    float *pos;
    sf_error err = {0};
    if (sf_draco_decode(drc, dn, &nv, &pos, &nt, &tri, &err) != SF_OK) {
        fprintf(stderr, "draco_check: %s\n", err.message);
        return 1;
    }
    const float *ref = (const float *)raw; /* little-endian host */
    size_t nr = rn / 12;
    double worst = 0;
    for (int i = 0; i < nv; i++) {
        double best = DBL_MAX;
        for (size_t j = 0; j < nr; j++) {
            double d = 0;
            for (int k = 0; k < 3; k++) {
                double e = (double)pos[3 * i + k] - ref[3 * j + k];
                d += e * e;
            }
            if (d < best)
                best = d;
        }
        if (best > worst)
            worst = best;
    }
    printf("points %d triangles %d max_error %.6f\n", nv, nt, worst > 0 ? __builtin_sqrt(worst) : 0.0);
    free(pos);
    free(tri);
    free(drc);
    free(raw);
    return 0;
}
