#include "gltf_animation.h"

#include <jansson.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "glb_container.h"

/* Per-axis float32 bounds of (float)(v − base) (base may be NULL); 0 if
 * some value is not finite in float32. */
static int vec3_bounds(const double *v, const double *base, int n, float lo[3], float hi[3])
{
    for (int j = 0; j < 3; j++)
        lo[j] = INFINITY, hi[j] = -INFINITY;
    for (int i = 0; i < 3 * n; i++) {
        float x = (float)(base ? v[i] - base[i] : v[i]);
        if (!isfinite(x))
            return 0;
        lo[i % 3] = fminf(lo[i % 3], x);
        hi[i % 3] = fmaxf(hi[i % 3], x);
    }
    return 1;
}

/* json_object_set_new that remembers a failed allocation. */
static void set(json_t *o, const char *key, json_t *v, int *bad)
{
    if (!v || json_object_set_new(o, key, v) != 0)
        *bad = 1;
}

static void append(json_t *a, json_t *v, int *bad)
{
    if (!v || json_array_append_new(a, v) != 0)
        *bad = 1;
}

static json_t *floats(const float *x, int n, int *bad)
{
    json_t *a = json_array();
    if (!a) {
        *bad = 1;
        return NULL;
    }
    for (int i = 0; i < n; i++)
        append(a, json_real((double)x[i]), bad);
    return a;
}

static json_t *int_pair(const char *k1, json_int_t v1, const char *k2, json_int_t v2, int *bad)
{
    json_t *o = json_object();
    if (!o) {
        *bad = 1;
        return NULL;
    }
    set(o, k1, json_integer(v1), bad);
    set(o, k2, json_integer(v2), bad);
    return o;
}

/* A float or uint accessor over the whole of buffer view `view`. */
static json_t *accessor(int view, int component, json_int_t count, const char *type,
                        const float *lo, const float *hi, int dims, int *bad)
{
    json_t *o = json_object();
    if (!o) {
        *bad = 1;
        return NULL;
    }
    set(o, "bufferView", json_integer(view), bad);
    set(o, "componentType", json_integer(component), bad);
    set(o, "count", json_integer(count), bad);
    set(o, "type", json_string(type), bad);
    if (lo) {
        set(o, "min", floats(lo, dims, bad), bad);
        set(o, "max", floats(hi, dims, bad), bad);
    }
    return o;
}

static json_t *buffer_view(size_t offset, size_t length, int target, int *bad)
{
    json_t *o = int_pair("buffer", 0, "byteOffset", (json_int_t)offset, bad);
    if (o) {
        set(o, "byteLength", json_integer((json_int_t)length), bad);
        if (target)
            set(o, "target", json_integer(target), bad);
    }
    return o;
}

