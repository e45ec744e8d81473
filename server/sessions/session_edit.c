#include "session_edit.h"

#include <jansson.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

__attribute__((format(printf, 5, 6)))
static int refuse(sf_edit_error *err, json_t *ref, int status, const char *error,
                  const char *fmt, ...)
{
    err->status = status;
    err->error = error;
    err->ref = json_incref(ref);
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err->detail, sizeof err->detail, fmt, ap);
    va_end(ap);
    return -1;
}

static const struct {
    const char *type;
    sf_edit_kind kind;
} kinds[] = {
    {"stroke", SF_EDIT_INPUT},
    {"set_fps", SF_EDIT_INPUT},
    {"clear", SF_EDIT_CLEAR},
    {"undo", SF_EDIT_UNDO},
    {"redo", SF_EDIT_REDO},
    {"keyframe_add", SF_EDIT_KEYFRAME_ADD},
    {"keyframe_move", SF_EDIT_KEYFRAME_MOVE},
    {"keyframe_delete", SF_EDIT_KEYFRAME_DELETE},
    {"keyframe_set", SF_EDIT_KEYFRAME_SET},
    {"drag_fp", SF_EDIT_INPUT},
    {"pin", SF_EDIT_PIN},
    {"unpin", SF_EDIT_UNPIN},
    {"mirror", SF_EDIT_MIRROR},
    {"delete_stroke", SF_EDIT_DELETE_STROKE},
    {"relabel", SF_EDIT_RELABEL},
    {"save_pose", SF_EDIT_SAVE_POSE},
    {"apply_pose", SF_EDIT_APPLY_POSE},
    {"delete_pose", SF_EDIT_DELETE_POSE},
    {"rename_pose", SF_EDIT_RENAME_POSE},
};

/* A drag_fp message as the pose request it is: {"id", "to"} (one FP) or
 * {"fps": {id: [u, v]}} become "drag" (session_refusal keeps it keep).
 * "gesture" (a string or integer: one pointer drag) goes to ed. */
static const char *drag_request(json_t *doc, sf_edit *ed)
{
    json_t *g = json_object_get(doc, "gesture");
    if (json_is_string(g) && strlen(json_string_value(g)) < sizeof ed->gesture)
        snprintf(ed->gesture, sizeof ed->gesture, "%s", json_string_value(g));
    else if (json_is_integer(g))
        snprintf(ed->gesture, sizeof ed->gesture, "#%lld", (long long)json_integer_value(g));
    else if (g)
        return "\"gesture\" must be a string (under 40 bytes) or an integer";
    json_object_del(doc, "gesture");
    json_t *id = json_object_get(doc, "id"), *to = json_object_get(doc, "to");
    json_t *fps = json_object_get(doc, "fps");
    if (json_object_get(doc, "drag") || json_object_get(doc, "strokes") ||
        json_object_get(doc, "feature_points"))
        return "drag_fp takes \"id\" and \"to\", or \"fps\"";
    if (fps && !id && !to) {
        json_object_set(doc, "drag", fps);
    } else if (json_is_string(id) && to && !fps) {
        json_object_set_new(doc, "drag", json_pack("{s:O}", json_string_value(id), to));
    } else {
        return "drag_fp needs \"id\" and \"to\": [u, v], or \"fps\": {\"id\": [u, v], ...}";
    }
    json_object_del(doc, "id");
    json_object_del(doc, "to");
    json_object_del(doc, "fps");
    return NULL;
}

/* The keys of the edits that are not pose requests, each type's own. */
static int check_keys(const json_t *doc, const char *const *allowed, const char *type,
                      sf_edit_error *err, json_t *ref)
{
    const char *key;
    json_t *v;
    json_object_foreach((json_t *)doc, key, v) {
        int ok = !strcmp(key, "type") || !strcmp(key, "ref");
        for (int i = 0; allowed[i] && !ok; i++)
            ok = !strcmp(key, allowed[i]);
        if (!ok)
            return refuse(err, ref, 400, "bad edit", "%s: unknown key \"%.32s\"", type, key);
    }
    return 0;
}

