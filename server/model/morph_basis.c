#include "morph_basis.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <zlib.h>

#include "linalg.h"
#include "model.h"
#include "model_file.h"

void sf_morph_basis_free(sf_morph_basis *b)
{
    free(b->blocks);
    free(b->v);
    memset(b, 0, sizeof *b);
}

/* Region r's directions: the eigenvectors of (w_r ⊙ D)ᵀ(w_r ⊙ D) (its right
 * singular vectors) whose singular value is above the cut, appended to *v
 * as n_ex values each; their count. The Gram matrix is summed in a fixed
 * order and each vector's largest entry made positive, so that every
 * server with this model derives the same basis, bit for bit, whatever its
 * BLAS threads (a threaded SVD is not). */
static int region_directions(const sf_regions *rs, int r, double **v, int have, sf_error *err)
{
    const sf_region *g = &rs->r[r];
    int n = rs->n_ex;
    double *G = calloc((size_t)n * n, sizeof *G), *lambda = malloc(sizeof *lambda * n);
    int k = -1;
    if (!G || !lambda) {
        sf_fail(err, SF_ERR_NOMEM, "morph basis: out of memory");
        goto done;
    }
    for (int i = 0; i < g->n_support; i++) {
        double w2 = (double)g->weight[i] * g->weight[i];
        for (int c = 0; c < 3; c++) {
            const float *row = rs->D + (size_t)(3 * g->support[i] + c) * rs->ld;
            for (int a = 0; a < n; a++) {
                double ra = w2 * row[a];
                for (int b = a; b < n; b++)
                    G[(size_t)a * n + b] += ra * row[b];
            }
        }
    }
    for (int a = 0; a < n; a++)
        for (int b = 0; b < a; b++)
            G[(size_t)a * n + b] = G[(size_t)b * n + a];
    if (la_sym_eig_desc(n, G, lambda) != 0) {
        sf_fail(err, SF_ERR_NUMERIC, "morph basis: the eigenvectors of region %s failed", g->name);
        goto done;
    }
    for (k = 0; k < n && lambda[k] > SF_MORPH_CUT_CM * SF_MORPH_CUT_CM; k++)
        ;
    double *grown = realloc(*v, sizeof *grown * ((size_t)(have + k) * n + 1));
    if (!grown) {
        k = -1;
        sf_fail(err, SF_ERR_NOMEM, "morph basis: out of memory");
        goto done;
    }
    *v = grown;
    for (int t = 0; t < k; t++) {
        double *out = grown + (size_t)(have + t) * n, big = 0.0;
        for (int j = 0; j < n; j++) {
            out[j] = G[(size_t)j * n + t]; /* column t: the t-th eigenvector */
            if (fabs(out[j]) > fabs(big))
                big = out[j];
        }
        for (int j = 0; big < 0 && j < n; j++)
            out[j] = -out[j];
    }
done:
    free(G), free(lambda);
    return k;
}

static uLong crc_of(uLong crc, const void *p, size_t n)
{
    const Bytef *b = p;
    for (; n > (1u << 30); n -= 1u << 30, b += 1u << 30)
        crc = crc32(crc, b, 1u << 30);
    return crc32(crc, b, (uInt)n);
}

/* Bump when the targets' derivation changes: it is part of every tag. */
#define BASIS_DERIVATION 1

/* The model's stored content (its file's bytes, bar the training time) and
 * the derivation's version: the same model names the same basis on every
 * server, and a retrained one another. (Not the derived floats themselves:
 * a threaded BLAS rounds them differently with another thread count.) */
static uint32_t basis_tag(const sf_morph_basis *b, const sf_model *m)
{
    sf_model stored = *m;
    stored.train_seconds = 0.0;
    unsigned char *data = NULL;
    size_t size = 0;
    int version = BASIS_DERIVATION;
    uLong crc = crc32(0L, Z_NULL, 0);
    crc = crc_of(crc, &version, sizeof version);
    crc = crc_of(crc, &b->n_targets, sizeof b->n_targets);
    if (sf_model_encode(&stored, &data, &size, NULL) == SF_OK)
        crc = crc_of(crc, data, size);
    free(data);
    return (uint32_t)crc;
}

