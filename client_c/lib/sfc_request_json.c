/* Pose requests from the JSON files of `sketchface pose` (server/pose_json.h),
 * checked the same way, with FP ids mapped through the server's FP table. */
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sfc_internal.h"

void sfc_pose_json_free(sfc_pose_json *p)
{
    if (!p)
        return;
    sfc_arena_free(p->storage_);
    memset(p, 0, sizeof *p);
}

void sfc_request_set_view(sfp_pose_request *req, const char *name)
{
    req->view_kind = SFP_VIEW_NAMED;
    req->view_name.s = name;
    size_t n = strlen(name);
    req->view_name.len = (uint16_t)(n > SFP_MAX_STRING ? SFP_MAX_STRING : n);
}

int sfc_method_parse(const char *name)
{
    if (strcmp(name, "default") == 0)
        return 0;
    if (strcmp(name, "paper") == 0)
        return 1;
    return -1;
}

/* A JSON array of exactly n finite numbers that stay finite as floats. */
static int numbers(const json_t *a, int n, float *out)
{
    if (!json_is_array(a) || (int)json_array_size(a) != n)
        return 0;
    for (int i = 0; i < n; i++) {
        const json_t *v = json_array_get(a, i);
        if (!json_is_number(v))
            return 0;
        out[i] = (float)json_number_value(v);
        if (!isfinite(out[i]))
            return 0;
    }
    return 1;
}

static sfc_code parse_view(const json_t *v, sfp_pose_request *r, sfc_arena **a, sfc_error *err)
{
    if (!v || json_is_string(v)) {
        const char *name = v ? json_string_value(v) : "front";
        size_t n = strlen(name);
        if (n > 255)
            return sfc_fail(err, SFC_ERR_INVALID, "\"view\" name over 255 bytes");
        char *s = sfc_arena_strndup(a, name, n);
        if (!s)
            return sfc_fail(err, SFC_ERR_NOMEM, "out of memory");
        sfc_request_set_view(r, s);
        return SFC_OK;
    }
    if (json_is_object(v) && numbers(json_object_get(v, "right"), 3, r->right) &&
        numbers(json_object_get(v, "up"), 3, r->up)) {
        r->view_kind = SFP_VIEW_AXES;
        r->view_name.s = "";
        r->view_name.len = 0;
        return SFC_OK;
    }
    return sfc_fail(err, SFC_ERR_INVALID,
                    "\"view\" must be a name or {\"right\": [x,y,z], \"up\": [x,y,z]}");
}

static sfc_code parse_strokes(const json_t *arr, sfp_pose_request *r, sfc_arena **a,
                              sfc_error *err)
{
    if (!arr)
        return SFC_OK;
    if (!json_is_array(arr))
        return sfc_fail(err, SFC_ERR_INVALID, "\"strokes\" must be an array of strokes");
    size_t n = json_array_size(arr), total = 0;
    if (n > 65535)
        return sfc_fail(err, SFC_ERR_INVALID, "too many strokes (%zu)", n);
    for (size_t s = 0; s < n; s++) {
        const json_t *st = json_array_get(arr, s);
        if (!json_is_array(st))
            return sfc_fail(err, SFC_ERR_INVALID, "stroke %zu must be an array of [u, v] points",
                            s);
        total += json_array_size(st);
    }
    sfp_stroke *strokes = sfc_arena_alloc(a, sizeof *strokes * (n + 1));
    float *uv = sfc_arena_alloc(a, sizeof *uv * 2 * (total + 1));
    if (!strokes || !uv)
        return sfc_fail(err, SFC_ERR_NOMEM, "out of memory");
    for (size_t s = 0; s < n; s++) {
        const json_t *st = json_array_get(arr, s);
        strokes[s].n = (uint32_t)json_array_size(st);
        strokes[s].uv = uv;
        for (size_t i = 0; i < json_array_size(st); i++, uv += 2)
            if (!numbers(json_array_get(st, i), 2, uv))
                return sfc_fail(err, SFC_ERR_INVALID,
                                "stroke %zu point %zu must be [u, v] with finite numbers", s, i);
    }
    r->n_strokes = (uint16_t)n;
    r->strokes = strokes;
    return SFC_OK;
}