/* The fields of pin, unpin, mirror, delete_stroke and the pose library. */
static int decode_tool(json_t *doc, const sf_entry *e, sf_edit *ed, sf_edit_error *err,
                       json_t *ref)
{
    static const char *const ids[] = {"ids", NULL}, *const to[] = {"to", NULL},
                             *const index[] = {"index", NULL}, *const name[] = {"name", NULL},
                             *const relabel[] = {"index", "label", NULL},
                             *const rename[] = {"name", "to", NULL};
    switch (ed->kind) {
    case SF_EDIT_PIN:
    case SF_EDIT_UNPIN: {
        if (check_keys(doc, ids, ed->type, err, ref))
            return -1;
        json_t *v = json_object_get(doc, "ids");
        if (!v || !json_array_size(v))
            return refuse(err, ref, 400, "bad edit", "%s needs \"ids\": FP ids or region names",
                          ed->type);
        if (!(ed->mask = calloc((size_t)e->model.character.n_features, 1)))
            return refuse(err, ref, 503, "edit refused", "out of memory");
        sf_error perr = {0};
        if (sf_pose_json_fp_set(v, &e->model, "ids", ed->mask, &perr) != SF_OK)
            return refuse(err, ref, 400, "bad edit", "%s", perr.message);
        return 0;
    }
    case SF_EDIT_MIRROR: {
        if (check_keys(doc, to, ed->type, err, ref))
            return -1;
        const char *side = json_string_value(json_object_get(doc, "to"));
        if (!side || (strcmp(side, "left") && strcmp(side, "right")))
            return refuse(err, ref, 400, "bad edit",
                          "mirror needs \"to\": \"left\" or \"right\" (the side that changes)");
        ed->to_left = !strcmp(side, "left");
        return 0;
    }
    case SF_EDIT_DELETE_STROKE:
    case SF_EDIT_RELABEL: {
        if (check_keys(doc, ed->kind == SF_EDIT_RELABEL ? relabel : index, ed->type, err, ref))
            return -1;
        sf_error perr = {0};
        if (ed->kind == SF_EDIT_RELABEL &&
            (!json_object_get(doc, "label") ||
             sf_pose_json_reading(json_object_get(doc, "label"), &e->model, "\"label\"",
                                  &ed->reading, &perr) != SF_OK))
            return refuse(err, ref, 400, "bad edit", "%s",
                          perr.message[0] ? perr.message
                                          : "relabel needs \"label\": {\"group\", \"first\", "
                                            "\"last\"} or null");
        json_t *v = json_object_get(doc, "index");
        if (!json_is_integer(v) || json_integer_value(v) < 0 ||
            json_integer_value(v) >= SF_MAX_STROKES)
            return refuse(err, ref, 400, "bad edit",
                          "%s needs \"index\": a stroke of the current input (0-%d)", ed->type,
                          SF_MAX_STROKES - 1);
        ed->index = (int)json_integer_value(v);
        return 0;
    }
    default: { /* the pose library */
        if (check_keys(doc, ed->kind == SF_EDIT_RENAME_POSE ? rename : name, ed->type, err, ref))
            return -1;
        for (int j = 0; j < 1 + (ed->kind == SF_EDIT_RENAME_POSE); j++) {
            const char *key = j ? "to" : "name";
            const char *n = json_string_value(json_object_get(doc, key));
            size_t len = n ? strlen(n) : 0;
            int control = 0;
            for (size_t i = 0; i < len; i++)
                control |= (unsigned char)n[i] < 0x20 || n[i] == 0x7f;
            if (!n || len == 0 || len >= sizeof ed->name || control)
                return refuse(err, ref, 400, "bad edit",
                              "%s needs \"%s\": 1 to %zu bytes, no control characters", ed->type,
                              key, sizeof ed->name - 1);
            memcpy(j ? ed->to : ed->name, n, len + 1);
        }
        return 0;
    }
    }
}

/* A ref, written out, is at most this long. */
#define MAX_REF_BYTES 200

/* A session's edit always edits the session's own pose. */
static const char base_refused[] =
    "\"base\" is for POST .../pose; a session edits its own current pose";

/* What a session refuses of a pose request, JSON or frame, or NULL: a base
 * (it edits its own pose), and drags with infer (a drag keeps the rest of
 * the face; an infer edit would pose its strokes in the drag's view). */
static const char *session_refusal(const sf_pose_request *req)
{
    if (req->base)
        return base_refused;
    if (req->n_dragged && req->rest == SF_REST_INFER)
        return "a drag keeps the rest of the face: \"rest\" may only be \"keep\"";
    return NULL;
}