/* The JSON chunk's text (json_dumps, caller frees), or NULL. */
static char *make_json(const sf_gltf_morph_animation *a, long long n_indices,
                       float bounds[][2][3], float t_lo, float t_hi, const size_t *view_len)
{
    int bad = 0, T = a->n_targets, nv = a->character->n_vertices;
    json_t *root = json_object();
    if (!root)
        return NULL;
    json_t *asset = json_object(), *scenes = json_array(), *scene = json_object(),
           *nodes = json_array(), *node = json_object(), *meshes = json_array(),
           *mesh = json_object(), *prims = json_array(), *prim = json_object(),
           *attrs = json_object(), *targets = json_array(), *weights = json_array(),
           *extras = json_object(), *names = json_array(), *accessors = json_array(),
           *views = json_array(), *buffers = json_array(), *anims = json_array(),
           *anim = json_object(), *samplers = json_array(), *sampler = json_object(),
           *channels = json_array(), *channel = json_object(), *target = json_object(),
           *scale = json_array(), *scene_nodes = json_array();
    set(root, "asset", asset, &bad);
    set(asset, "version", json_string("2.0"), &bad);
    set(asset, "generator", json_string("sketchface"), &bad);
    set(root, "scene", json_integer(0), &bad);
    set(root, "scenes", scenes, &bad);
    append(scenes, scene, &bad);
    set(scene, "nodes", scene_nodes, &bad);
    append(scene_nodes, json_integer(0), &bad);
    set(root, "nodes", nodes, &bad);
    append(nodes, node, &bad);
    set(node, "name", json_string(a->character->name), &bad);
    set(node, "mesh", json_integer(0), &bad);
    set(node, "scale", scale, &bad); /* cm → m */
    for (int j = 0; j < 3; j++)
        append(scale, json_real(0.01), &bad);

    set(root, "meshes", meshes, &bad);
    append(meshes, mesh, &bad);
    set(mesh, "name", json_string(a->character->name), &bad);
    set(mesh, "primitives", prims, &bad);
    append(prims, prim, &bad);
    set(prim, "attributes", attrs, &bad);
    set(attrs, "POSITION", json_integer(0), &bad);
    set(attrs, "NORMAL", json_integer(4 + T), &bad);
    int uvs = a->character->uvs != NULL, n_views = 5 + 2 * T + uvs;
    if (uvs) /* the character's texture coordinates: the last accessor */
        set(attrs, "TEXCOORD_0", json_integer(5 + 2 * T), &bad);
    set(prim, "indices", json_integer(1), &bad);
    set(prim, "material", json_integer(0), &bad);
    set(prim, "mode", json_integer(SF_GL_TRIANGLES), &bad);
    set(prim, "targets", targets, &bad);
    set(mesh, "weights", weights, &bad);
    set(mesh, "extras", extras, &bad);
    set(extras, "targetNames", names, &bad);
    if (a->target_ranges) {
        json_t *ranges = json_array();
        for (int i = 0; i < T; i++)
            append(ranges, json_pack("[f, f]", a->target_ranges[2 * i], a->target_ranges[2 * i + 1]),
                   &bad);
        set(extras, "targetRanges", ranges, &bad);
    }
    for (int i = 0; i < T; i++) {
        json_t *t = json_object();
        append(targets, t, &bad);
        if (t) {
            set(t, "POSITION", json_integer(2 + i), &bad);
            set(t, "NORMAL", json_integer(5 + T + i), &bad);
        }
        double w0 = a->initial_weights ? a->initial_weights[i] : a->weights[i];
        append(weights, json_real((double)(float)w0), &bad);
        char name[SF_NAME_LEN + 16];
        if (a->target_names && a->target_names[i][0])
            snprintf(name, sizeof name, "%.*s", SF_NAME_LEN - 1, a->target_names[i]);
        else
            snprintf(name, sizeof name, "key%d", i);
        append(names, json_string(name), &bad);
    }

    /* Accessors and buffer views share their numbering: accessor i reads
     * view i. */
    set(root, "accessors", accessors, &bad);
    append(accessors, accessor(0, SF_GL_FLOAT, nv, "VEC3", bounds[0][0], bounds[0][1], 3, &bad), &bad);
    append(accessors, accessor(1, SF_GL_UNSIGNED_INT, n_indices, "SCALAR", NULL, NULL, 0, &bad), &bad);
    for (int i = 0; i < T; i++)
        append(accessors, accessor(2 + i, SF_GL_FLOAT, nv, "VEC3", bounds[1 + i][0],
                                   bounds[1 + i][1], 3, &bad), &bad);
    append(accessors, accessor(2 + T, SF_GL_FLOAT, a->n_frames, "SCALAR", &t_lo, &t_hi, 1, &bad),
           &bad);
    append(accessors, accessor(3 + T, SF_GL_FLOAT, (json_int_t)a->n_frames * T, "SCALAR", NULL,
                               NULL, 0, &bad), &bad);
    /* The base's normals and each target's normal deltas (after the frames:
     * the numbering above stays as it was). */
    for (int i = 0; i <= T; i++)
        append(accessors, accessor(4 + T + i, SF_GL_FLOAT, nv, "VEC3", NULL, NULL, 0, &bad), &bad);
    if (uvs)
        append(accessors, accessor(5 + 2 * T, SF_GL_FLOAT, nv, "VEC2", NULL, NULL, 0, &bad), &bad);
    set(root, "materials", json_pack("[o]", sf_glb_material()), &bad);
    set(root, "bufferViews", views, &bad);
    size_t offset = 0;
    for (int v = 0; v < n_views; v++) {
        int tgt = v == 1 ? SF_GL_ELEMENT_ARRAY_BUFFER
                  : v < 2 + T || v >= 4 + T ? SF_GL_ARRAY_BUFFER : 0;
        append(views, buffer_view(offset, view_len[v], tgt, &bad), &bad);
        offset += view_len[v];
    }
    set(root, "buffers", buffers, &bad);
    json_t *buffer = json_object();
    append(buffers, buffer, &bad);
    if (buffer)
        set(buffer, "byteLength", json_integer((json_int_t)offset), &bad);

    set(root, "animations", anims, &bad);
    append(anims, anim, &bad);
    set(anim, "name", json_string("keyframes"), &bad);
    set(anim, "samplers", samplers, &bad);
    append(samplers, sampler, &bad);
    set(sampler, "input", json_integer(2 + T), &bad);
    set(sampler, "output", json_integer(3 + T), &bad);
    set(sampler, "interpolation", json_string("LINEAR"), &bad);
    set(anim, "channels", channels, &bad);
    append(channels, channel, &bad);
    set(channel, "sampler", json_integer(0), &bad);
    set(channel, "target", target, &bad);
    set(target, "node", json_integer(0), &bad);
    set(target, "path", json_string("weights"), &bad);

    char *text = bad ? NULL : json_dumps(root, JSON_COMPACT);
    json_decref(root);
    return text;
}