/* "drag": {"8.3": [u, v], ...}: FPs put at points of the view (protocol
 * version 3). */
static sfc_code parse_drag(const json_t *o, const sfc_character *ch, sfp_pose_request *r,
                           sfc_arena **a, sfc_error *err)
{
    if (!o)
        return SFC_OK;
    if (!json_is_object(o) || json_object_size(o) == 0 || json_object_size(o) > 65535)
        return sfc_fail(err, SFC_ERR_INVALID, "\"drag\" must be an object {\"id\": [u, v], ...}");
    if (!ch)
        return sfc_fail(err, SFC_ERR_INVALID,
                        "dragged feature points need the character's FP table");
    sfp_dragged_fp *d = sfc_arena_alloc(a, sizeof *d * json_object_size(o));
    if (!d)
        return sfc_fail(err, SFC_ERR_NOMEM, "out of memory");
    const char *key;
    json_t *v;
    json_object_foreach((json_t *)o, key, v) {
        int f = sfc_feature_index(ch, key);
        if (f < 0)
            return sfc_fail(err, SFC_ERR_INVALID,
                            "\"drag\": unknown feature point id \"%.32s\" for %s", key, ch->id);
        sfp_dragged_fp *x = &d[r->n_dragged++];
        x->feature = (uint16_t)f;
        if (!numbers(v, 2, x->uv))
            return sfc_fail(err, SFC_ERR_INVALID, "\"drag\": \"%.32s\" must be [u, v], finite",
                            key);
    }
    r->dragged = d;
    return SFC_OK;
}

static sfc_code parse_fixed(const json_t *o, const sfc_character *ch, sfp_pose_request *r,
                            sfc_arena **a, sfc_error *err)
{
    if (!o)
        return SFC_OK;
    if (!json_is_object(o))
        return sfc_fail(err, SFC_ERR_INVALID,
                        "\"feature_points\" must be an object {\"id\": [x,y,z], ...}");
    if (json_object_size(o) > 65535)
        return sfc_fail(err, SFC_ERR_INVALID, "too many feature points");
    if (!ch && json_object_size(o) > 0)
        return sfc_fail(err, SFC_ERR_INVALID, "feature points need the character's FP table");
    sfp_fixed_fp *fixed = sfc_arena_alloc(a, sizeof *fixed * (json_object_size(o) + 1));
    if (!fixed)
        return sfc_fail(err, SFC_ERR_NOMEM, "out of memory");
    const char *key;
    json_t *v;
    json_object_foreach((json_t *)o, key, v) {
        int f = sfc_feature_index(ch, key);
        if (f < 0)
            return sfc_fail(err, SFC_ERR_INVALID, "unknown feature point id \"%.32s\" for %s",
                            key, ch->id);
        sfp_fixed_fp *fx = &fixed[r->n_fixed++];
        fx->feature = (uint16_t)f;
        if (!numbers(v, 3, fx->xyz))
            return sfc_fail(err, SFC_ERR_INVALID,
                            "feature point \"%.32s\" must be [x, y, z] with finite numbers", key);
    }
    r->fixed = fixed;
    return SFC_OK;
}

static sfc_code parse_rest(const json_t *v, sfp_pose_request *r, sfc_error *err)
{
    const char *s = json_string_value(v);
    if (!v)
        return SFC_OK;
    if (s && !strcmp(s, "keep"))
        r->rest = SFP_REST_KEEP;
    else if (s && !strcmp(s, "infer"))
        r->rest = SFP_REST_INFER;
    else
        return sfc_fail(err, SFC_ERR_INVALID, "\"rest\" must be \"keep\" or \"infer\"");
    return SFC_OK;
}

