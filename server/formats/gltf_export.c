#include "gltf_export.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "glb_container.h"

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
        "\"scene\":0,\"scenes\":[{\"nodes\":[0]}],\"nodes\":[{\"mesh\":0,\"scale\":[0.01,0.01,0.01]}],"
        "\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":0},\"indices\":1,\"mode\":%d,"
        "\"extensions\":{\"KHR_draco_mesh_compression\":"
        "{\"bufferView\":0,\"attributes\":{\"POSITION\":%d}}}}]}],"
        "\"accessors\":["
        "{\"componentType\":%d,\"count\":%d,\"type\":\"VEC3\","
        "\"min\":[%s,%s,%s],\"max\":[%s,%s,%s]},"
        "{\"componentType\":%d,\"count\":%lld,\"type\":\"SCALAR\"}],"
        "\"bufferViews\":[{\"buffer\":0,\"byteLength\":%zu}],"
        "\"buffers\":[{\"byteLength\":%zu}]}",
        SF_GL_TRIANGLES, l->position_id,
        SF_GL_FLOAT, l->n_points, bounds[0], bounds[1], bounds[2], bounds[3], bounds[4], bounds[5],
        SF_GL_UNSIGNED_INT, 3LL * l->n_triangles,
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
    char *json = json_len >= 0 ? malloc((size_t)json_len + 1) : NULL;
    if (!json)
        return json_len < 0 ? sf_fail(err, SF_ERR_INVALID, "glTF: cannot format the JSON chunk")
                            : sf_fail(err, SF_ERR_NOMEM, "glTF: out of memory");
    write_json(json, (size_t)json_len + 1, l, size, bounds);
    unsigned char *bin = sf_glb_layout(out, json, (size_t)json_len, size, "glTF", err);
    free(json);
    if (!bin)
        return err && err->code ? err->code : SF_ERR_NOMEM;
    memcpy(bin, draco, size);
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
