#include "pose_json.h"

#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void sf_pose_json_free(sf_pose_json *p)
{
    free(p->strokes);
    free(p->points);
    free(p->fixed);
    free(p->base);
    free(p->pinned);
    free(p->labels);
    free(p->dragged);
    memset(p, 0, sizeof *p);
}

/* A JSON array of exactly n finite numbers into out. */
static int numbers(const json_t *a, int n, double *out)
{
    if (!json_is_array(a) || (int)json_array_size(a) != n)
        return 0;
    for (int i = 0; i < n; i++) {
        const json_t *v = json_array_get(a, i);
        if (!json_is_number(v))
            return 0;
        out[i] = json_number_value(v);
        if (!isfinite(out[i]))
            return 0;
    }
    return 1;
}

static sf_code parse_view(const json_t *v, sf_view *view, sf_error *err)
{
    if (!v)
        return sf_view_named("front", view, err);
    if (json_is_string(v))
        return sf_view_named(json_string_value(v), view, err);
    double r[3], u[3];
    if (json_is_object(v) && numbers(json_object_get(v, "right"), 3, r) &&
        numbers(json_object_get(v, "up"), 3, u))
        return sf_view_from_axes(r, u, view, err);
    return sf_fail(err, SF_ERR_INVALID,
                   "\"view\" must be a name or {\"right\": [x,y,z], \"up\": [x,y,z]}");
}

static sf_code parse_strokes(const json_t *a, sf_pose_json *out, sf_error *err)
{
    if (!a)
        return SF_OK;
    if (!json_is_array(a))
        return sf_fail(err, SF_ERR_INVALID, "\"strokes\" must be an array of strokes");
    size_t n = json_array_size(a), total = 0;
    if (n > SF_MAX_STROKES)
        return sf_fail(err, SF_ERR_INVALID, "at most %d strokes per request (got %zu)",
                       SF_MAX_STROKES, n);
    for (size_t s = 0; s < n; s++) {
        const json_t *st = json_array_get(a, s);
        if (!json_is_array(st))
            return sf_fail(err, SF_ERR_INVALID, "stroke %zu must be an array of [u, v] points", s);
        if (json_array_size(st) > SF_STROKE_MAX_POINTS)
            return sf_fail(err, SF_ERR_INVALID, "stroke %zu: a stroke has at most %d points (has %zu)",
                           s, SF_STROKE_MAX_POINTS, json_array_size(st));
        total += json_array_size(st);
    }
    out->strokes = calloc(n + 1, sizeof *out->strokes);
    out->points = malloc(sizeof *out->points * 2 * (total + 1));
    if (!out->strokes || !out->points)
        return sf_fail(err, SF_ERR_NOMEM, "out of memory");
    size_t at = 0;
    for (size_t s = 0; s < n; s++) {
        const json_t *st = json_array_get(a, s);
        out->strokes[s].n = (int)json_array_size(st);
        out->strokes[s].uv = out->points + 2 * at;
        for (size_t i = 0; i < json_array_size(st); i++, at++)
            if (!numbers(json_array_get(st, i), 2, out->points + 2 * at))
                return sf_fail(err, SF_ERR_INVALID,
                               "stroke %zu point %zu must be [u, v] with finite numbers", s, i);
    }
    out->req.n_strokes = (int)n;
    out->req.strokes = out->strokes;
    return SF_OK;
}

static sf_code parse_rest(const json_t *v, sf_rest *rest, sf_error *err)
{
    const char *s = json_string_value(v);
    if (!v)
        return SF_OK;
    if (s && !strcmp(s, "keep"))
        *rest = SF_REST_KEEP;
    else if (s && !strcmp(s, "infer"))
        *rest = SF_REST_INFER;
    else
        return sf_fail(err, SF_ERR_INVALID, "\"rest\" must be \"keep\" or \"infer\"");
    return SF_OK;
}

