#include "basis_glb.h"

#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "glb_container.h"

/* Per region: the vertices of the polygons touching its support, ascending:
 * where its targets' positions or normals can differ from zero. */
typedef struct ring {
    int n;
    int *v;
} ring;

static int region_ring(const sf_character *c, const sf_region *g, ring *out)
{
    unsigned char *in = calloc(c->n_vertices, 1), *mark = calloc(c->n_vertices, 1);
    out->n = 0;
    out->v = NULL;
    if (!in || !mark) {
        free(in), free(mark);
        return -1;
    }
    for (int i = 0; i < g->n_support; i++)
        in[g->support[i]] = 1;
    for (int f = 0; f < c->n_faces; f++) {
        int a = c->face_start[f], b = c->face_start[f + 1], touches = 0;
        for (int i = a; i < b && !touches; i++)
            touches = in[c->face_vertices[i]];
        for (int i = a; i < b && touches; i++)
            mark[c->face_vertices[i]] = 1;
    }
    for (int v = 0; v < c->n_vertices; v++)
        out->n += mark[v];
    if ((out->v = malloc(sizeof *out->v * (out->n ? out->n : 1)))) {
        out->n = 0;
        for (int v = 0; v < c->n_vertices; v++)
            if (mark[v])
                out->v[out->n++] = v;
    }
    free(in), free(mark);
    return out->v ? 0 : -1;
}

typedef struct writer {
    const sf_model *m;
    ring *rings;     /* per region */
    float *disp;     /* one target, n_vertices×3 */
    double *pos;     /* neutral + disp */
    float *n0, *n1;  /* the neutral's normals, the target's */
} writer;

static void writer_free(writer *w)
{
    for (int r = 0; w->rings && r < w->m->regions.n; r++)
        free(w->rings[r].v);
    free(w->rings), free(w->disp), free(w->pos), free(w->n0), free(w->n1);
}

static const ring *target_ring(const writer *w, int t)
{
    const sf_morph_block *k = sf_morph_block_of(&w->m->morph, t);
    return k->region < 0 ? NULL : &w->rings[k->region];
}

static json_t *vec3(const float v[3])
{
    return json_pack("[f,f,f]", (double)v[0], (double)v[1], (double)v[2]);
}

static size_t put_view(json_t *views, size_t *at, size_t len)
{
    json_array_append_new(views, json_pack("{s:i, s:I, s:I}", "buffer", 0, "byteOffset",
                                           (json_int_t)*at, "byteLength", (json_int_t)len));
    *at += len;
    return json_array_size(views) - 1;
}

