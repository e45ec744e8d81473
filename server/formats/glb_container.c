#include "glb_container.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

enum {
    GLB_HEADER = 12,        /* magic, version, total length */
    GLB_CHUNK_HEADER = 8,   /* length, type */
    GLB_MAGIC = 0x46546C67, /* "glTF" */
    GLB_JSON = 0x4E4F534A,  /* "JSON" */
    GLB_BIN = 0x004E4942    /* "BIN\0" */
};

static size_t pad4(size_t n) { return (n + 3) & ~(size_t)3; }

unsigned char *sf_glb_put32(unsigned char *p, uint32_t v)
{
    p[0] = (unsigned char)v;
    p[1] = (unsigned char)(v >> 8);
    p[2] = (unsigned char)(v >> 16);
    p[3] = (unsigned char)(v >> 24);
    return p + 4;
}

unsigned char *sf_glb_put_float(unsigned char *p, float x)
{
    uint32_t u;
    memcpy(&u, &x, sizeof u);
    return sf_glb_put32(p, u);
}

long long sf_glb_fan_triangles(const sf_character *c)
{
    long long n = 0;
    for (int f = 0; f < c->n_faces; f++)
        if (c->face_start[f + 1] - c->face_start[f] >= 3)
            n += c->face_start[f + 1] - c->face_start[f] - 2;
    return n;
}

unsigned char *sf_glb_put_fan_indices(unsigned char *p, const sf_character *c)
{
    for (int f = 0; f < c->n_faces; f++) {
        const int *fv = c->face_vertices + c->face_start[f];
        int deg = c->face_start[f + 1] - c->face_start[f];
        for (int k = 1; k + 1 < deg; k++) {
            p = sf_glb_put32(p, (uint32_t)fv[0]);
            p = sf_glb_put32(p, (uint32_t)fv[k]);
            p = sf_glb_put32(p, (uint32_t)fv[k + 1]);
        }
    }
    return p;
}

unsigned char *sf_glb_layout(sf_gltf_buf *out, const char *json, size_t json_len, size_t bin_len,
                             const char *what, sf_error *err)
{
    out->len = 0;
    size_t json_chunk = pad4(json_len), bin_chunk = pad4(bin_len);
    size_t total = GLB_HEADER + GLB_CHUNK_HEADER + json_chunk + GLB_CHUNK_HEADER + bin_chunk;
    if (bin_len > UINT32_MAX || total > UINT32_MAX) {
        sf_fail(err, SF_ERR_INVALID, "%s: %zu bytes is over the GLB limit", what, total);
        return NULL;
    }
    if (out->cap < total) {
        unsigned char *p = realloc(out->data, total);
        if (!p) {
            sf_fail(err, SF_ERR_NOMEM, "%s: out of memory for %zu bytes", what, total);
            return NULL;
        }
        out->data = p;
        out->cap = total;
    }
    unsigned char *p = out->data;
    p = sf_glb_put32(p, GLB_MAGIC);
    p = sf_glb_put32(p, 2);
    p = sf_glb_put32(p, (uint32_t)total);
    p = sf_glb_put32(p, (uint32_t)json_chunk);
    p = sf_glb_put32(p, GLB_JSON);
    memcpy(p, json, json_len);
    memset(p + json_len, ' ', json_chunk - json_len);
    p += json_chunk;
    p = sf_glb_put32(p, (uint32_t)bin_chunk);
    p = sf_glb_put32(p, GLB_BIN);
    memset(p + bin_len, 0, bin_chunk - bin_len);
    out->len = total;
    return p;
}

void sf_glb_vertex_normals(const sf_character *c, const double *v, float *n)
{
    double *acc = malloc(sizeof *acc * 3 * (size_t)c->n_vertices);
    if (acc)
        sf_character_vertex_normals(c, v, acc);
    for (size_t i = 0; i < (size_t)c->n_vertices; i++) {
        const double *a = acc ? acc + 3 * i : NULL;
        int none = !a || (a[0] == 0 && a[1] == 0 && a[2] == 0); /* glTF wants unit normals */
        for (int j = 0; j < 3; j++)
            n[3 * i + j] = none ? (float)(j == 2) : (float)a[j];
    }
    free(acc);
}

json_t *sf_glb_material(void)
{
    return json_pack("{s:s, s:{s:[f,f,f,f], s:f, s:f}, s:b}", "name", "skin",
                     "pbrMetallicRoughness", "baseColorFactor", 0.80, 0.62, 0.52, 1.0,
                     "metallicFactor", 0.0, "roughnessFactor", 0.6, "doubleSided", 0);
}