/* A training pose by name, or every FP by id. */
static sf_code parse_base(const json_t *v, const sf_model *m, sf_pose_json *out, sf_error *err)
{
    if (!v)
        return SF_OK;
    const sf_character *c = &m->character;
    size_t n3 = 3 * (size_t)c->n_features;
    if (!(out->base = malloc(sizeof *out->base * n3)))
        return sf_fail(err, SF_ERR_NOMEM, "out of memory");
    if (json_is_string(v)) {
        const char *name = json_string_value(v);
        for (int p = 0; p < c->n_poses; p++)
            if (!strcmp(c->pose_names[p], name)) {
                memcpy(out->base, m->fp_poses + (size_t)p * n3, sizeof *out->base * n3);
                out->req.base = out->base;
                return SF_OK;
            }
        return sf_fail(err, SF_ERR_INVALID,
                       "\"base\": no pose named \"%.32s\" (GET /v1/characters lists them)", name);
    }
    if (!json_is_object(v))
        return sf_fail(err, SF_ERR_INVALID,
                       "\"base\" must be a pose name or {\"id\": [x,y,z], ...} with every FP");
    unsigned char *seen = calloc((size_t)c->n_features, 1);
    if (!seen)
        return sf_fail(err, SF_ERR_NOMEM, "out of memory");
    const char *key;
    const json_t *xyz;
    sf_code rc = SF_OK;
    json_object_foreach((json_t *)v, key, xyz) {
        int f = sf_model_feature_index(m, key);
        if (f < 0) {
            rc = sf_fail(err, SF_ERR_INVALID, "\"base\": unknown feature point id \"%.32s\"", key);
            break;
        }
        if (!numbers(xyz, 3, out->base + 3 * f)) {
            rc = sf_fail(err, SF_ERR_INVALID,
                         "\"base\": feature point \"%.32s\" must be [x, y, z] with finite numbers",
                         key);
            break;
        }
        seen[f] = 1;
    }
    for (int f = 0; rc == SF_OK && f < c->n_features; f++)
        if (!seen[f])
            rc = sf_fail(err, SF_ERR_INVALID, "\"base\" lacks feature point %s: a base gives every FP",
                         c->features[f].id);
    free(seen);
    if (rc == SF_OK)
        out->req.base = out->base;
    return rc;
}

/* FP ids, or region names (regions.h) for all of a region's FPs. */
sf_code sf_pose_json_fp_set(const json_t *v, const sf_model *m, const char *key,
                            unsigned char *mask, sf_error *err)
{
    if (!json_is_array(v))
        return sf_fail(err, SF_ERR_INVALID, "\"%s\" must be an array of FP ids or region names",
                       key);
    for (size_t i = 0; i < json_array_size(v); i++) {
        const char *name = json_string_value(json_array_get(v, i));
        int f = name ? sf_model_feature_index(m, name) : -1;
        int r = name && f < 0 ? sf_regions_find(&m->regions, name) : -1;
        if (f >= 0) {
            mask[f] = 1;
        } else if (r >= 0) {
            for (int k = 0; k < m->regions.r[r].n_fps; k++)
                mask[m->regions.r[r].fps[k]] = 1;
        } else {
            char names[256] = "";
            for (int k = 0; k < m->regions.n; k++)
                snprintf(names + strlen(names), sizeof names - strlen(names), "%s%s",
                         k ? ", " : "", m->regions.r[k].name);
            return name ? sf_fail(err, SF_ERR_INVALID,
                                  "\"%s\": \"%.32s\" is neither an FP id nor a region (%s)",
                                  key, name, names)
                        : sf_fail(err, SF_ERR_INVALID, "\"%s\" entry %zu must be a string", key,
                                  i);
        }
    }
    return SF_OK;
}

static sf_code parse_pins(const json_t *v, const sf_model *m, sf_pose_json *out, sf_error *err)
{
    if (!v)
        return SF_OK;
    if (!(out->pinned = calloc((size_t)m->character.n_features, 1)))
        return sf_fail(err, SF_ERR_NOMEM, "out of memory");
    out->req.pinned = out->pinned;
    return sf_pose_json_fp_set(v, m, "pins", out->pinned, err);
}

