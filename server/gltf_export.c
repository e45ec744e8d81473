#include "gltf_export.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

enum {
    GLB_HEADER = 12,           /* magic, version, total length */
    GLB_CHUNK_HEADER = 8,      /* length, type */
    GLB_MAGIC = 0x46546C67,    /* "glTF" */
    GLB_JSON = 0x4E4F534A,     /* "JSON" */
    GLB_BIN = 0x004E4942,      /* "BIN\0" */
    GL_UNSIGNED_INT = 5125,
    GL_FLOAT = 5126,
    GL_TRIANGLES = 4
};

static void put32(unsigned char *p, uint32_t v)
{
    p[0] = (unsigned char)v;
    p[1] = (unsigned char)(v >> 8);
    p[2] = (unsigned char)(v >> 16);
    p[3] = (unsigned char)(v >> 24);
}

static size_t pad4(size_t n)
{
    return (n + 3) & ~(size_t)3;
}

/* The shortest %g text that reads back as exactly (double)x: JSON readers
 * parse doubles, and the accessor bounds must not round inwards. */
static void format_float(char out[32], float x)
{
    for (int digits = 9; digits <= 17; digits++) {
        snprintf(out, 32, "%.*g", digits, (double)x);
        if (strtod(out, NULL) == (double)x)
            return;
    }
}

/* The JSON chunk's text (unpadded) into dst, snprintf-style: returns the
 * length it needs. */
static int write_json(char *dst, size_t cap, const sf_gltf_draco_layout *l, size_t size,
                      char bounds[6][32])
{
    return snprintf(dst, cap,
        "{\"asset\":{\"version\":\"2.0\",\"generator\":\"sketchface\"},"
        "\"extensionsUsed\":[\"KHR_draco_mesh_compression\"],"
        "\"extensionsRequired\":[\"KHR_draco_mesh_compression\"],"
        "\"scene\":0,\"scenes\":[{\"nodes\":[0]}],\"nodes\":[{\"mesh\":0}],"
        "\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":0},\"indices\":1,\"mode\":%d,"
        "\"extensions\":{\"KHR_draco_mesh_compression\":"
        "{\"bufferView\":0,\"attributes\":{\"POSITION\":%d}}}}]}],"
        "\"accessors\":["
        "{\"componentType\":%d,\"count\":%d,\"type\":\"VEC3\","
        "\"min\":[%s,%s,%s],\"max\":[%s,%s,%s]},"
        "{\"componentType\":%d,\"count\":%lld,\"type\":\"SCALAR\"}],"
        "\"bufferViews\":[{\"buffer\":0,\"byteLength\":%zu}],"
        "\"buffers\":[{\"byteLength\":%zu}]}",
        GL_TRIANGLES, l->position_id,
        GL_FLOAT, l->n_points, bounds[0], bounds[1], bounds[2], bounds[3], bounds[4], bounds[5],
        GL_UNSIGNED_INT, 3LL * l->n_triangles,
        size, size);
}

sf_code sf_gltf_draco_layout_init(sf_gltf_draco_layout *l, sf_draco_encoder *e,
                                  const double *vertices, sf_error *err)
{
    const unsigned char *data;
    size_t size;
    sf_code rc = sf_draco_encode(e, vertices, &data, &size, err);
    if (rc != SF_OK)
        return rc;
    int nv, nt, *triangles;
    float *positions;
    rc = sf_draco_decode(data, size, &nv, &positions, &nt, &triangles, err);
    if (rc != SF_OK)
        return rc;
    free(positions);
    free(triangles);
    if (nv < 1 || nt < 1)
        return sf_fail(err, SF_ERR_INVALID, "glTF: the Draco mesh decodes to no triangles");
    l->n_points = nv;
    l->n_triangles = nt;
    l->position_id = sf_draco_position_id(e);
    return SF_OK;
}

sf_code sf_gltf_write_glb(const sf_gltf_draco_layout *l, const unsigned char *draco,
                          size_t size, const float min[3], const float max[3],
                          sf_gltf_buf *out, sf_error *err)
{
    out->len = 0;
    if (!draco || size == 0)
        return sf_fail(err, SF_ERR_INVALID, "glTF: no Draco bitstream");
    char bounds[6][32];
    for (int j = 0; j < 3; j++) {
        if (!isfinite(min[j]) || !isfinite(max[j]) || min[j] > max[j])
            return sf_fail(err, SF_ERR_INVALID, "glTF: bad position bounds on axis %d", j);
        format_float(bounds[j], min[j]);
        format_float(bounds[3 + j], max[j]);
    }
    int json_len = write_json(NULL, 0, l, size, bounds);
    if (json_len < 0)
        return sf_fail(err, SF_ERR_INVALID, "glTF: cannot format the JSON chunk");
    size_t json_chunk = pad4((size_t)json_len), bin_chunk = pad4(size);
    size_t total = GLB_HEADER + GLB_CHUNK_HEADER + json_chunk + GLB_CHUNK_HEADER + bin_chunk;
    if (size > UINT32_MAX || total > UINT32_MAX)
        return sf_fail(err, SF_ERR_INVALID, "glTF: %zu bytes is over the GLB limit", total);
    /* +1: snprintf's terminating NUL, overwritten by the padding. */
    if (out->cap < total + 1) {
        unsigned char *p = realloc(out->data, total + 1);
        if (!p)
            return sf_fail(err, SF_ERR_NOMEM, "glTF: out of memory for %zu bytes", total);
        out->data = p;
        out->cap = total + 1;
    }
    unsigned char *p = out->data;
    put32(p, GLB_MAGIC);
    put32(p + 4, 2);
    put32(p + 8, (uint32_t)total);
    p += GLB_HEADER;
    put32(p, (uint32_t)json_chunk);
    put32(p + 4, GLB_JSON);
    p += GLB_CHUNK_HEADER;
    write_json((char *)p, (size_t)json_len + 1, l, size, bounds);
    memset(p + json_len, ' ', json_chunk - (size_t)json_len);
    p += json_chunk;
    put32(p, (uint32_t)bin_chunk);
    put32(p + 4, GLB_BIN);
    p += GLB_CHUNK_HEADER;
    memcpy(p, draco, size);
    memset(p + size, 0, bin_chunk - size);
    out->len = total;
    return SF_OK;
}

sf_code sf_gltf_encode_glb(sf_draco_encoder *e, const sf_gltf_draco_layout *l,
                           const double *vertices, sf_gltf_buf *out, sf_error *err)
{
    out->len = 0;
    const unsigned char *data;
    size_t size;
    float min[3], max[3];
    sf_code rc = sf_draco_encode(e, vertices, &data, &size, err);
    if (rc == SF_OK)
        rc = sf_draco_decoded_bounds(e, min, max, err);
    if (rc == SF_OK)
        rc = sf_gltf_write_glb(l, data, size, min, max, out, err);
    return rc;
}
