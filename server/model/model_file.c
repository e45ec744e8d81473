#include "model_file.h"

#include "file_io.h"

#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <zlib.h>

#include "file_io.h"

#define MAGIC "SKFMODEL"
#define HEADER_BYTES 24
#define BOM 0x01020304u
#define MAX_COUNT (1 << 26) /* sanity bound on any stored count */

/* ---- writer: a growing little-endian buffer ---- */

typedef struct writer {
    unsigned char *buf;
    size_t len, cap;
    int failed;
} writer;

static void put_bytes(writer *w, const void *p, size_t n)
{
    if (w->failed)
        return;
    if (w->len + n > w->cap) {
        size_t cap = w->cap ? w->cap : 1 << 16;
        while (cap < w->len + n)
            cap *= 2;
        unsigned char *nb = realloc(w->buf, cap);
        if (!nb) {
            w->failed = 1;
            return;
        }
        w->buf = nb;
        w->cap = cap;
    }
    memcpy(w->buf + w->len, p, n);
    w->len += n;
}

static void put_u32(writer *w, uint32_t v)
{
    unsigned char b[4] = {v, v >> 8, v >> 16, v >> 24};
    put_bytes(w, b, 4);
}

static void put_u64(writer *w, uint64_t v)
{
    put_u32(w, (uint32_t)v);
    put_u32(w, (uint32_t)(v >> 32));
}

static void put_i32(writer *w, int v) { put_u32(w, (uint32_t)v); }

static void put_f64(writer *w, double v)
{
    uint64_t u;
    memcpy(&u, &v, sizeof u);
    put_u64(w, u);
}

static void put_f64s(writer *w, const double *v, size_t n)
{
    for (size_t i = 0; i < n; i++)
        put_f64(w, v[i]);
}

static void put_i32s(writer *w, const int *v, size_t n)
{
    for (size_t i = 0; i < n; i++)
        put_i32(w, v[i]);
}

static void put_str(writer *w, const char *s, size_t field)
{
    char buf[256] = {0};
    snprintf(buf, sizeof buf, "%s", s);
    put_bytes(w, buf, field);
}

/* ---- reader: bounds-checked cursor; the first failure sticks ---- */

typedef struct reader {
    const unsigned char *p, *end;
    const char *what; /* first field that failed, for the message */
} reader;

static int take(reader *r, size_t n, const char *what, const unsigned char **out)
{
    if (r->what || (size_t)(r->end - r->p) < n) {
        if (!r->what)
            r->what = what;
        return 0;
    }
    *out = r->p;
    r->p += n;
    return 1;
}

static uint32_t get_u32(reader *r, const char *what)
{
    const unsigned char *b;
    if (!take(r, 4, what, &b))
        return 0;
    return (uint32_t)b[0] | (uint32_t)b[1] << 8 | (uint32_t)b[2] << 16 |
           (uint32_t)b[3] << 24;
}

static uint64_t get_u64(reader *r, const char *what)
{
    uint64_t lo = get_u32(r, what);
    return lo | (uint64_t)get_u32(r, what) << 32;
}

/* A count in [lo, hi]; anything else marks the reader failed. */
static int get_count(reader *r, int lo, int hi, const char *what)
{
    uint32_t v = get_u32(r, what);
    if (!r->what && ((int64_t)v < lo || (int64_t)v > hi))
        r->what = what;
    return r->what ? lo : (int)v;
}

static int get_i32(reader *r, const char *what) { return (int)get_u32(r, what); }

static double get_f64(reader *r, const char *what)
{
    uint64_t u = get_u64(r, what);
    double v;
    memcpy(&v, &u, sizeof v);
    if (!r->what && !isfinite(v))
        r->what = what;
    return r->what ? 0.0 : v;
}

static void *alloc_array(reader *r, size_t n, size_t elem, const char *what)
{
    if (r->what)
        return NULL;
    /* Never allocate more than the bytes left could fill. */
    if (n > (size_t)(r->end - r->p) / (elem < 4 ? elem : 4) + 1) {
        r->what = what;
        return NULL;
    }
    void *p = calloc(n ? n : 1, elem);
    if (!p)
        r->what = what;
    return p;
}