/* FPs moved by hand: {"8.3": [u, v], ...} in the request's view. */
static sf_code parse_drag(const json_t *o, const sf_model *m, sf_pose_json *out, sf_error *err)
{
    if (!o)
        return SF_OK;
    if (!json_is_object(o) || json_object_size(o) == 0)
        return sf_fail(err, SF_ERR_INVALID, "\"drag\" must be an object {\"id\": [u, v], ...}");
    if (!(out->dragged = calloc(json_object_size(o), sizeof *out->dragged)))
        return sf_fail(err, SF_ERR_NOMEM, "out of memory");
    const char *key;
    const json_t *v;
    json_object_foreach((json_t *)o, key, v) {
        int f = sf_model_feature_index(m, key);
        if (f < 0)
            return sf_fail(err, SF_ERR_INVALID, "\"drag\": unknown feature point id \"%.32s\"", key);
        sf_dragged_fp *d = &out->dragged[out->req.n_dragged++];
        d->feature = f;
        if (!numbers(v, 2, d->uv) || fabs(d->uv[0]) > SF_MAX_COORD_CM ||
            fabs(d->uv[1]) > SF_MAX_COORD_CM)
            return sf_fail(err, SF_ERR_INVALID,
                           "\"drag\": \"%.32s\" must be [u, v], finite and within %g cm", key,
                           SF_MAX_COORD_CM);
    }
    out->req.dragged = out->dragged;
    return SF_OK;
}

sf_code sf_pose_json_reading(const json_t *e, const sf_model *m, const char *what,
                             sf_reading *r, sf_error *err)
{
    const sf_character *c = &m->character;
    r->group = -1;
    if (json_is_null(e))
        return SF_OK;
    const char *key;
    const json_t *x;
    if (json_is_object(e)) {
        json_object_foreach((json_t *)e, key, x) {
            if (strcmp(key, "group") && strcmp(key, "first") && strcmp(key, "last"))
                return sf_fail(err, SF_ERR_INVALID, "%s: unknown key \"%.32s\" (group, first, last)",
                               what, key);
        }
    }
    const char *group = json_string_value(json_object_get(e, "group"));
    const char *first = json_string_value(json_object_get(e, "first"));
    const char *last = json_string_value(json_object_get(e, "last"));
    if (!json_is_object(e) || !group || !first || !last)
        return sf_fail(err, SF_ERR_INVALID,
                       "%s must be null or {\"group\": name, \"first\": FP id, \"last\": FP id}",
                       what);
    for (int g = 0; g < c->n_groups && r->group < 0; g++)
        if (!strcmp(c->groups[g].name, group))
            r->group = g;
    if (r->group < 0)
        return sf_fail(err, SF_ERR_INVALID, "%s: unknown group \"%.32s\"", what, group);
    r->first = sf_model_feature_index(m, first);
    r->last = sf_model_feature_index(m, last);
    if (r->first < 0 || r->last < 0)
        return sf_fail(err, SF_ERR_INVALID, "%s: unknown feature point id \"%.32s\"", what,
                       r->first < 0 ? first : last);
    return SF_OK;
}

/* One forced reading per stroke: {"group", "first", "last"} or null. */
static sf_code parse_labels(const json_t *v, const sf_model *m, sf_pose_json *out, sf_error *err)
{
    if (!v)
        return SF_OK;
    if (!json_is_array(v))
        return sf_fail(err, SF_ERR_INVALID, "\"labels\" must be an array with an entry per stroke");
    if ((int)json_array_size(v) != out->req.n_strokes)
        return sf_fail(err, SF_ERR_INVALID, "\"labels\" has %zu entries for %d strokes: one per stroke",
                       json_array_size(v), out->req.n_strokes);
    if (!(out->labels = calloc(json_array_size(v) + 1, sizeof *out->labels)))
        return sf_fail(err, SF_ERR_NOMEM, "out of memory");
    for (size_t i = 0; i < json_array_size(v); i++) {
        char what[48];
        snprintf(what, sizeof what, "\"labels\" entry %zu", i);
        sf_code rc = sf_pose_json_reading(json_array_get(v, i), m, what, &out->labels[i], err);
        if (rc != SF_OK)
            return rc;
    }
    out->req.labels = out->labels;
    return SF_OK;
}

