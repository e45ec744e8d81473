#include "mesh_formats.h"

#include <stdio.h>
#include <stdlib.h>

#include "gltf_plain.h"
#include "mesh_export.h"

static void put_raw(sfp_buf *out, int n_vertices, const double *v)
{
    for (int i = 0; i < 3 * n_vertices; i++)
        sfp_put_f32(out, (float)v[i]);
}

/* OBJ text through the CLI's writer, into memory. */
static sf_code put_obj(sfp_buf *out, const sf_character *c, const double *v, sf_error *err)
{
    char *text = NULL;
    size_t len = 0;
    FILE *f = open_memstream(&text, &len);
    if (!f)
        return sf_fail(err, SF_ERR_NOMEM, "out of memory");
    int bad = sf_write_obj(f, c, v);
    bad |= fclose(f);
    if (!bad)
        sfp_put_bytes(out, text, len);
    free(text);
    return bad ? sf_fail(err, SF_ERR_NOMEM, "out of memory") : SF_OK;
}

sf_code sf_mesh_encode(const sf_entry *e, const double *vertices, sf_mesh_format f,
                       sfp_buf *out, sf_error *err)
{
    const sf_character *c = &e->model.character;
    sf_entry_codecs *k = sf_entry_codecs_here(e);
    const unsigned char *data;
    size_t size;
    sf_code rc = SF_OK;
    switch (f) {
    case SF_MESH_FORMAT_DRACO:
        if ((rc = sf_draco_encode(k->draco, vertices, &data, &size, err)) == SF_OK)
            sfp_put_bytes(out, data, size);
        break;
    case SF_MESH_FORMAT_DRACO_STREAM:
        if ((rc = sf_draco_stream_encode(k->stream, vertices, &data, &size, err)) == SF_OK)
            sfp_put_bytes(out, data, size);
        break;
    case SF_MESH_FORMAT_DRACO_STREAM_RAW:
        if ((rc = sf_draco_stream_encode_raw(k->stream, vertices, &data, &size, err)) == SF_OK)
            sfp_put_bytes(out, data, size);
        break;
    case SF_MESH_FORMAT_RAW:
        put_raw(out, c->n_vertices, vertices);
        break;
    case SF_MESH_FORMAT_OBJ:
        rc = put_obj(out, c, vertices, err);
        break;
    case SF_MESH_FORMAT_GLB: {
        sf_gltf_buf glb = {0};
        if ((rc = sf_gltf_encode_glb(k->draco, &e->gltf, vertices, &glb, err)) == SF_OK)
            sfp_put_bytes(out, glb.data, glb.len);
        free(glb.data);
        break;
    }
    case SF_MESH_FORMAT_GLB_PLAIN: {
        sf_gltf_buf glb = {0};
        if ((rc = sf_gltf_write_plain(c, vertices, &glb, err)) == SF_OK)
            sfp_put_bytes(out, glb.data, glb.len);
        free(glb.data);
        break;
    }
    default:
        rc = sf_fail(err, SF_ERR_INVALID, "unknown mesh format %d", (int)f);
    }
    if (rc == SF_OK && out->failed)
        rc = sf_fail(err, SF_ERR_NOMEM, "out of memory");
    return rc;
}

sf_code sf_weights_encode(const sf_entry *e, const float *w, sf_mesh_format f, sfp_buf *out,
                          sf_error *err)
{
    const sf_morph_basis *b = &e->model.morph;
    if (f == SF_MESH_FORMAT_WEIGHTS) {
        for (int t = 0; t < b->n_targets; t++)
            sfp_put_f32(out, w[t]);
    } else if (f == SF_MESH_FORMAT_WEIGHTS_RUNS) {
        uint16_t first[SF_MORPH_MAX_BLOCKS];
        int n = b->n_blocks < SF_MORPH_MAX_BLOCKS ? b->n_blocks : SF_MORPH_MAX_BLOCKS;
        for (int k = 0; k < n; k++)
            first[k] = (uint16_t)b->blocks[k].first;
        sfp_put_weights(out, b->tag, (uint16_t)b->n_targets, w, (uint16_t)n, first);
    } else {
        return sf_fail(err, SF_ERR_INVALID, "mesh format %d is not a weights format", (int)f);
    }
    return out->failed ? sf_fail(err, SF_ERR_NOMEM, "out of memory") : SF_OK;
}