static double *get_f64s(reader *r, size_t n, const char *what)
{
    double *v = alloc_array(r, n, sizeof *v, what);
    for (size_t i = 0; v && i < n; i++)
        v[i] = get_f64(r, what);
    return v;
}

static int *get_i32s(reader *r, size_t n, const char *what)
{
    int *v = alloc_array(r, n, sizeof *v, what);
    for (size_t i = 0; v && i < n; i++)
        v[i] = get_i32(r, what);
    return v;
}

static void get_str(reader *r, char *dst, size_t field, const char *what)
{
    const unsigned char *b;
    dst[0] = '\0';
    if (!take(r, field, what, &b))
        return;
    if (!memchr(b, '\0', field)) {
        r->what = what;
        return;
    }
    memcpy(dst, b, field);
}

/* ---- the model's fields, in file order ---- */

static void put_ppca(writer *w, const sf_ppca *p)
{
    put_i32(w, p->d);
    put_i32(w, p->q);
    put_f64s(w, p->mean, p->d);
    put_f64s(w, p->W, (size_t)p->d * p->q);
    put_f64(w, p->sigma2);
}

static void get_ppca(reader *r, sf_ppca *p, int d, const char *what)
{
    memset(p, 0, sizeof *p);
    int dd = get_count(r, d, d, what);
    int q = get_count(r, 1, dd, what);
    if (r->what)
        return;
    p->d = dd;
    p->q = q;
    p->mean = get_f64s(r, dd, what);
    p->W = get_f64s(r, (size_t)dd * q, what);
    p->sigma2 = get_f64(r, what);
    if (!r->what && !(p->sigma2 > 0.0))
        r->what = what;
}

static void put_gmm(writer *w, const sf_gmm *g)
{
    put_i32(w, g->k);
    put_i32(w, g->d);
    put_f64s(w, g->weights, g->k);
    put_f64s(w, g->means, (size_t)g->k * g->d);
    put_f64s(w, g->covs, (size_t)g->k * g->d * g->d);
}

static void get_gmm(reader *r, sf_gmm *g, int d, int max_k, const char *what)
{
    memset(g, 0, sizeof *g);
    int k = get_count(r, 1, max_k, what);
    int dd = get_count(r, d, d, what);
    size_t need = (size_t)k * dd * (dd + 1) + (size_t)k; /* doubles to read */
    if (!r->what && need > (size_t)(r->end - r->p) / 8)
        r->what = what;
    if (r->what || sf_gmm_alloc(g, k, dd, NULL) != SF_OK) {
        if (!r->what)
            r->what = what;
        return;
    }
    for (int i = 0; i < k; i++)
        g->weights[i] = get_f64(r, what);
    for (size_t i = 0; i < (size_t)k * dd; i++)
        g->means[i] = get_f64(r, what);
    for (size_t i = 0; i < (size_t)k * dd * dd; i++)
        g->covs[i] = get_f64(r, what);
}

