#include "session_edit.h"

#include <jansson.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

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
};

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

/* A session's edit always edits the session's own pose. */
static const char base_refused[] =
    "\"base\" is for POST .../pose; a session edits its own current pose";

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
    if (ed->fr.req.base)
        return refuse(err, NULL, 400, "bad edit", "%s", base_refused);
    ed->input = &ed->fr.req;
    ed->kind = SF_EDIT_INPUT;
    snprintf(ed->type, sizeof ed->type, "%s", ed->fr.req.n_strokes ? "stroke" : "set_fps");
    char payload[128];
    snprintf(payload, sizeof payload, "{\"frame\": \"POSE\", \"strokes\": %d, \"fixed\": %d}",
             ed->fr.req.n_strokes, ed->fr.req.n_fixed);
    ed->logged = strdup(payload);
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
                   ? "unknown edit type (stroke, set_fps, clear, undo, redo, keyframe_add, "
                     "keyframe_move, keyframe_delete)"
               : !(t >= 0 && t <= 3600) ? "\"time\" must be a number of seconds in 0-3600"
                                        : "unknown keyframe edit");
        goto done;
    }
    ed->kind = kinds[k].kind;
    snprintf(ed->type, sizeof ed->type, "%s", type);
    if (ed->kind == SF_EDIT_INPUT) {
        /* The pose request's own keys, as in POST .../pose. */
        static const char *const message_keys[] = {"type", "ref", NULL};
        sf_error perr = {0};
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
        if (ed->pj.req.base) {
            refuse(err, ref, 400, "bad edit", "%s", base_refused);
            goto done;
        }
    } else if (ed->kind >= SF_EDIT_KEYFRAME_ADD) {
        json_t *jt = json_object_get(doc, "time"), *jid = json_object_get(doc, "id");
        ed->time = json_is_number(jt) ? json_number_value(jt) : -1;
        ed->key = json_is_integer(jid) ? (int64_t)json_integer_value(jid) : -1;
        if (ed->kind != SF_EDIT_KEYFRAME_DELETE && !(ed->time >= 0 && ed->time <= 3600)) {
            refuse(err, ref, 400, "edit refused", "\"time\" must be a number of seconds in 0-3600");
            goto done;
        }
    }
    /* The log keeps the edit as sent; a WebSocket message has no NUL. */
    if ((ed->logged = malloc(len + 1))) {
        memcpy(ed->logged, data, len);
        ed->logged[len] = 0;
    }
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
    memset(ed, 0, sizeof *ed);
}

void sf_edit_error_free(sf_edit_error *err)
{
    json_decref(err->ref);
    memset(err, 0, sizeof *err);
}