/* A binary message: one POSE frame, strokes and/or fixed FPs. */
static int decode_frame(const unsigned char *data, size_t len, const sf_entry *e,
                        size_t max_frame, sf_edit *ed, sf_edit_error *err)
{
    sfp_header h;
    sfp_status st = sfp_header_decode(data, len, max_frame, &h);
    if (st == SFP_OK && (h.type != SFP_POSE || h.length != len - SFP_HEADER_SIZE))
        st = h.type != SFP_POSE ? SFP_UNKNOWN_TYPE : SFP_TRUNCATED;
    if (st == SFP_OK)
        st = sfp_decode_pose_request_version(data + SFP_HEADER_SIZE, h.length, h.version,
                                             &ed->frame);
    if (st != SFP_OK)
        return refuse(err, NULL, 400, "malformed frame", "%s", sfp_status_message(st));
    ed->have_frame = 1;
    if (ed->frame.rest == SFP_REST_DEFAULT) /* a session's default (its pose is the base) */
        ed->frame.rest = SFP_REST_KEEP;
    sf_error perr = {0};
    if (sf_frame_request_from(e, &ed->frame, &ed->fr, &perr) != SF_OK)
        return refuse(err, NULL, 400, "bad pose request", "%s", perr.message);
    ed->have_fr = 1;
    const char *refused = session_refusal(&ed->fr.req);
    if (refused)
        return refuse(err, NULL, 400, "bad edit", "%s", refused);
    ed->input = &ed->fr.req;
    ed->kind = SF_EDIT_INPUT;
    snprintf(ed->type, sizeof ed->type, "%s", ed->fr.req.n_strokes ? "stroke" : "set_fps");
    char payload[128];
    snprintf(payload, sizeof payload, "{\"frame\": \"POSE\", \"strokes\": %d, \"fixed\": %d}",
             ed->fr.req.n_strokes, ed->fr.req.n_fixed);
    ed->logged = strdup(payload);
    return 0;
}

/* The fields of keyframe_add, _move, _set and _delete. */
static int decode_keyframe(json_t *doc, sf_edit *ed, sf_edit_error *err, json_t *ref)
{
    json_t *jt = json_object_get(doc, "time"), *jid = json_object_get(doc, "id");
    json_t *pose = json_object_get(doc, "pose");
    if (ed->kind == SF_EDIT_KEYFRAME_ADD && pose) {
        const char *n = json_string_value(pose);
        if (!n || !n[0] || strlen(n) >= sizeof ed->name)
            return refuse(err, ref, 400, "edit refused", "\"pose\" must name a saved pose");
        snprintf(ed->name, sizeof ed->name, "%s", n);
    }
    ed->time = json_is_number(jt) ? json_number_value(jt) : -1;
    ed->key = json_is_integer(jid) ? (int64_t)json_integer_value(jid) : -1;
    json_t *in = json_object_get(doc, "interpolation"), *ea = json_object_get(doc, "ease");
    int interp = in ? sf_interp_parse(json_string_value(in)) : SF_INTERP_SPLINE;
    int ease = ea ? sf_ease_parse(json_string_value(ea)) : SF_EASE_NONE;
    if (interp < 0 || ease < 0)
        return refuse(err, ref, 400, "edit refused",
                      "\"interpolation\" is spline, linear or hold; \"ease\" none, in, out or "
                      "in_out");
    ed->has_timing = in || ea;
    ed->timing = (sf_key_timing){.interp = (unsigned char)interp, .ease = (unsigned char)ease};
    if (ed->kind == SF_EDIT_KEYFRAME_SET && !ed->has_timing)
        return refuse(err, ref, 400, "edit refused",
                      "keyframe_set needs \"interpolation\" or \"ease\"");
    if (ed->kind != SF_EDIT_KEYFRAME_DELETE && ed->kind != SF_EDIT_KEYFRAME_SET &&
        !(ed->time >= 0 && ed->time <= 3600))
        return refuse(err, ref, 400, "edit refused",
                      "\"time\" must be a number of seconds in 0-3600");
    return 0;
}