sf_code sf_gltf_write_morph_animation(const sf_gltf_morph_animation *a, sf_gltf_buf *out,
                                      sf_error *err)
{
    out->len = 0;
    const sf_character *c = a->character;
    if (!c || !a->base || !a->targets || !a->times || !a->weights || c->n_vertices < 1)
        return sf_fail(err, SF_ERR_INVALID, "glTF animation: missing mesh, targets or frames");
    int T = a->n_targets, nf = a->n_frames, nv = c->n_vertices;
    if (T < 1 || T > SF_ANIM_MAX_KEYFRAMES)
        return sf_fail(err, SF_ERR_INVALID, "glTF animation: %d morph targets (1 to %d allowed)",
                       T, SF_ANIM_MAX_KEYFRAMES);
    if (nf < 1 || nf > SF_ANIM_MAX_FRAMES)
        return sf_fail(err, SF_ERR_INVALID, "glTF animation: %d frames (1 to %d allowed)", nf,
                       SF_ANIM_MAX_FRAMES);
    long long n_tri = 0;
    for (int f = 0; f < c->n_faces; f++) {
        int deg = c->face_start[f + 1] - c->face_start[f];
        for (int k = c->face_start[f]; k < c->face_start[f + 1]; k++)
            if (c->face_vertices[k] < 0 || c->face_vertices[k] >= nv)
                return sf_fail(err, SF_ERR_INVALID, "glTF animation: face %d: bad vertex", f);
        if (deg >= 3)
            n_tri += deg - 2;
    }
    if (n_tri < 1)
        return sf_fail(err, SF_ERR_INVALID, "glTF animation: the character has no triangles");

    float (*bounds)[2][3] = malloc(sizeof *bounds * (1 + (size_t)T));
    if (!bounds)
        return sf_fail(err, SF_ERR_NOMEM, "glTF animation: out of memory");
    sf_code rc = SF_OK;
    if (!vec3_bounds(a->base, NULL, nv, bounds[0][0], bounds[0][1]))
        rc = sf_fail(err, SF_ERR_INVALID, "glTF animation: the base mesh is not finite");
    for (int i = 0; i < T && rc == SF_OK; i++)
        if (!vec3_bounds(a->targets + (size_t)i * 3 * nv, a->base, nv, bounds[1 + i][0],
                         bounds[1 + i][1]))
            rc = sf_fail(err, SF_ERR_INVALID, "glTF animation: target %d is not finite", i);
    for (int j = 0; j < nf && rc == SF_OK; j++) {
        float t = (float)a->times[j];
        if (!isfinite(t) || t < 0)
            rc = sf_fail(err, SF_ERR_INVALID,
                         "glTF animation: frame %d: time %g s (glTF wants finite times >= 0)", j,
                         a->times[j]);
        else if (j > 0 && !(t > (float)a->times[j - 1]))
            rc = sf_fail(err, SF_ERR_INVALID,
                         "glTF animation: frame times %.9g and %.9g s do not increase in float32",
                         a->times[j - 1], a->times[j]);
        for (int i = 0; i < T && rc == SF_OK; i++)
            if (!isfinite((float)a->weights[(size_t)j * T + i]))
                rc = sf_fail(err, SF_ERR_INVALID, "glTF animation: frame %d: weight %d is not finite",
                             j, i);
    }
    for (int i = 0; i < T && rc == SF_OK && a->initial_weights; i++)
        if (!isfinite((float)a->initial_weights[i]))
            rc = sf_fail(err, SF_ERR_INVALID, "glTF animation: initial weight %d is not finite", i);
    if (rc != SF_OK) {
        free(bounds);
        return rc;
    }

    /* Buffer views: base, indices, T targets, times, weights, the base's
     * normals, T normal deltas, the texture coordinates if any (all
     * multiples of 4 bytes, so no padding between them). */
    int n_views = 5 + 2 * T + (c->uvs != NULL);
    size_t *view_len = malloc(sizeof *view_len * (size_t)n_views);
    char *json = NULL;
    if (!view_len) {
        free(bounds);
        return sf_fail(err, SF_ERR_NOMEM, "glTF animation: out of memory");
    }
    size_t bin = 0;
    view_len[0] = (size_t)nv * 12;
    view_len[1] = (size_t)n_tri * 12;
    for (int i = 0; i < T; i++)
        view_len[2 + i] = (size_t)nv * 12;
    view_len[2 + T] = (size_t)nf * 4;
    view_len[3 + T] = (size_t)nf * T * 4;
    for (int i = 0; i <= T; i++)
        view_len[4 + T + i] = (size_t)nv * 12;
    if (c->uvs)
        view_len[5 + 2 * T] = (size_t)nv * 8;
    for (int v = 0; v < n_views; v++)
        bin += view_len[v];
    float t_lo = (float)a->times[0], t_hi = (float)a->times[nf - 1];
    json = make_json(a, 3 * n_tri, bounds, t_lo, t_hi, view_len);
    free(bounds);
    free(view_len);
    if (!json)
        return sf_fail(err, SF_ERR_NOMEM, "glTF animation: out of memory for the JSON chunk");
    unsigned char *p = sf_glb_layout(out, json, strlen(json), bin, "glTF animation", err);
    free(json);
    if (!p)
        return err && err->code ? err->code : SF_ERR_NOMEM;
    for (int i = 0; i < 3 * nv; i++)
        p = sf_glb_put_float(p, (float)a->base[i]);
    p = sf_glb_put_fan_indices(p, c);
    for (int i = 0; i < T; i++) {
        const double *t = a->targets + (size_t)i * 3 * nv;
        for (int j = 0; j < 3 * nv; j++)
            p = sf_glb_put_float(p, (float)(t[j] - a->base[j]));
    }
    for (int j = 0; j < nf; j++)
        p = sf_glb_put_float(p, (float)a->times[j]);
    for (size_t j = 0; j < (size_t)nf * T; j++)
        p = sf_glb_put_float(p, (float)a->weights[j]);
    float *n0 = malloc(sizeof *n0 * 3 * (size_t)nv), *n1 = malloc(sizeof *n1 * 3 * (size_t)nv);
    if (!n0 || !n1) {
        free(n0), free(n1);
        out->len = 0;
        return sf_fail(err, SF_ERR_NOMEM, "glTF animation: out of memory for the normals");
    }
    sf_glb_vertex_normals(c, a->base, n0);
    for (int i = 0; i < 3 * nv; i++)
        p = sf_glb_put_float(p, n0[i]);
    for (int t = 0; t < T; t++) { /* linear blends of these, as every morph rig's */
        sf_glb_vertex_normals(c, a->targets + (size_t)t * 3 * nv, n1);
        for (int i = 0; i < 3 * nv; i++)
            p = sf_glb_put_float(p, n1[i] - n0[i]);
    }
    free(n0), free(n1);
    for (int i = 0; c->uvs && i < 2 * nv; i++)
        p = sf_glb_put_float(p, c->uvs[i]);
    return SF_OK;
}