/* A training pose by name (the server checks it), or every FP by id. */
static sfc_code parse_base(const json_t *v, const sfc_character *ch, sfp_pose_request *r,
                           sfc_arena **a, sfc_error *err)
{
    if (!v)
        return SFC_OK;
    if (json_is_string(v)) {
        size_t n = json_string_length(v);
        char *name = n <= SFP_MAX_STRING ? sfc_arena_strndup(a, json_string_value(v), n) : NULL;
        if (!name)
            return n > SFP_MAX_STRING ? sfc_fail(err, SFC_ERR_INVALID, "\"base\" name too long")
                                      : sfc_fail(err, SFC_ERR_NOMEM, "out of memory");
        r->base_kind = SFP_BASE_POSE;
        r->base_pose.s = name;
        r->base_pose.len = (uint16_t)n;
        return SFC_OK;
    }
    if (!json_is_object(v))
        return sfc_fail(err, SFC_ERR_INVALID,
                        "\"base\" must be a pose name or {\"id\": [x,y,z], ...} with every FP");
    if (!ch)
        return sfc_fail(err, SFC_ERR_INVALID, "a base of FPs needs the character's FP table");
    float *fps = sfc_arena_alloc(a, sizeof *fps * 3 * ((size_t)ch->n_features + 1));
    unsigned char *seen = sfc_arena_alloc(a, (size_t)ch->n_features + 1);
    if (!fps || !seen)
        return sfc_fail(err, SFC_ERR_NOMEM, "out of memory");
    const char *key;
    json_t *xyz;
    json_object_foreach((json_t *)v, key, xyz) {
        int f = sfc_feature_index(ch, key);
        if (f < 0)
            return sfc_fail(err, SFC_ERR_INVALID, "\"base\": unknown feature point id \"%.32s\"",
                            key);
        if (!numbers(xyz, 3, fps + 3 * f))
            return sfc_fail(err, SFC_ERR_INVALID,
                            "\"base\": feature point \"%.32s\" must be [x, y, z] with finite numbers",
                            key);
        seen[f] = 1;
    }
    for (int f = 0; f < ch->n_features; f++)
        if (!seen[f])
            return sfc_fail(err, SFC_ERR_INVALID,
                            "\"base\" lacks feature point %s: a base gives every FP",
                            ch->features[f].id);
    r->base_kind = SFP_BASE_FPS;
    r->n_base = (uint16_t)ch->n_features;
    r->base_fps = fps;
    return SFC_OK;
}

/* FP ids (mapped to indices) or region names (sent as names; the server
 * knows the regions). */
static sfc_code parse_pins(const json_t *v, const sfc_character *ch, sfp_pose_request *r,
                           sfc_arena **a, sfc_error *err)
{
    if (!v)
        return SFC_OK;
    if (!json_is_array(v))
        return sfc_fail(err, SFC_ERR_INVALID, "\"pins\" must be an array of FP ids or region names");
    size_t n = json_array_size(v);
    if (n > 65535)
        return sfc_fail(err, SFC_ERR_INVALID, "too many pins (%zu)", n);
    uint16_t *pins = sfc_arena_alloc(a, sizeof *pins * (n + 1));
    sfp_str *regions = sfc_arena_alloc(a, sizeof *regions * (n + 1));
    if (!pins || !regions)
        return sfc_fail(err, SFC_ERR_NOMEM, "out of memory");
    for (size_t i = 0; i < n; i++) {
        const json_t *e = json_array_get(v, i);
        const char *name = json_string_value(e);
        if (!name)
            return sfc_fail(err, SFC_ERR_INVALID, "\"pins\" entry %zu must be a string", i);
        int f = ch ? sfc_feature_index(ch, name) : -1;
        if (f >= 0) {
            pins[r->n_pins++] = (uint16_t)f;
            continue;
        }
        size_t len = json_string_length(e);
        char *s = len <= 255 ? sfc_arena_strndup(a, name, len) : NULL;
        if (!s)
            return len > 255 ? sfc_fail(err, SFC_ERR_INVALID, "\"pins\" entry %zu over 255 bytes", i)
                             : sfc_fail(err, SFC_ERR_NOMEM, "out of memory");
        regions[r->n_pin_regions].s = s;
        regions[r->n_pin_regions++].len = (uint16_t)len;
    }
    r->pins = pins;
    r->pin_regions = regions;
    return SFC_OK;
}