/* The JSON: accessors and views in the order the BIN chunk is written. */
static json_t *basis_json(writer *w, size_t *bin_len)
{
    const sf_model *m = w->m;
    const sf_character *c = &m->character;
    const sf_morph_basis *b = &m->morph;
    int nv = c->n_vertices;
    long long n_tri = sf_glb_fan_triangles(c);
    json_t *views = json_array(), *acc = json_array(), *targets = json_array();
    json_t *names = json_array(), *blocks = json_array();
    size_t at = 0;
    float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (int i = 0; i < 3 * nv; i++) {
        lo[i % 3] = fminf(lo[i % 3], (float)m->neutral[i]);
        hi[i % 3] = fmaxf(hi[i % 3], (float)m->neutral[i]);
    }
    json_array_append_new(acc, json_pack("{s:I, s:i, s:i, s:s, s:o, s:o}", "bufferView",
                                         (json_int_t)put_view(views, &at, 12 * (size_t)nv),
                                         "componentType", SF_GL_FLOAT, "count", nv, "type",
                                         "VEC3", "min", vec3(lo), "max", vec3(hi)));
    json_array_append_new(acc, json_pack("{s:I, s:i, s:i, s:s}", "bufferView",
                                         (json_int_t)put_view(views, &at, 12 * (size_t)nv),
                                         "componentType", SF_GL_FLOAT, "count", nv, "type",
                                         "VEC3"));
    json_array_append_new(acc, json_pack("{s:I, s:i, s:I, s:s}", "bufferView",
                                         (json_int_t)put_view(views, &at, 12 * (size_t)n_tri),
                                         "componentType", SF_GL_UNSIGNED_INT, "count",
                                         (json_int_t)(3 * n_tri), "type", "SCALAR"));
    size_t *ring_view = calloc(m->regions.n + 1, sizeof *ring_view);
    for (int r = 0; ring_view && r < m->regions.n; r++)
        ring_view[r] = put_view(views, &at, 4 * (size_t)w->rings[r].n);
    for (int t = 0; ring_view && t < b->n_targets; t++) {
        const ring *g = target_ring(w, t);
        size_t n = g ? (size_t)g->n : (size_t)nv;
        sf_morph_target(m, t, w->disp);
        float tlo[3] = {0, 0, 0}, thi[3] = {0, 0, 0}; /* off the ring it is zero */
        if (!g)
            tlo[0] = tlo[1] = tlo[2] = INFINITY, thi[0] = thi[1] = thi[2] = -INFINITY;
        for (int i = 0; i < 3 * nv; i++) {
            tlo[i % 3] = fminf(tlo[i % 3], w->disp[i]);
            thi[i % 3] = fmaxf(thi[i % 3], w->disp[i]);
        }
        size_t pv = put_view(views, &at, 12 * n), nvw = put_view(views, &at, 12 * n);
        json_t *pa, *na;
        if (!g) {
            pa = json_pack("{s:I, s:i, s:i, s:s, s:o, s:o}", "bufferView", (json_int_t)pv,
                           "componentType", SF_GL_FLOAT, "count", nv, "type", "VEC3", "min",
                           vec3(tlo), "max", vec3(thi));
            na = json_pack("{s:I, s:i, s:i, s:s}", "bufferView", (json_int_t)nvw,
                           "componentType", SF_GL_FLOAT, "count", nv, "type", "VEC3");
        } else {
            size_t iv = ring_view[sf_morph_block_of(b, t)->region];
            pa = json_pack("{s:i, s:i, s:s, s:o, s:o, s:{s:i, s:{s:I, s:i}, s:{s:I}}}",
                           "componentType", SF_GL_FLOAT, "count", nv, "type", "VEC3", "min",
                           vec3(tlo), "max", vec3(thi), "sparse", "count", g->n, "indices",
                           "bufferView", (json_int_t)iv, "componentType", SF_GL_UNSIGNED_INT,
                           "values", "bufferView", (json_int_t)pv);
            na = json_pack("{s:i, s:i, s:s, s:{s:i, s:{s:I, s:i}, s:{s:I}}}", "componentType",
                           SF_GL_FLOAT, "count", nv, "type", "VEC3", "sparse", "count", g->n,
                           "indices", "bufferView", (json_int_t)iv, "componentType",
                           SF_GL_UNSIGNED_INT, "values", "bufferView", (json_int_t)nvw);
        }
        json_array_append_new(acc, pa);
        json_array_append_new(acc, na);
        json_array_append_new(targets, json_pack("{s:I, s:I}", "POSITION",
                                                 (json_int_t)json_array_size(acc) - 2, "NORMAL",
                                                 (json_int_t)json_array_size(acc) - 1));
        const sf_morph_block *k = sf_morph_block_of(b, t);
        char name[SF_NAME_LEN + 16];
        if (t == 0)
            snprintf(name, sizeof name, "global.mean");
        else
            snprintf(name, sizeof name, "%s.%d", k->name, t - k->first + (k->region < 0 ? 0 : 1));
        json_array_append_new(names, json_string(name));
    }
    for (int i = 0; i < b->n_blocks; i++)
        json_array_append_new(blocks, json_pack("{s:s, s:i, s:i}", "name", b->blocks[i].name,
                                                "first", b->blocks[i].first, "count",
                                                b->blocks[i].count));
    free(ring_view);
    char tag[16];
    snprintf(tag, sizeof tag, "%08x", (unsigned)b->tag);
    *bin_len = at;
    return json_pack(
        "{s:{s:s, s:s}, s:i, s:[{s:[i]}], s:[{s:i, s:[f,f,f], s:s}],"
        " s:[{s:[{s:{s:i, s:i}, s:i, s:i, s:i, s:o}], s:{s:o, s:{s:s, s:o}}}],"
        " s:[{s:s, s:{s:[f,f,f,f], s:f, s:f}}], s:o, s:o, s:[{s:I}]}",
        "asset", "version", "2.0", "generator", "sketchface", "scene", 0, "scenes", "nodes", 0,
        "nodes", "mesh", 0, "scale", 0.01, 0.01, 0.01, "name", c->name, "meshes",
        "primitives", "attributes", "POSITION", 0, "NORMAL", 1, "indices", 2, "material", 0,
        "mode", SF_GL_TRIANGLES, "targets", targets, "extras", "targetNames", names,
        "sketchface", "basis", tag, "blocks", blocks, "materials", "name", "skin",
        "pbrMetallicRoughness", "baseColorFactor", 0.80, 0.62, 0.52, 1.0, "metallicFactor", 0.0,
        "roughnessFactor", 0.6, "accessors", acc, "bufferViews", views, "buffers", "byteLength",
        (json_int_t)at);
}