sf_code sf_gltf_keyframe_animation(const sf_model *m, const sf_keyframes *k, double fps,
                                   sf_gltf_buf *out, int *n_frames, sf_error *err)
{
    out->len = 0;
    if (n_frames)
        *n_frames = 0;
    const sf_character *c = &m->character;
    if (k->dim != 3 * c->n_features)
        return sf_fail(err, SF_ERR_INVALID,
                       "glTF animation: keyframes of %d values, the model has %d FP coordinates",
                       k->dim, 3 * c->n_features);
    sf_anim_frames frames;
    sf_code rc =
        sf_animation_frames_timed(k->times, k->timing, k->n, k->tension, fps, &frames, err);
    if (rc != SF_OK)
        return rc;
    size_t mesh = (size_t)3 * c->n_vertices;
    double *meshes = malloc(sizeof *meshes * mesh * k->n);
    if (!meshes) {
        sf_anim_frames_free(&frames);
        return sf_fail(err, SF_ERR_NOMEM, "glTF animation: out of memory for %d meshes", k->n);
    }
    for (int i = 0; i < k->n && rc == SF_OK; i++)
        if (k->meshes)
            memcpy(meshes + i * mesh, k->meshes + i * mesh, sizeof *meshes * mesh);
        else
            rc = sf_model_fps_to_mesh(m, k->values + (size_t)i * k->dim, meshes + i * mesh, err);
    if (rc == SF_OK) {
        sf_gltf_morph_animation a = {
            .character = c, .base = m->neutral, .n_targets = k->n, .targets = meshes,
            .target_names = (const char(*)[SF_NAME_LEN])k->labels,
            .n_frames = frames.n_frames, .times = frames.times, .weights = frames.weights};
        rc = sf_gltf_write_morph_animation(&a, out, err);
        if (rc == SF_OK && n_frames)
            *n_frames = frames.n_frames;
    }
    free(meshes);
    sf_anim_frames_free(&frames);
    return rc;
}