static void put_model(writer *w, const sf_model *m)
{
    const sf_character *c = &m->character;
    int corners = c->face_start[c->n_faces];
    put_str(w, c->name, SF_NAME_LEN);
    put_i32(w, c->n_vertices);
    put_i32(w, c->n_faces);
    put_i32(w, corners);
    put_i32(w, c->n_poses);
    put_i32(w, c->n_features);
    put_i32(w, c->n_groups);
    for (int p = 0; p < c->n_poses; p++)
        put_str(w, c->pose_names[p], SF_NAME_LEN);
    put_i32s(w, c->face_start, (size_t)c->n_faces + 1);
    put_i32s(w, c->face_vertices, corners);
    for (int f = 0; f < c->n_features; f++) {
        const sf_feature *ft = &c->features[f];
        put_str(w, ft->id, SF_ID_LEN);
        put_str(w, ft->name, SF_NAME_LEN);
        put_i32(w, ft->group);
        put_i32(w, ft->vertex);
        put_i32(w, ft->sketchable);
        put_i32(w, ft->boundary);
        put_i32(w, ft->order);
    }
    for (int g = 0; g < c->n_groups; g++) {
        const sf_feature_group *gr = &c->groups[g];
        put_str(w, gr->name, SF_NAME_LEN);
        put_i32(w, gr->first);
        put_i32(w, gr->count);
        put_i32(w, gr->closed);
        put_i32(w, gr->sketchable);
    }
    /* Version 2: each group's contour (0 vertices where it has none). */
    for (int g = 0; g < c->n_groups; g++) {
        put_i32(w, c->groups[g].contour_n);
        put_i32s(w, c->groups[g].contour, (size_t)c->groups[g].contour_n);
    }
    /* Version 3: the texture coordinates, where the character has them. */
    put_i32(w, c->uvs != NULL);
    for (size_t i = 0; c->uvs && i < 2 * (size_t)c->n_vertices; i++)
        put_f64(w, c->uvs[i]);
    /* Version 4: the rig's weight ranges, where the character has them. */
    put_i32(w, c->target_range != NULL);
    if (c->target_range)
        put_f64s(w, c->target_range, 2 * (size_t)c->n_poses);
    put_f64s(w, m->neutral, 3 * (size_t)c->n_vertices);
    put_f64s(w, m->fp_poses, (size_t)c->n_poses * 3 * c->n_features);
    put_i32(w, m->n_sketchable);
    put_i32s(w, m->sketchable, m->n_sketchable);
    /* Training record. */
    const sf_train_opts *o = &m->opts;
    put_i32(w, o->fp_k);
    put_i32(w, o->fp_q);
    put_i32(w, o->dual.q_fp);
    put_i32(w, o->dual.q_mesh);
    put_i32(w, o->dual.k_map);
    put_i32(w, o->emission_max_iter);
    put_u64(w, o->seed);
    put_f64(w, o->emission_var_floor);
    put_f64(w, m->fp_log_lik);
    put_f64(w, m->emission_log_lik);
    put_i32(w, m->fp_iterations);
    put_i32(w, m->emission_iterations);
    put_f64(w, m->train_seconds);
    /* The models. */
    put_i32(w, m->fp_model.k);
    put_f64s(w, m->fp_model.weights, m->fp_model.k);
    for (int i = 0; i < m->fp_model.k; i++)
        put_ppca(w, &m->fp_model.comp[i]);
    put_gmm(w, &m->emission);
    put_ppca(w, &m->dual.fp);
    put_ppca(w, &m->dual.mesh);
    put_gmm(w, &m->dual.map);
}

/* Structural checks that bounds-checking alone does not give: everything
 * the character loader guarantees must hold again, since a file can be
 * edited and re-checksummed. Differences are taken in 64 bits. */
static const char *check_model(const sf_model *m)
{
    const sf_character *c = &m->character;
    int corners = c->face_start[c->n_faces];
    if (c->face_start[0] != 0)
        return "face offsets";
    for (int f = 0; f < c->n_faces; f++)
        if ((int64_t)c->face_start[f + 1] - c->face_start[f] < 3 ||
            c->face_start[f + 1] > corners)
            return "face offsets";
    for (int i = 0; i < corners; i++)
        if (c->face_vertices[i] < 0 || c->face_vertices[i] >= c->n_vertices)
            return "face vertex index";
    for (int g = 0, next = 0; g < c->n_groups; g++) {
        const sf_feature_group *gr = &c->groups[g];
        if (gr->first != next || gr->count < 1 || gr->count > c->n_features - gr->first ||
            (gr->closed & ~1) || (gr->sketchable & ~1) || (gr->sketchable && gr->count < 2))
            return "feature groups";
        next += gr->count;
        if (g == c->n_groups - 1 && next != c->n_features)
            return "feature groups";
    }
    int n_sketchable = 0;
    for (int f = 0; f < c->n_features; f++) {
        const sf_feature *ft = &c->features[f];
        if (ft->vertex < 0 || ft->vertex >= c->n_vertices || ft->group < 0 ||
            ft->group >= c->n_groups || (ft->sketchable & ~1) || (ft->boundary & ~1))
            return "feature table";
        const sf_feature_group *gr = &c->groups[ft->group];
        /* In its group's rows, at its place on the path, sketchable as the group is. */
        if (f < gr->first || f >= gr->first + gr->count || ft->order != f - gr->first ||
            ft->sketchable != gr->sketchable)
            return "feature table";
        n_sketchable += ft->sketchable;
    }
    /* Each stored contour as the character loader checks it (the groups and
     * the FP table it runs through are checked above). */
    for (int g = 0; g < c->n_groups; g++)
        if (c->groups[g].contour_n > 0 &&
            !sf_contour_valid(c, g, c->groups[g].contour, c->groups[g].contour_n, NULL, 0))
            return "contours";
    /* The sketchable list: every sketchable FP once, in table order. */
    if (m->n_sketchable != n_sketchable)
        return "sketchable count";
    for (int s = 0; s < m->n_sketchable; s++)
        if (m->sketchable[s] < 0 || m->sketchable[s] >= c->n_features ||
            !c->features[m->sketchable[s]].sketchable || (s > 0 && m->sketchable[s] <= m->sketchable[s - 1]))
            return "sketchable index";
    if (m->dual.map.d != m->dual.fp.q + m->dual.mesh.q)
        return "dual PPCA map dimension";
    for (int i = 0; i < m->fp_model.k; i++)
        if (m->fp_model.comp[i].q != m->fp_model.comp[0].q)
            return "FP model components";
    return NULL;
}

