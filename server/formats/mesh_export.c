#include "mesh_export.h"

#include <stdint.h>
#include <string.h>

int sf_write_obj(FILE *f, const sf_character *c, const double *vertices)
{
    fprintf(f, "# sketchface pose of %s\n", c->name);
    for (int v = 0; v < c->n_vertices; v++)
        fprintf(f, "v %.5f %.5f %.5f\n", vertices[3 * v], vertices[3 * v + 1], vertices[3 * v + 2]);
    /* Texture coordinates one per vertex (OBJ's v runs up, glTF's down). */
    for (int v = 0; c->uvs && v < c->n_vertices; v++)
        fprintf(f, "vt %.6f %.6f\n", c->uvs[2 * v], 1.0 - c->uvs[2 * v + 1]);
    for (int i = 0; i < c->n_faces; i++) {
        fputc('f', f);
        for (int k = c->face_start[i]; k < c->face_start[i + 1]; k++)
            fprintf(f, c->uvs ? " %d/%d" : " %d", c->face_vertices[k] + 1, c->face_vertices[k] + 1);
        fputc('\n', f);
    }
    return ferror(f) ? -1 : 0;
}

int sf_write_raw(FILE *f, int n_vertices, const double *vertices)
{
    for (int i = 0; i < 3 * n_vertices; i++) {
        float x = (float)vertices[i];
        uint32_t u;
        memcpy(&u, &x, sizeof u);
        unsigned char b[4] = {u, u >> 8, u >> 16, u >> 24};
        if (fwrite(b, 1, 4, f) != 4)
            return -1;
    }
    return 0;
}
