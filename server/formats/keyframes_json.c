/* Keyframes as JSON (the CLI's K.json and the HTTP animate bodies). */
#include "keyframes_json.h"

#include <jansson.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "posing.h"

/* One keyframe of K.json into row i of k: {"time": t, "pose": name} or
 * {"time": t, "feature_points": {every id: [x,y,z]}}, optional "name",
 * "interpolation" and "ease" (animation.h: how the curve leaves it). */
static sf_code parse_keyframe(const json_t *o, int i, const sf_model *m, sf_keyframes *k,
                              sf_error *err)
{
    const sf_character *c = &m->character;
    if (!json_is_object(o))
        return sf_fail(err, SF_ERR_INVALID, "keyframe %d must be an object", i);
    const char *key;
    const json_t *v;
    json_object_foreach((json_t *)o, key, v) {
        if (strcmp(key, "time") && strcmp(key, "pose") && strcmp(key, "feature_points") &&
            strcmp(key, "name") && strcmp(key, "interpolation") && strcmp(key, "ease"))
            return sf_fail(err, SF_ERR_INVALID,
                           "keyframe %d: unknown key \"%.32s\" (time, pose, feature_points, name, "
                           "interpolation, ease)", i, key);
    }
    const json_t *interp = json_object_get(o, "interpolation"), *ease = json_object_get(o, "ease");
    if (interp || ease) {
        if (!k->timing && !(k->timing = calloc((size_t)k->n, sizeof *k->timing)))
            return sf_fail(err, SF_ERR_NOMEM, "out of memory");
        int in = interp ? sf_interp_parse(json_string_value(interp)) : SF_INTERP_SPLINE;
        int ea = ease ? sf_ease_parse(json_string_value(ease)) : SF_EASE_NONE;
        if (in < 0 || ea < 0)
            return sf_fail(err, SF_ERR_INVALID,
                           "keyframe %d: \"interpolation\" is spline, linear or hold; \"ease\" "
                           "none, in, out or in_out", i);
        k->timing[i] = (sf_key_timing){.interp = (unsigned char)in, .ease = (unsigned char)ea};
    }
    const json_t *time = json_object_get(o, "time"), *pose = json_object_get(o, "pose"),
                 *fps = json_object_get(o, "feature_points"), *name = json_object_get(o, "name");
    if (!json_is_number(time) || !isfinite(json_number_value(time)))
        return sf_fail(err, SF_ERR_INVALID, "keyframe %d: \"time\" must be a finite number (s)", i);
    k->times[i] = json_number_value(time);
    if ((pose != NULL) == (fps != NULL))
        return sf_fail(err, SF_ERR_INVALID,
                       "keyframe %d: give one of \"pose\" and \"feature_points\"", i);
    if (name && !json_is_string(name))
        return sf_fail(err, SF_ERR_INVALID, "keyframe %d: \"name\" must be a string", i);
    double *row = k->values + (size_t)i * k->dim;
    if (pose) {
        const char *want = json_string_value(pose);
        int p = 0;
        while (want && p < c->n_poses && strcmp(c->pose_names[p], want) != 0)
            p++;
        if (!want || p == c->n_poses)
            return sf_fail(err, SF_ERR_INVALID, "keyframe %d: no training pose named \"%.32s\"", i,
                           want ? want : "(not a string)");
        memcpy(row, m->fp_poses + (size_t)p * k->dim, sizeof *row * k->dim);
        snprintf(k->labels[i], SF_NAME_LEN, "%s", c->pose_names[p]);
    } else {
        if (!json_is_object(fps))
            return sf_fail(err, SF_ERR_INVALID,
                           "keyframe %d: \"feature_points\" must be an object {\"id\": [x,y,z], ...}",
                           i);
        for (int f = 0; f < c->n_features; f++) {
            const json_t *xyz = json_object_get(fps, c->features[f].id);
            if (!xyz)
                return sf_fail(err, SF_ERR_INVALID,
                               "keyframe %d: feature point \"%s\" is missing (keyframes are whole "
                               "FP poses)", i, c->features[f].id);
            for (int j = 0; j < 3; j++) {
                const json_t *x = json_array_get(xyz, (size_t)j);
                if (!json_is_array(xyz) || json_array_size(xyz) != 3 || !json_is_number(x) ||
                    !isfinite(json_number_value(x)) || fabs(json_number_value(x)) > SF_MAX_COORD_CM)
                    return sf_fail(err, SF_ERR_INVALID,
                                   "keyframe %d: feature point \"%s\" must be [x, y, z] with "
                                   "finite numbers within %g cm", i, c->features[f].id,
                                   SF_MAX_COORD_CM);
                row[3 * f + j] = json_number_value(x);
            }
        }
        json_object_foreach((json_t *)fps, key, v) {
            if (sf_model_feature_index(m, key) < 0)
                return sf_fail(err, SF_ERR_INVALID, "keyframe %d: unknown feature point id \"%.32s\"",
                               i, key);
        }
        snprintf(k->labels[i], SF_NAME_LEN, "key%d", i);
    }
    if (name)
        snprintf(k->labels[i], SF_NAME_LEN, "%s", json_string_value(name));
    return SF_OK;
}

/* K.json into k (sorted and checked); tension < 0: the file's (default 0). */
sf_code sf_keyframes_json_parse(const char *text, size_t len, const sf_model *m, double tension,
                               sf_keyframes *k, sf_error *err)
{
    memset(k, 0, sizeof *k);
    json_error_t jerr;
    json_t *root = json_loadb(text, len, JSON_REJECT_DUPLICATES, &jerr);
    if (!root)
        return sf_fail(err, SF_ERR_FORMAT, "line %d: %s", jerr.line, jerr.text);
    sf_code rc = SF_OK;
    const json_t *keys = json_object_get(root, "keyframes"),
                 *file_tension = json_object_get(root, "tension");
    const char *key;
    const json_t *v;
    if (!json_is_object(root)) {
        rc = sf_fail(err, SF_ERR_INVALID, "the file must hold an object {\"keyframes\": [...]}");
        goto out;
    }
    json_object_foreach(root, key, v) {
        if (strcmp(key, "keyframes") && strcmp(key, "tension")) {
            rc = sf_fail(err, SF_ERR_INVALID, "unknown key \"%.32s\" (keyframes, tension)", key);
            goto out;
        }
    }
    if (!json_is_array(keys) || json_array_size(keys) < 1) {
        rc = sf_fail(err, SF_ERR_INVALID, "\"keyframes\" must be a non-empty array");
        goto out;
    }
    if (file_tension && !json_is_number(file_tension)) {
        rc = sf_fail(err, SF_ERR_INVALID, "\"tension\" must be a number in [0, 1)");
        goto out;
    }
    size_t n = json_array_size(keys);
    if (n > SF_ANIM_MAX_KEYFRAMES) {
        rc = sf_fail(err, SF_ERR_INVALID, "%zu keyframes (at most %d)", n, SF_ANIM_MAX_KEYFRAMES);
        goto out;
    }
    rc = sf_keyframes_alloc(k, (int)n, 3 * m->character.n_features, err);
    if (rc != SF_OK)
        goto out;
    k->tension = tension >= 0 ? tension : file_tension ? json_number_value(file_tension) : 0.0;
    for (size_t i = 0; i < n && rc == SF_OK; i++)
        rc = parse_keyframe(json_array_get(keys, i), (int)i, m, k, err);
    if (rc == SF_OK)
        rc = sf_keyframes_sort(k, err);
    if (rc != SF_OK)
        sf_keyframes_free(k);
out:
    json_decref(root);
    return rc;
}