static const char *get_model(reader *r, uint32_t version, sf_model *m)
{
    sf_character *c = &m->character;
    get_str(r, c->name, SF_NAME_LEN, "character name");
    c->n_vertices = get_count(r, 1, MAX_COUNT, "vertex count");
    c->n_faces = get_count(r, 1, MAX_COUNT, "face count");
    int corners = get_count(r, 3, MAX_COUNT, "corner count");
    c->n_poses = get_count(r, 2, 1 << 16, "pose count");
    c->n_features = get_count(r, 1, 1 << 12, "feature count");
    c->n_groups = get_count(r, 1, c->n_features, "group count");
    if (r->what)
        return r->what;
    c->pose_names = alloc_array(r, c->n_poses, sizeof *c->pose_names, "pose names");
    for (int p = 0; c->pose_names && p < c->n_poses; p++)
        get_str(r, c->pose_names[p], SF_NAME_LEN, "pose names");
    c->face_start = get_i32s(r, (size_t)c->n_faces + 1, "face offsets");
    c->face_vertices = get_i32s(r, corners, "face vertices");
    if (c->face_start && c->face_start[c->n_faces] != corners && !r->what)
        r->what = "face offsets";
    c->features = alloc_array(r, c->n_features, sizeof *c->features, "feature table");
    for (int f = 0; c->features && f < c->n_features; f++) {
        sf_feature *ft = &c->features[f];
        get_str(r, ft->id, SF_ID_LEN, "feature table");
        get_str(r, ft->name, SF_NAME_LEN, "feature table");
        ft->group = get_i32(r, "feature table");
        ft->vertex = get_i32(r, "feature table");
        ft->sketchable = get_i32(r, "feature table");
        ft->boundary = get_i32(r, "feature table");
        ft->order = get_i32(r, "feature table");
    }
    c->groups = alloc_array(r, c->n_groups, sizeof *c->groups, "feature groups");
    for (int g = 0; c->groups && g < c->n_groups; g++) {
        sf_feature_group *gr = &c->groups[g];
        get_str(r, gr->name, SF_NAME_LEN, "feature groups");
        gr->first = get_i32(r, "feature groups");
        gr->count = get_i32(r, "feature groups");
        gr->closed = get_i32(r, "feature groups");
        gr->sketchable = get_i32(r, "feature groups");
    }
    for (int g = 0; c->groups && g < c->n_groups; g++) {
        sf_feature_group *gr = &c->groups[g];
        gr->contour_n = get_count(r, 0, MAX_COUNT, "contours");
        if (gr->contour_n > 0)
            gr->contour = get_i32s(r, (size_t)gr->contour_n, "contours");
        if (!gr->contour)
            gr->contour_n = 0; /* none, or the reader failed */
    }
    if (version >= 3 && get_count(r, 0, 1, "texture coordinates flag") == 1) {
        c->uvs = alloc_array(r, 2 * (size_t)c->n_vertices, sizeof *c->uvs, "texture coordinates");
        for (size_t i = 0; c->uvs && i < 2 * (size_t)c->n_vertices; i++) {
            double x = get_f64(r, "texture coordinates");
            if (!isfinite(x) && !r->what)
                r->what = "texture coordinates";
            c->uvs[i] = (float)x;
        }
    }
    if (version >= 4 && get_count(r, 0, 1, "weight ranges flag") == 1) {
        c->target_range = get_f64s(r, 2 * (size_t)c->n_poses, "weight ranges");
        for (int p = 1; c->target_range && p < c->n_poses; p++)
            if (!(c->target_range[2 * p] < c->target_range[2 * p + 1]) && !r->what)
                r->what = "weight ranges";
    }
    int F3 = 3 * c->n_features;
    m->neutral = get_f64s(r, 3 * (size_t)c->n_vertices, "neutral mesh");
    m->fp_poses = get_f64s(r, (size_t)c->n_poses * F3, "training FPs");
    m->n_sketchable = get_count(r, 1, c->n_features, "sketchable count");
    m->sketchable = get_i32s(r, m->n_sketchable, "sketchable FPs");
    sf_train_opts *o = &m->opts;
    sf_train_opts_default(o);
    o->fp_k = get_count(r, 1, c->n_poses, "training options");
    o->fp_q = get_count(r, 1, F3, "training options");
    o->dual.q_fp = get_count(r, 1, F3, "training options");
    o->dual.q_mesh = get_count(r, 1, 3 * c->n_vertices, "training options");
    o->dual.k_map = get_count(r, 1, c->n_poses, "training options");
    o->emission_max_iter = get_count(r, 0, 1 << 30, "training options");
    o->seed = get_u64(r, "training options");
    o->emission_var_floor = get_f64(r, "training options");
    m->fp_log_lik = get_f64(r, "training record");
    m->emission_log_lik = get_f64(r, "training record");
    m->fp_iterations = get_i32(r, "training record");
    m->emission_iterations = get_i32(r, "training record");
    m->train_seconds = get_f64(r, "training record");
    if (r->what)
        return r->what;

    int k = get_count(r, 1, c->n_poses, "FP model");
    if (r->what)
        return r->what;
    m->fp_model.k = k;
    m->fp_model.d = F3;
    m->fp_model.weights = get_f64s(r, k, "FP model");
    m->fp_model.comp = alloc_array(r, k, sizeof *m->fp_model.comp, "FP model");
    for (int i = 0; m->fp_model.comp && i < k; i++)
        get_ppca(r, &m->fp_model.comp[i], F3, "FP model");
    if (r->what)
        return r->what;
    m->fp_model.q = m->fp_model.comp[0].q;
    get_gmm(r, &m->emission, 3, m->n_sketchable, "emission GMM");
    get_ppca(r, &m->dual.fp, F3, "dual PPCA (FP space)");
    get_ppca(r, &m->dual.mesh, 3 * c->n_vertices, "dual PPCA (mesh space)");
    if (r->what)
        return r->what;
    get_gmm(r, &m->dual.map, m->dual.fp.q + m->dual.mesh.q, c->n_poses,
            "dual PPCA map");
    if (r->what)
        return r->what;
    if (m->emission.k != m->n_sketchable)
        return "emission GMM";
    if (r->p != r->end)
        return "trailing bytes";
    return check_model(m);
}