static sf_code parse_fixed(const json_t *o, const sf_model *m, sf_pose_json *out,
                           sf_error *err)
{
    if (!o)
        return SF_OK;
    if (!json_is_object(o))
        return sf_fail(err, SF_ERR_INVALID,
                       "\"feature_points\" must be an object {\"id\": [x,y,z], ...}");
    out->fixed = calloc(json_object_size(o) + 1, sizeof *out->fixed);
    if (!out->fixed)
        return sf_fail(err, SF_ERR_NOMEM, "out of memory");
    const char *key;
    const json_t *v;
    json_object_foreach((json_t *)o, key, v) {
        int f = sf_model_feature_index(m, key);
        if (f < 0)
            return sf_fail(err, SF_ERR_INVALID, "unknown feature point id \"%.32s\"", key);
        sf_fixed_fp *fx = &out->fixed[out->req.n_fixed++];
        fx->feature = f;
        if (!numbers(v, 3, fx->xyz))
            return sf_fail(err, SF_ERR_INVALID,
                           "feature point \"%.32s\" must be [x, y, z] with finite numbers", key);
    }
    out->req.fixed = out->fixed;
    return SF_OK;
}

static int is_extra(const char *key, const char *const *extra)
{
    for (; extra && *extra; extra++)
        if (!strcmp(key, *extra))
            return 1;
    return 0;
}

sf_code sf_pose_json_parse(const char *text, size_t len, const sf_model *m,
                           sf_pose_json *out, sf_error *err)
{
    memset(out, 0, sizeof *out);
    json_error_t je;
    json_t *root = json_loadb(text, len, SF_JSON_DECODE_FLAGS, &je);
    if (!root)
        return sf_fail(err, SF_ERR_INVALID, "bad JSON at line %d column %d: %s", je.line,
                       je.column, je.text);
    sf_code rc = sf_pose_json_parse_object(root, m, NULL, out, err);
    json_decref(root);
    return rc;
}

sf_code sf_pose_json_parse_object(const json_t *root, const sf_model *m,
                                  const char *const *extra_keys, sf_pose_json *out, sf_error *err)
{
    memset(out, 0, sizeof *out);
    sf_code rc = SF_OK;
    if (!json_is_object(root)) {
        rc = sf_fail(err, SF_ERR_INVALID, "the request must be a JSON object");
        goto done;
    }
    const char *key;
    json_t *v;
    json_object_foreach((json_t *)root, key, v) {
        if (is_extra(key, extra_keys))
            continue;
        if (strcmp(key, "view") && strcmp(key, "method") && strcmp(key, "strokes") &&
            strcmp(key, "feature_points") && strcmp(key, "rest") && strcmp(key, "base") &&
            strcmp(key, "pins") && strcmp(key, "labels") && strcmp(key, "drag")) {
            rc = sf_fail(err, SF_ERR_INVALID,
                         "unknown key \"%.32s\" (view, method, strokes, feature_points, drag, "
                         "rest, base, pins, labels)", key);
            goto done;
        }
    }
    const json_t *method = json_object_get(root, "method");
    if (method && !json_is_string(method)) {
        rc = sf_fail(err, SF_ERR_INVALID, "\"method\" must be \"default\" or \"paper\"");
        goto done;
    }
    if ((method && (rc = sf_method_parse(json_string_value(method), &out->req.method, err)) != SF_OK) ||
        (rc = parse_view(json_object_get(root, "view"), &out->req.view, err)) != SF_OK ||
        (rc = parse_strokes(json_object_get(root, "strokes"), out, err)) != SF_OK ||
        (rc = parse_fixed(json_object_get(root, "feature_points"), m, out, err)) != SF_OK ||
        (rc = parse_drag(json_object_get(root, "drag"), m, out, err)) != SF_OK ||
        (rc = parse_rest(json_object_get(root, "rest"), &out->req.rest, err)) != SF_OK ||
        (rc = parse_base(json_object_get(root, "base"), m, out, err)) != SF_OK ||
        (rc = parse_pins(json_object_get(root, "pins"), m, out, err)) != SF_OK ||
        (rc = parse_labels(json_object_get(root, "labels"), m, out, err)) != SF_OK)
        goto done;
    if (out->req.pinned && sf_pose_rest(&out->req) != SF_REST_KEEP) {
        rc = sf_fail(err, SF_ERR_INVALID, "\"pins\" hold FPs where the base has them: they need "
                                          "\"rest\": \"keep\" (or a \"base\")");
        goto done;
    }
    if (out->req.n_strokes == 0 && out->req.n_fixed == 0 && out->req.n_dragged == 0)
        rc = sf_fail(err, SF_ERR_INVALID,
                     "a request needs \"strokes\", \"feature_points\" or \"drag\"");
done:
    if (rc != SF_OK)
        sf_pose_json_free(out);
    return rc;
}