sf_code sf_morph_basis_build(sf_morph_basis *b, const sf_model *m, sf_error *err)
{
    const sf_regions *rs = &m->regions;
    memset(b, 0, sizeof *b);
    b->n_blocks = 1 + rs->n;
    if (!(b->blocks = calloc(b->n_blocks, sizeof *b->blocks)))
        return sf_fail(err, SF_ERR_NOMEM, "morph basis: out of memory");
    sf_morph_block *g = &b->blocks[0];
    snprintf(g->name, sizeof g->name, "global");
    g->region = -1;
    g->count = 1 + m->dual.back_rank;
    int at = g->count, have = 0;
    for (int r = 0; r < rs->n; r++) {
        sf_morph_block *k = &b->blocks[1 + r];
        snprintf(k->name, sizeof k->name, "%s", rs->r[r].name);
        k->region = r;
        k->first = at;
        if ((k->count = region_directions(rs, r, &b->v, have, err)) < 0) {
            sf_morph_basis_free(b);
            return err && err->code ? err->code : SF_ERR_NOMEM;
        }
        at += k->count;
        have += k->count;
    }
    b->n_targets = at;
    if (at > SF_MORPH_MAX_TARGETS || b->n_blocks > SF_MORPH_MAX_BLOCKS) {
        sf_morph_basis_free(b);
        return sf_fail(err, SF_ERR_INVALID, "morph basis: %d targets in %d blocks, over %d / %d",
                       at, 1 + rs->n, SF_MORPH_MAX_TARGETS, SF_MORPH_MAX_BLOCKS);
    }
    b->tag = basis_tag(b, m);
    return SF_OK;
}

const sf_morph_block *sf_morph_block_of(const sf_morph_basis *b, int t)
{
    for (int i = b->n_blocks - 1; i > 0; i--)
        if (t >= b->blocks[i].first)
            return &b->blocks[i];
    return &b->blocks[0];
}

sf_code sf_morph_weights(const sf_model *m, const double *origin, const double *coeffs,
                         float *w, sf_error *err)
{
    const sf_morph_basis *b = &m->morph;
    const sf_regions *rs = &m->regions;
    size_t n3 = 3 * (size_t)m->character.n_features;
    memset(w, 0, sizeof *w * b->n_targets);
    /* The neutral origin is the neutral mesh itself (sf_pose_layered). */
    if (origin && memcmp(origin, m->fp_poses, sizeof *origin * n3)) {
        w[0] = 1.0f;
        sf_code rc = sf_dual_ppca_latent(&m->dual, origin, w + 1, NULL, err);
        if (rc != SF_OK)
            return rc;
    }
    for (int i = 1; coeffs && i < b->n_blocks; i++) {
        const sf_morph_block *k = &b->blocks[i];
        const double *z = coeffs + (size_t)k->region * rs->n_ex;
        for (int t = k->first; t < k->first + k->count; t++) {
            const double *v = b->v + (size_t)(t - b->blocks[1].first) * rs->n_ex;
            double d = 0.0;
            for (int j = 0; j < rs->n_ex; j++)
                d += v[j] * z[j];
            w[t] = (float)d;
        }
    }
    return SF_OK;
}

void sf_morph_target(const sf_model *m, int t, float *disp)
{
    const sf_morph_basis *b = &m->morph;
    const sf_regions *rs = &m->regions;
    const sf_dual_ppca *d = &m->dual;
    int nv3 = 3 * m->character.n_vertices;
    const sf_morph_block *k = sf_morph_block_of(b, t);
    if (k->region < 0) {
        for (int i = 0; i < nv3; i++)
            disp[i] = t == 0 ? (float)(d->mesh.mean[i] - m->neutral[i])
                             : d->mesh_back[la_panels_index(d->back_rank, i, t - 1)];
        return;
    }
    memset(disp, 0, sizeof *disp * nv3);
    const sf_region *g = &rs->r[k->region];
    const double *v = b->v + (size_t)(t - b->blocks[1].first) * rs->n_ex;
    for (int i = 0; i < g->n_support; i++)
        for (int c = 0; c < 3; c++) {
            int j = 3 * g->support[i] + c;
            const float *row = rs->D + (size_t)j * rs->ld;
            double s = 0.0;
            for (int e = 0; e < rs->n_ex; e++)
                s += row[e] * v[e];
            disp[j] = (float)(g->weight[i] * s);
        }
}

sf_code sf_morph_apply(const sf_model *m, const float *w, double *vertices, sf_error *err)
{
    int nv3 = 3 * m->character.n_vertices;
    float *disp = malloc(sizeof *disp * nv3);
    if (!disp)
        return sf_fail(err, SF_ERR_NOMEM, "morph basis: out of memory");
    memcpy(vertices, m->neutral, sizeof *vertices * nv3);
    for (int t = 0; t < m->morph.n_targets; t++) {
        if (w[t] == 0.0f)
            continue;
        sf_morph_target(m, t, disp);
        for (int i = 0; i < nv3; i++)
            vertices[i] += (double)w[t] * disp[i];
    }
    free(disp);
    return SF_OK;
}