sf_code sf_model_encode(const sf_model *m, unsigned char **data, size_t *size,
                        sf_error *err)
{
    writer w = {0};
    put_bytes(&w, MAGIC, 8);
    put_u32(&w, SF_MODEL_FILE_VERSION);
    put_u32(&w, BOM);
    put_u64(&w, 0); /* payload length, patched below */
    put_model(&w, m);
    if (w.failed) {
        free(w.buf);
        return sf_fail(err, SF_ERR_NOMEM, "model file: out of memory");
    }
    uint64_t payload = w.len - HEADER_BYTES;
    for (int i = 0; i < 8; i++)
        w.buf[16 + i] = (unsigned char)(payload >> (8 * i));
    uint32_t crc = (uint32_t)crc32_z(0L, w.buf, w.len);
    put_u32(&w, crc);
    if (w.failed) {
        free(w.buf);
        return sf_fail(err, SF_ERR_NOMEM, "model file: out of memory");
    }
    *data = w.buf;
    *size = w.len;
    return SF_OK;
}

sf_code sf_model_decode(const unsigned char *data, size_t size, sf_model *m,
                        sf_error *err)
{
    memset(m, 0, sizeof *m);
    if (size < HEADER_BYTES + 4 || memcmp(data, MAGIC, 8) != 0)
        return sf_fail(err, SF_ERR_CORRUPT, "not a sketchface model file (bad magic)");
    reader h = {data + 8, data + HEADER_BYTES, NULL};
    uint32_t version = get_u32(&h, "version");
    uint32_t bom = get_u32(&h, "byte order");
    uint64_t payload = get_u64(&h, "length");
    if (bom != BOM)
        return sf_fail(err, SF_ERR_CORRUPT, "model file: byte-order mark 0x%08x, expected 0x%08x",
                       bom, BOM);
    if (version < SF_MODEL_FILE_OLDEST || version > SF_MODEL_FILE_VERSION)
        return sf_fail(err, SF_ERR_CORRUPT,
                       "model file: format version %u, this build reads versions %u to %u "
                       "(re-train)", version, SF_MODEL_FILE_OLDEST, SF_MODEL_FILE_VERSION);
    if (payload != size - HEADER_BYTES - 4)
        return sf_fail(err, SF_ERR_CORRUPT,
                       "model file: truncated or padded (header says %llu payload bytes, file has %zu)",
                       (unsigned long long)payload, size - HEADER_BYTES - 4);
    reader t = {data + size - 4, data + size, NULL};
    uint32_t stored = get_u32(&t, "checksum");
    uint32_t crc = (uint32_t)crc32_z(0L, data, size - 4);
    if (crc != stored)
        return sf_fail(err, SF_ERR_CORRUPT,
                       "model file: checksum mismatch (stored 0x%08x, computed 0x%08x)",
                       stored, crc);
    reader r = {data + HEADER_BYTES, data + size - 4, NULL};
    const char *bad = get_model(&r, version, m);
    if (bad) {
        sf_model_free(m);
        return sf_fail(err, SF_ERR_CORRUPT, "model file: bad or inconsistent %s", bad);
    }
    sf_code rc = sf_model_prepare(m, err);
    if (rc != SF_OK) {
        char why[sizeof err->message];
        snprintf(why, sizeof why, "%s", err ? err->message : "");
        sf_model_free(m);
        /* Out of memory is not the file's fault; anything else is. */
        return sf_fail(err, rc == SF_ERR_NOMEM ? rc : SF_ERR_CORRUPT, "model file: %s", why);
    }
    return SF_OK;
}