sf_code sf_gltf_rig_animation(const sf_model *m, const sf_keyframes *k, double fps,
                              sf_gltf_buf *out, int *n_frames, double *worst_rms_cm,
                              sf_error *err)
{
    out->len = 0;
    if (n_frames)
        *n_frames = 0;
    const sf_character *c = &m->character;
    const sf_regions *rs = &m->regions;
    int nv = c->n_vertices, n_ex = rs->n_ex;
    if (k->dim != 3 * c->n_features)
        return sf_fail(err, SF_ERR_INVALID,
                       "glTF animation: keyframes of %d values, the model has %d FP coordinates",
                       k->dim, 3 * c->n_features);
    sf_anim_frames frames;
    sf_code rc = sf_animation_frames_timed(k->times, k->timing, k->n, k->tension, fps, &frames, err);
    if (rc != SF_OK)
        return rc;
    size_t mesh = (size_t)3 * nv;
    double *keys = malloc(sizeof *keys * mesh * k->n), *frame = malloc(sizeof *frame * mesh);
    double *targets = malloc(sizeof *targets * mesh * n_ex);
    double *weights = malloc(sizeof *weights * (size_t)frames.n_frames * n_ex);
    if (!keys || !frame || !targets || !weights)
        rc = sf_fail(err, SF_ERR_NOMEM, "glTF animation: out of memory");
    for (int i = 0; i < k->n && rc == SF_OK; i++)
        if (k->meshes)
            memcpy(keys + i * mesh, k->meshes + i * mesh, sizeof *keys * mesh);
        else
            rc = sf_model_fps_to_mesh(m, k->values + (size_t)i * k->dim, keys + i * mesh, err);
    for (int t = 0; t < n_ex && rc == SF_OK; t++) { /* the examples as the model has them */
        double *v = sf_model_training_mesh(m, t + 1, err);
        if (!v)
            rc = err && err->code ? err->code : SF_ERR_NOMEM;
        else
            memcpy(targets + t * mesh, v, sizeof *targets * mesh);
        free(v);
    }
    double worst = 0.0;
    for (int f = 0; f < frames.n_frames && rc == SF_OK; f++) {
        sf_spline_blend(frames.weights + (size_t)f * k->n, k->n, keys, (int)mesh, frame);
        double rms;
        rc = sf_regions_rig_weights(rs, m->neutral, frame, nv, sf_character_example_ranges(c),
                                    weights + (size_t)f * n_ex, &rms, err);
        worst = rms > worst ? rms : worst;
    }
    if (rc == SF_OK) {
        sf_gltf_morph_animation a = {
            .character = c, .base = m->neutral, .n_targets = n_ex, .targets = targets,
            .target_names = (const char(*)[SF_NAME_LEN])(c->pose_names + 1),
            .target_ranges = sf_character_example_ranges(c),
            .n_frames = frames.n_frames, .times = frames.times, .weights = weights};
        rc = sf_gltf_write_morph_animation(&a, out, err);
        if (rc == SF_OK && n_frames)
            *n_frames = frames.n_frames;
        if (worst_rms_cm)
            *worst_rms_cm = worst;
    }
    free(keys), free(frame), free(targets), free(weights);
    sf_anim_frames_free(&frames);
    return rc;
}
