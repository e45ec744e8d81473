#include "basis_glb.h"

#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <stdint.h>
#include <string.h>

#include <meshoptimizer.h>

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
    int n_views;
    unsigned char *view_stride; /* per view: bytes per element (12 VEC3, 4 index) */
    unsigned char *view_float;  /* per view: float data (meshopt's exponential filter) */
    ring *rings;     /* per region */
    float (*bounds)[2][3]; /* per target: its POSITION accessor's min and max (write_bin) */
    float *disp;     /* one target, n_vertices×3 */
    double *pos;     /* neutral + disp */
    float *n0, *n1;  /* the neutral's normals, the target's */
} writer;

static void writer_free(writer *w)
{
    for (int r = 0; w->rings && r < w->m->regions.n; r++)
        free(w->rings[r].v);
    free(w->rings), free(w->disp), free(w->pos), free(w->n0), free(w->n1);
    free(w->view_stride), free(w->view_float), free(w->bounds);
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

static size_t put_view(writer *w, json_t *views, size_t *at, size_t len, int stride, int is_float)
{
    json_array_append_new(views, json_pack("{s:i, s:I, s:I}", "buffer", 0, "byteOffset",
                                           (json_int_t)*at, "byteLength", (json_int_t)len));
    *at += len;
    if (w->view_stride && w->n_views < w->m->morph.n_targets * 2 + w->m->regions.n + 8) {
        w->view_stride[w->n_views] = (unsigned char)stride;
        w->view_float[w->n_views] = (unsigned char)is_float;
    }
    w->n_views++;
    return json_array_size(views) - 1;
}

/* The JSON: accessors and views in the order the BIN chunk is written
 * (write_bin, which runs first: it finds each target's bounds). */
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
                                         (json_int_t)put_view(w, views, &at, 12 * (size_t)nv, 12, 1),
                                         "componentType", SF_GL_FLOAT, "count", nv, "type",
                                         "VEC3", "min", vec3(lo), "max", vec3(hi)));
    json_array_append_new(acc, json_pack("{s:I, s:i, s:i, s:s}", "bufferView",
                                         (json_int_t)put_view(w, views, &at, 12 * (size_t)nv, 12, 1),
                                         "componentType", SF_GL_FLOAT, "count", nv, "type",
                                         "VEC3"));
    json_array_append_new(acc, json_pack("{s:I, s:i, s:I, s:s}", "bufferView",
                                         (json_int_t)put_view(w, views, &at, 12 * (size_t)n_tri, 4, 0),
                                         "componentType", SF_GL_UNSIGNED_INT, "count",
                                         (json_int_t)(3 * n_tri), "type", "SCALAR"));
    size_t *ring_view = calloc(m->regions.n + 1, sizeof *ring_view);
    for (int r = 0; ring_view && r < m->regions.n; r++)
        ring_view[r] = put_view(w, views, &at, 4 * (size_t)w->rings[r].n, 4, 0);
    for (int t = 0; ring_view && t < b->n_targets; t++) {
        const ring *g = target_ring(w, t);
        size_t n = g ? (size_t)g->n : (size_t)nv;
        const float *tlo = w->bounds[t][0], *thi = w->bounds[t][1];
        size_t pv = put_view(w, views, &at, 12 * n, 12, 1);
        size_t nvw = put_view(w, views, &at, 12 * n, 12, 1);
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
        " s:[o], s:o, s:o, s:[{s:I}]}",
        "asset", "version", "2.0", "generator", "sketchface", "scene", 0, "scenes", "nodes", 0,
        "nodes", "mesh", 0, "scale", 0.01, 0.01, 0.01, "name", c->name, "meshes",
        "primitives", "attributes", "POSITION", 0, "NORMAL", 1, "indices", 2, "material", 0,
        "mode", SF_GL_TRIANGLES, "targets", targets, "extras", "targetNames", names,
        "sketchface", "basis", tag, "blocks", blocks, "materials", sf_glb_material(),
        "accessors", acc, "bufferViews", views, "buffers", "byteLength",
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

/* The BIN chunk's length: what basis_json lays out. */
static size_t bin_length(const writer *w)
{
    const sf_model *m = w->m;
    size_t nv = (size_t)m->character.n_vertices;
    size_t len = 24 * nv + 12 * (size_t)sf_glb_fan_triangles(&m->character);
    for (int r = 0; r < m->regions.n; r++)
        len += 4 * (size_t)w->rings[r].n;
    for (int t = 0; t < m->morph.n_targets; t++) {
        const ring *g = target_ring(w, t);
        len += 24 * (g ? (size_t)g->n : nv);
    }
    return len;
}

/* The BIN chunk's bytes, in the order basis_json lays them out; each
 * target's bounds into w->bounds on the way. */
static void write_bin(writer *w, unsigned char *p)
{
    const sf_model *m = w->m;
    const sf_character *c = &m->character;
    size_t nv3 = 3 * (size_t)c->n_vertices;
    for (size_t i = 0; i < nv3; i++)
        p = sf_glb_put_float(p, (float)m->neutral[i]);
    sf_glb_vertex_normals(c, m->neutral, w->n0);
    p = put_dense(p, w->n0, nv3);
    p = sf_glb_put_fan_indices(p, c);
    for (int r = 0; r < m->regions.n; r++)
        for (int i = 0; i < w->rings[r].n; i++)
            p = sf_glb_put32(p, (uint32_t)w->rings[r].v[i]);
    for (int t = 0; t < m->morph.n_targets; t++) {
        const ring *g = target_ring(w, t);
        sf_morph_target(m, t, w->disp);
        float *lo = w->bounds[t][0], *hi = w->bounds[t][1];
        for (int j = 0; j < 3; j++) /* a region's target is 0 off its ring */
            lo[j] = g ? 0.0f : INFINITY, hi[j] = g ? 0.0f : -INFINITY;
        for (size_t i = 0; i < nv3; i++) {
            w->pos[i] = m->neutral[i] + w->disp[i];
            lo[i % 3] = fminf(lo[i % 3], w->disp[i]);
            hi[i % 3] = fmaxf(hi[i % 3], w->disp[i]);
        }
        sf_glb_vertex_normals(c, w->pos, w->n1);
        for (size_t i = 0; i < nv3; i++)
            w->n1[i] -= w->n0[i];
        p = g ? put_ring(p, w->disp, g) : put_dense(p, w->disp, nv3);
        p = g ? put_ring(p, w->n1, g) : put_dense(p, w->n1, nv3);
    }
}

/* The compressed variant (EXT_meshopt_compression with KHR_mesh_quantization):
 * each target's positions and normal deltas (one influence drives both) as
 * normalized int16 of value / s_t, s_t the largest of either
 * (extras.sketchface.targetScales: a weight w_t drives the target as
 * w_t·s_t), within s_t / 65534 of the plain file; the neutral and its
 * normals at full float precision; then every view through meshopt's
 * vertex codec. */

typedef struct packer {
    unsigned char *data; /* the BIN chunk: the codec's bytes */
    size_t len, cap;
    size_t fallback;     /* the uncompressed layout's length (the fallback buffer) */
} packer;

/* View v's new contents (count elements of stride bytes) encoded into pk. */
static int pack_view(packer *pk, json_t *v, const void *src, size_t count, int stride,
                     const char *filter)
{
    size_t bound = meshopt_encodeVertexBufferBound(count, stride) + 4;
    if (pk->len + bound > pk->cap) {
        size_t cap = (pk->len + bound) * 2;
        unsigned char *grown = realloc(pk->data, cap);
        if (!grown)
            return -1;
        pk->data = grown, pk->cap = cap;
    }
    while (pk->len % 4) /* padding to the next view: zeros, not heap bytes */
        pk->data[pk->len++] = 0;
    size_t got = meshopt_encodeVertexBuffer(pk->data + pk->len, pk->cap - pk->len, src, count, stride);
    json_t *ext = json_pack("{s:i, s:I, s:I, s:i, s:I, s:s}", "buffer", 0, "byteOffset",
                            (json_int_t)pk->len, "byteLength", (json_int_t)got, "byteStride",
                            stride, "count", (json_int_t)count, "mode", "ATTRIBUTES");
    if (filter)
        json_object_set_new(ext, "filter", json_string(filter));
    json_object_set_new(v, "buffer", json_integer(1));
    json_object_set_new(v, "byteOffset", json_integer((json_int_t)pk->fallback));
    json_object_set_new(v, "byteLength", json_integer((json_int_t)(count * stride)));
    if (stride != 4 || filter)
        json_object_set_new(v, "byteStride", json_integer(stride));
    json_object_set_new(v, "extensions", json_pack("{s:o}", "EXT_meshopt_compression", ext));
    pk->len += got;
    pk->fallback += (count * stride + 3) & ~(size_t)3;
    return 0;
}

static sf_code meshopt_views(writer *w, json_t *root, const unsigned char *bin, size_t bin_len,
                             unsigned char **out, size_t *out_len, sf_error *err)
{
    (void)bin_len;
    const sf_model *m = w->m;
    json_t *views = json_object_get(root, "bufferViews"), *acc = json_object_get(root, "accessors");
    size_t n = json_array_size(views), biggest = 0;
    int first_target_view = 3 + m->regions.n;
    for (size_t i = 0; i < n; i++) {
        size_t l = (size_t)json_integer_value(json_object_get(json_array_get(views, i), "byteLength"));
        biggest = l > biggest ? l : biggest;
    }
    packer pk = {0};
    json_t *scales = json_array();
    unsigned char *tmp = malloc(biggest * 2 + 16);
    float *f = malloc(biggest + 16);
    sf_code rc = tmp && f ? SF_OK : sf_fail(err, SF_ERR_NOMEM, "basis glTF: out of memory");
    double scale = 1.0;
    for (size_t i = 0; rc == SF_OK && i < n; i++) {
        json_t *v = json_array_get(views, i);
        size_t off = (size_t)json_integer_value(json_object_get(v, "byteOffset"));
        size_t l = (size_t)json_integer_value(json_object_get(v, "byteLength"));
        const unsigned char *src = bin + off;
        int ok;
        if (!w->view_float[i]) { /* indices */
            ok = pack_view(&pk, v, src, l / 4, 4, NULL);
        } else if ((int)i < first_target_view) { /* the neutral, its normals: as they are */
            ok = pack_view(&pk, v, src, l / 12, 12, NULL);
        } else { /* a target's positions, then its normal deltas, on one scale */
            int is_pos = (i - first_target_view) % 2 == 0, t = (int)(i - first_target_view) / 2;
            size_t count = l / 12;
            if (is_pos) { /* the scale covers both views: s = the largest of either */
                const unsigned char *nsrc =
                    bin + (size_t)json_integer_value(json_object_get(json_array_get(views, i + 1), "byteOffset"));
                double big = 0.0;
                for (size_t k = 0; k < 3 * count; k++) {
                    float a, b;
                    memcpy(&a, src + 4 * k, 4);
                    memcpy(&b, nsrc + 4 * k, 4);
                    big = fmax(big, fmax(fabs(a), fabs(b)));
                }
                scale = big > 0.0 ? big : 1.0;
                json_array_append_new(scales, json_real(scale));
            }
            memcpy(f, src, l); /* little-endian hosts: the BIN's floats as they are */
            /* A vertex attribute's elements are padded to 8 bytes (glTF's 4-byte
             * alignment); a sparse accessor's values are packed (6 bytes), which
             * the codec takes as 4-byte elements. */
            int sparse = target_ring(w, t) != NULL, per = sparse ? 3 : 4;
            int16_t *q = (int16_t *)tmp;
            int lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
            memset(tmp, 0, count * 8 + 4);
            for (size_t k = 0; k < count; k++)
                for (int j = 0; j < 3; j++) {
                    long x = lround(f[3 * k + j] / scale * 32767.0);
                    x = x > 32767 ? 32767 : x < -32767 ? -32767 : x;
                    q[per * k + j] = (int16_t)x;
                    lo[j] = x < lo[j] ? (int)x : lo[j];
                    hi[j] = x > hi[j] ? (int)x : hi[j];
                }
            ok = sparse ? pack_view(&pk, v, q, (count * 6 + 3) / 4, 4, NULL)
                        : pack_view(&pk, v, q, count, 8, NULL);
            json_t *a = json_array_get(acc, 3 + 2 * t + !is_pos);
            json_object_set_new(a, "componentType", json_integer(5122)); /* SHORT */
            json_object_set_new(a, "normalized", json_true());
            if (is_pos) {
                json_object_set_new(a, "min", json_pack("[i,i,i]", lo[0], lo[1], lo[2]));
                json_object_set_new(a, "max", json_pack("[i,i,i]", hi[0], hi[1], hi[2]));
            }
        }
        if (ok != 0)
            rc = sf_fail(err, SF_ERR_NOMEM, "basis glTF: out of memory");
    }
    free(tmp), free(f);
    if (rc != SF_OK) {
        free(pk.data);
        json_decref(scales);
        return rc;
    }
    json_t *extras = json_object_get(json_object_get(json_array_get(json_object_get(root, "meshes"), 0),
                                                     "extras"), "sketchface");
    json_object_set_new(extras, "targetScales", scales);
    json_object_set_new(root, "buffers",
                        json_pack("[{s:I}, {s:I, s:{s:{s:b}}}]", "byteLength", (json_int_t)pk.len,
                                  "byteLength", (json_int_t)pk.fallback, "extensions",
                                  "EXT_meshopt_compression", "fallback", 1));
    json_object_set_new(root, "extensionsUsed",
                        json_pack("[s, s]", "EXT_meshopt_compression", "KHR_mesh_quantization"));
    json_object_set_new(root, "extensionsRequired",
                        json_pack("[s, s]", "EXT_meshopt_compression", "KHR_mesh_quantization"));
    *out = pk.data;
    *out_len = pk.len;
    return SF_OK;
}

sf_code sf_basis_glb_write(const sf_model *m, int compress, sf_gltf_buf *out, sf_error *err)
{
    const sf_character *c = &m->character;
    size_t nv3 = 3 * (size_t)c->n_vertices;
    out->len = 0;
    writer w = {.m = m};
    size_t max_views = (size_t)m->morph.n_targets * 2 + m->regions.n + 8;
    w.view_stride = calloc(max_views, 1);
    w.view_float = calloc(max_views, 1);
    w.rings = calloc(m->regions.n + 1, sizeof *w.rings);
    w.disp = malloc(sizeof *w.disp * nv3);
    w.pos = malloc(sizeof *w.pos * nv3);
    w.n0 = malloc(sizeof *w.n0 * nv3);
    w.n1 = malloc(sizeof *w.n1 * nv3);
    w.bounds = malloc(sizeof *w.bounds * ((size_t)m->morph.n_targets + 1));
    if (!w.view_stride || !w.view_float || !w.rings || !w.disp || !w.pos || !w.n0 || !w.n1 ||
        !w.bounds) {
        writer_free(&w);
        return sf_fail(err, SF_ERR_NOMEM, "basis glTF: out of memory");
    }
    for (int r = 0; r < m->regions.n; r++)
        if (region_ring(c, &m->regions.r[r], &w.rings[r]) != 0) {
            writer_free(&w);
            return sf_fail(err, SF_ERR_NOMEM, "basis glTF: out of memory");
        }
    size_t bin_len = bin_length(&w), laid_out = 0;
    unsigned char *bin = malloc(bin_len + 1), *packed = NULL;
    json_t *root = NULL;
    if (bin) {
        write_bin(&w, bin);
        root = basis_json(&w, &laid_out);
    }
    sf_code rc = !root ? sf_fail(err, SF_ERR_NOMEM, "basis glTF: out of memory")
                 : laid_out != bin_len
                     ? sf_fail(err, SF_ERR_INVALID, "basis glTF: %zu bytes laid out, %zu written",
                               laid_out, bin_len)
                     : SF_OK;
    size_t packed_len = 0;
    if (rc == SF_OK && compress)
        rc = meshopt_views(&w, root, bin, bin_len, &packed, &packed_len, err);
    char *json = rc == SF_OK ? json_dumps(root, JSON_COMPACT) : NULL;
    json_decref(root);
    const unsigned char *chunk = packed ? packed : bin;
    size_t chunk_len = packed ? packed_len : bin_len;
    unsigned char *p = json ? sf_glb_layout(out, json, strlen(json), chunk_len, "basis glTF", err)
                            : NULL;
    if (p)
        memcpy(p, chunk, chunk_len);
    else if (rc == SF_OK)
        rc = err && err->code ? err->code : sf_fail(err, SF_ERR_NOMEM, "basis glTF: out of memory");
    free(json), free(bin), free(packed);
    writer_free(&w);
    return rc;
}