sf_code sf_model_save(const sf_model *m, const char *path, size_t *bytes,
                      sf_error *err)
{
    unsigned char *data;
    size_t size;
    sf_code rc = sf_model_encode(m, &data, &size, err);
    if (rc != SF_OK)
        return rc;
    rc = sf_file_write_atomic(path, data, size, err);
    free(data);
    if (rc != SF_OK)
        return rc;
    if (bytes)
        *bytes = size;
    return SF_OK;
}

sf_code sf_model_load(const char *path, sf_model *m, sf_error *err)
{
    memset(m, 0, sizeof *m);
    FILE *f = fopen(path, "rb");
    if (!f)
        return sf_fail(err, SF_ERR_IO, "%s: cannot open: %s", path, strerror(errno));
    unsigned char *data = NULL;
    size_t len = 0, cap = 0;
    for (;;) {
        if (len == cap) {
            cap = cap ? 2 * cap : 1 << 20;
            unsigned char *nd = realloc(data, cap);
            if (!nd) {
                free(data);
                fclose(f);
                return sf_fail(err, SF_ERR_NOMEM, "%s: out of memory", path);
            }
            data = nd;
        }
        size_t got = fread(data + len, 1, cap - len, f);
        len += got;
        if (got == 0)
            break;
    }
    int bad = ferror(f);
    fclose(f);
    if (bad) {
        free(data);
        return sf_fail(err, SF_ERR_IO, "%s: read error", path);
    }
    sf_code rc = sf_model_decode(data, len, m, err);
    free(data);
    if (rc != SF_OK && err) {
        char why[sizeof err->message];
        snprintf(why, sizeof why, "%s", err->message);
        sf_fail(err, rc, "%s: %s", path, why);
    }
    return rc;
}
