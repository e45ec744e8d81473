#include "gltf_plain.h"

#include <jansson.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "glb_container.h"

sf_code sf_gltf_write_plain(const sf_character *c, const double *vertices, sf_gltf_buf *out,
                            sf_error *err)
{
    out->len = 0;
    int nv = c->n_vertices;
    long long n_tri = sf_glb_fan_triangles(c);
    float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (int i = 0; i < nv; i++)
        for (int j = 0; j < 3; j++) {
            float x = (float)vertices[3 * (size_t)i + j];
            if (!isfinite(x))
                return sf_fail(err, SF_ERR_INVALID, "glTF: vertex %d is not finite", i);
            lo[j] = x < lo[j] ? x : lo[j];
            hi[j] = x > hi[j] ? x : hi[j];
        }
    if (nv < 1 || n_tri < 1)
        return sf_fail(err, SF_ERR_INVALID, "glTF: the character has no triangles");
    size_t pos_len = 12 * (size_t)nv, idx_len = 12 * (size_t)n_tri;
    json_t *root = json_pack(
        "{s:{s:s, s:s}, s:i, s:[{s:[i]}], s:[{s:i, s:[f,f,f], s:s}],"
        " s:[{s:[{s:{s:i, s:i}, s:i, s:i, s:i}]}],"
        " s:[o],"
        " s:[{s:i, s:i, s:i, s:s, s:[f,f,f], s:[f,f,f]}, {s:i, s:i, s:i, s:s},"
        " {s:i, s:i, s:I, s:s}],"
        " s:[{s:i, s:I, s:I, s:i}, {s:i, s:I, s:I, s:i}, {s:i, s:I, s:I, s:i}],"
        " s:[{s:I}]}",
        "asset", "version", "2.0", "generator", "sketchface", "scene", 0, "scenes", "nodes", 0,
        "nodes", "mesh", 0, "scale", 0.01, 0.01, 0.01, "name", c->name,
        "meshes", "primitives", "attributes", "POSITION", 0, "NORMAL", 1, "indices", 2,
        "material", 0, "mode", SF_GL_TRIANGLES,
        "materials", sf_glb_material(),
        "accessors", "bufferView", 0, "componentType", SF_GL_FLOAT, "count", nv, "type", "VEC3",
        "min", (double)lo[0], (double)lo[1], (double)lo[2], "max", (double)hi[0], (double)hi[1],
        (double)hi[2], "bufferView", 1, "componentType", SF_GL_FLOAT, "count", nv, "type", "VEC3",
        "bufferView", 2, "componentType", SF_GL_UNSIGNED_INT, "count", (json_int_t)(3 * n_tri),
        "type", "SCALAR",
        "bufferViews", "buffer", 0, "byteOffset", (json_int_t)0, "byteLength", (json_int_t)pos_len,
        "target", SF_GL_ARRAY_BUFFER, "buffer", 0, "byteOffset", (json_int_t)pos_len,
        "byteLength", (json_int_t)pos_len, "target", SF_GL_ARRAY_BUFFER, "buffer", 0,
        "byteOffset", (json_int_t)(2 * pos_len), "byteLength", (json_int_t)idx_len, "target",
        SF_GL_ELEMENT_ARRAY_BUFFER,
        "buffers", "byteLength", (json_int_t)(2 * pos_len + idx_len));
    /* The character's texture coordinates, where it has them: accessor 3. */
    size_t uv_len = c->uvs ? 8 * (size_t)nv : 0, bin_len = 2 * pos_len + idx_len + uv_len;
    if (root && c->uvs) {
        json_t *prim = json_array_get(json_object_get(json_array_get(json_object_get(root, "meshes"), 0),
                                                      "primitives"), 0);
        json_object_set_new(json_object_get(prim, "attributes"), "TEXCOORD_0", json_integer(3));
        json_array_append_new(json_object_get(root, "accessors"),
                              json_pack("{s:i, s:i, s:i, s:s}", "bufferView", 3, "componentType",
                                        SF_GL_FLOAT, "count", nv, "type", "VEC2"));
        json_array_append_new(json_object_get(root, "bufferViews"),
                              json_pack("{s:i, s:I, s:I, s:i}", "buffer", 0, "byteOffset",
                                        (json_int_t)(2 * pos_len + idx_len), "byteLength",
                                        (json_int_t)uv_len, "target", SF_GL_ARRAY_BUFFER));
        json_object_set_new(json_array_get(json_object_get(root, "buffers"), 0), "byteLength",
                            json_integer((json_int_t)bin_len));
    }
    char *json = root ? json_dumps(root, JSON_COMPACT) : NULL;
    json_decref(root);
    float *normals = malloc(sizeof *normals * 3 * (size_t)nv);
    if (!json || !normals) {
        free(json);
        free(normals);
        return sf_fail(err, SF_ERR_NOMEM, "glTF: out of memory");
    }
    sf_glb_vertex_normals(c, vertices, normals);
    unsigned char *p = sf_glb_layout(out, json, strlen(json), bin_len, "glTF", err);
    free(json);
    if (!p) {
        free(normals);
        return err && err->code ? err->code : SF_ERR_NOMEM;
    }
    for (size_t i = 0; i < 3 * (size_t)nv; i++)
        p = sf_glb_put_float(p, (float)vertices[i]);
    for (size_t i = 0; i < 3 * (size_t)nv; i++)
        p = sf_glb_put_float(p, normals[i]);
    free(normals);
    p = sf_glb_put_fan_indices(p, c);
    for (size_t i = 0; i < uv_len / 4; i++)
        p = sf_glb_put_float(p, c->uvs[i]);
    return SF_OK;
}