/* A text message: {"type": ..., "ref": ..., and the type's own keys}. */
static int decode_json(const unsigned char *data, size_t len, const sf_entry *e, sf_edit *ed,
                       sf_edit_error *err)
{
    json_error_t je;
    json_t *doc = json_loadb((const char *)data, len, SF_JSON_DECODE_FLAGS, &je);
    const char *type = doc ? json_string_value(json_object_get(doc, "type")) : NULL;
    json_t *ref = doc ? json_object_get(doc, "ref") : NULL;
    int rc = -1;
    if (!type) {
        refuse(err, ref, 400, "bad message", "%s",
               doc ? "a message needs a \"type\"" : "not valid JSON");
        goto done;
    }
    size_t k = 0;
    while (k < sizeof kinds / sizeof *kinds && strcmp(type, kinds[k].type))
        k++;
    if (k == sizeof kinds / sizeof *kinds) {
        json_t *jt = json_object_get(doc, "time");
        double t = json_is_number(jt) ? json_number_value(jt) : -1;
        refuse(err, ref, 400, "edit refused", "%s",
               strncmp(type, "keyframe_", 9)
                   ? "unknown edit type (stroke, set_fps, drag_fp, clear, undo, redo, pin, unpin, "
                     "mirror, delete_stroke, relabel, save_pose, apply_pose, rename_pose, "
                     "delete_pose, keyframe_add, keyframe_move, keyframe_set, keyframe_delete)"
               : !(t >= 0 && t <= 3600) ? "\"time\" must be a number of seconds in 0-3600"
                                        : "unknown keyframe edit");
        goto done;
    }
    ed->kind = kinds[k].kind;
    snprintf(ed->type, sizeof ed->type, "%s", type);
    /* The ref comes back in answers and goes into the log: a handle, not a payload. */
    char *ref_text = ref ? json_dumps(ref, JSON_COMPACT | JSON_ENCODE_ANY) : NULL;
    size_t ref_len = ref_text ? strlen(ref_text) : 0;
    free(ref_text);
    if (ref_len > MAX_REF_BYTES) {
        refuse(err, NULL, 400, "bad message", "\"ref\" is %zu bytes written out; at most %d",
               ref_len, MAX_REF_BYTES);
        goto done;
    }
    static const char *const plain[] = {NULL}, *const undo[] = {"scope", NULL},
                             *const keyframe[] = {"time", "id", "pose", "interpolation", "ease",
                                                  NULL};
    if ((ed->kind == SF_EDIT_CLEAR || ed->kind == SF_EDIT_REDO) &&
        check_keys(doc, plain, ed->type, err, ref))
        goto done;
    if (ed->kind == SF_EDIT_UNDO && check_keys(doc, undo, ed->type, err, ref))
        goto done;
    if (ed->kind >= SF_EDIT_KEYFRAME_ADD && ed->kind <= SF_EDIT_KEYFRAME_SET &&
        check_keys(doc, keyframe, ed->type, err, ref))
        goto done;
    if (ed->kind == SF_EDIT_INPUT) {
        /* The pose request's own keys, as in POST .../pose. */
        static const char *const message_keys[] = {"type", "ref", NULL};
        sf_error perr = {0};
        const char *bad_drag = !strcmp(type, "drag_fp") ? drag_request(doc, ed) : NULL;
        if (bad_drag) {
            refuse(err, ref, 400, "bad edit", "%s", bad_drag);
            goto done;
        }
        /* A session's default (its pose is the base), before the request's
         * own rules (pins need keep). */
        if (!json_object_get(doc, "rest"))
            json_object_set_new(doc, "rest", json_string("keep"));
        if (sf_pose_json_parse_object(doc, &e->model, message_keys, &ed->pj, &perr) != SF_OK) {
            refuse(err, ref, 400, "bad edit", "%s", perr.message);
            goto done;
        }
        ed->have_pj = 1;
        ed->input = &ed->pj.req;
        const char *refused = session_refusal(&ed->pj.req);
        if (refused) {
            refuse(err, ref, 400, "bad edit", "%s", refused);
            goto done;
        }
    } else if (ed->kind == SF_EDIT_UNDO && json_object_get(doc, "scope")) {
        const char *scope = json_string_value(json_object_get(doc, "scope"));
        ed->scope = !scope ? -1 : !strcmp(scope, "pose") ? 1 : !strcmp(scope, "keyframes") ? 2 : -1;
        if (ed->scope < 0) {
            refuse(err, ref, 400, "bad edit", "\"scope\" must be \"pose\" or \"keyframes\"");
            goto done;
        }
    } else if (ed->kind >= SF_EDIT_PIN) {
        if (decode_tool(doc, e, ed, err, ref))
            goto done;
    } else if (ed->kind >= SF_EDIT_KEYFRAME_ADD && decode_keyframe(doc, ed, err, ref)) {
        goto done;
    }
    /* The log keeps the edit as understood: every key known, written out
     * compactly (no padding the sender added survives). */
    ed->logged = json_dumps(doc, JSON_COMPACT | JSON_SORT_KEYS | JSON_REAL_PRECISION(17));
    ed->ref = json_incref(ref);
    rc = 0;
done:
    json_decref(doc);
    return rc;
}

int sf_edit_decode(const unsigned char *data, size_t len, int binary, const sf_entry *e,
                   size_t max_frame, sf_edit *out, sf_edit_error *err)
{
    memset(out, 0, sizeof *out);
    memset(err, 0, sizeof *err);
    int rc = binary ? decode_frame(data, len, e, max_frame, out, err)
                    : decode_json(data, len, e, out, err);
    if (rc == 0 && !out->logged) {
        refuse(err, out->ref, 503, "edit refused", "out of memory");
        rc = -1;
    }
    if (rc != 0)
        sf_edit_free(out);
    return rc;
}

void sf_edit_free(sf_edit *ed)
{
    if (ed->have_pj)
        sf_pose_json_free(&ed->pj);
    if (ed->have_fr)
        sf_frame_request_free(&ed->fr);
    if (ed->have_frame)
        sfp_pose_request_free(&ed->frame);
    json_decref(ed->ref);
    free(ed->logged);
    free(ed->mask);
    memset(ed, 0, sizeof *ed);
}

void sf_edit_error_free(sf_edit_error *err)
{
    json_decref(err->ref);
    memset(err, 0, sizeof *err);
}