/* v (n_vertices×3) at g's vertices. */
static unsigned char *put_ring(unsigned char *p, const float *v, const ring *g)
{
    for (int i = 0; i < g->n; i++)
        for (int j = 0; j < 3; j++)
            p = sf_glb_put_float(p, v[3 * (size_t)g->v[i] + j]);
    return p;
}

static unsigned char *put_dense(unsigned char *p, const float *v, size_t n)
{
    for (size_t i = 0; i < n; i++)
        p = sf_glb_put_float(p, v[i]);
    return p;
}

sf_code sf_basis_glb_write(const sf_model *m, sf_gltf_buf *out, sf_error *err)
{
    const sf_character *c = &m->character;
    size_t nv3 = 3 * (size_t)c->n_vertices;
    out->len = 0;
    writer w = {.m = m};
    w.rings = calloc(m->regions.n + 1, sizeof *w.rings);
    w.disp = malloc(sizeof *w.disp * nv3);
    w.pos = malloc(sizeof *w.pos * nv3);
    w.n0 = malloc(sizeof *w.n0 * nv3);
    w.n1 = malloc(sizeof *w.n1 * nv3);
    if (!w.rings || !w.disp || !w.pos || !w.n0 || !w.n1) {
        writer_free(&w);
        return sf_fail(err, SF_ERR_NOMEM, "basis glTF: out of memory");
    }
    for (int r = 0; r < m->regions.n; r++)
        if (region_ring(c, &m->regions.r[r], &w.rings[r]) != 0) {
            writer_free(&w);
            return sf_fail(err, SF_ERR_NOMEM, "basis glTF: out of memory");
        }
    size_t bin_len = 0;
    json_t *root = basis_json(&w, &bin_len);
    char *json = root ? json_dumps(root, JSON_COMPACT) : NULL;
    json_decref(root);
    unsigned char *p = json ? sf_glb_layout(out, json, strlen(json), bin_len, "basis glTF", err)
                            : NULL;
    free(json);
    if (!p) {
        writer_free(&w);
        return err && err->code ? err->code : sf_fail(err, SF_ERR_NOMEM, "basis glTF: out of memory");
    }
    for (size_t i = 0; i < nv3; i++)
        p = sf_glb_put_float(p, (float)m->neutral[i]);
    sf_glb_vertex_normals(c, m->neutral, w.n0);
    p = put_dense(p, w.n0, nv3);
    p = sf_glb_put_fan_indices(p, c);
    for (int r = 0; r < m->regions.n; r++)
        for (int i = 0; i < w.rings[r].n; i++)
            p = sf_glb_put32(p, (uint32_t)w.rings[r].v[i]);
    for (int t = 0; t < m->morph.n_targets; t++) {
        const ring *g = target_ring(&w, t);
        sf_morph_target(m, t, w.disp);
        for (size_t i = 0; i < nv3; i++)
            w.pos[i] = m->neutral[i] + w.disp[i];
        sf_glb_vertex_normals(c, w.pos, w.n1);
        for (size_t i = 0; i < nv3; i++)
            w.n1[i] -= w.n0[i];
        p = g ? put_ring(p, w.disp, g) : put_dense(p, w.disp, nv3);
        p = g ? put_ring(p, w.n1, g) : put_dense(p, w.n1, nv3);
    }
    writer_free(&w);
    return SF_OK;
}