sfc_code sfc_pose_json_parse(const char *text, size_t len, const sfc_character *ch,
                             sfc_pose_json *out, sfc_error *err)
{
    memset(out, 0, sizeof *out);
    json_error_t je;
    json_t *root = json_loadb(text, len, JSON_REJECT_DUPLICATES, &je);
    if (!root)
        return sfc_fail(err, SFC_ERR_INVALID, "bad JSON at line %d column %d: %s", je.line,
                        je.column, je.text);
    sfc_arena *a = NULL;
    sfp_pose_request *r = &out->req;
    sfc_code rc = SFC_OK;
    if (!json_is_object(root)) {
        rc = sfc_fail(err, SFC_ERR_INVALID, "the request must be a JSON object");
        goto done;
    }
    const char *key;
    json_t *v;
    json_object_foreach(root, key, v) {
        if (strcmp(key, "view") && strcmp(key, "method") && strcmp(key, "strokes") &&
            strcmp(key, "feature_points") && strcmp(key, "rest") && strcmp(key, "base") &&
            strcmp(key, "pins") && strcmp(key, "drag")) {
            rc = sfc_fail(err, SFC_ERR_INVALID,
                          "unknown key \"%.32s\" (view, method, strokes, feature_points, drag, "
                          "rest, base, pins)", key);
            goto done;
        }
    }
    const json_t *method = json_object_get(root, "method");
    int m = method && json_is_string(method) ? sfc_method_parse(json_string_value(method)) : 0;
    if ((method && !json_is_string(method)) || m < 0) {
        rc = sfc_fail(err, SFC_ERR_INVALID, "\"method\" must be \"default\" or \"paper\"");
        goto done;
    }
    r->method = (uint8_t)m;
    r->mesh_format = SFP_MESH_DRACO;
    const char *cid = ch ? ch->id : "";
    if (!(r->character.s = sfc_arena_strndup(&a, cid, strlen(cid)))) {
        rc = sfc_fail(err, SFC_ERR_NOMEM, "out of memory");
        goto done;
    }
    r->character.len = (uint16_t)strlen(cid);
    if ((rc = parse_view(json_object_get(root, "view"), r, &a, err)) != SFC_OK ||
        (rc = parse_strokes(json_object_get(root, "strokes"), r, &a, err)) != SFC_OK ||
        (rc = parse_fixed(json_object_get(root, "feature_points"), ch, r, &a, err)) != SFC_OK ||
        (rc = parse_drag(json_object_get(root, "drag"), ch, r, &a, err)) != SFC_OK ||
        (rc = parse_rest(json_object_get(root, "rest"), r, err)) != SFC_OK ||
        (rc = parse_base(json_object_get(root, "base"), ch, r, &a, err)) != SFC_OK ||
        (rc = parse_pins(json_object_get(root, "pins"), ch, r, &a, err)) != SFC_OK)
        goto done;
    if ((r->n_pins || r->n_pin_regions) &&
        !(r->rest == SFP_REST_KEEP || (r->rest == SFP_REST_DEFAULT && r->base_kind))) {
        rc = sfc_fail(err, SFC_ERR_INVALID, "\"pins\" hold FPs where the base has them: they need "
                                            "\"rest\": \"keep\" (or a \"base\")");
        goto done;
    }
    if (r->n_strokes == 0 && r->n_fixed == 0 && r->n_dragged == 0)
        rc = sfc_fail(err, SFC_ERR_INVALID,
                      "a request needs \"strokes\", \"feature_points\" or \"drag\"");
done:
    json_decref(root);
    if (rc != SFC_OK) {
        sfc_arena_free(a);
        memset(out, 0, sizeof *out);
    } else {
        out->storage_ = a;
    }
    return rc;
}

char *sfc_read_file(const char *path, size_t *len)
{
    FILE *f = strcmp(path, "-") == 0 ? stdin : fopen(path, "rb");
    if (!f)
        return NULL;
    size_t cap = 1 << 16, n = 0;
    char *buf = malloc(cap);
    for (size_t got; buf && (got = fread(buf + n, 1, cap - n, f)) > 0;) {
        n += got;
        if (n == cap) {
            char *nb = cap < (1u << 28) ? realloc(buf, cap *= 2) : NULL;
            if (!nb)
                free(buf);
            buf = nb;
        }
    }
    if (buf && ferror(f)) {
        free(buf);
        buf = NULL;
    }
    if (f != stdin)
        fclose(f);
    *len = n;
    return buf;
}
