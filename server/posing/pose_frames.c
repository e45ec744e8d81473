#include "pose_frames.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "labeling.h"

int sf_frame_error(sfp_buf *b, uint32_t id, int status, const char *error, const char *detail)
{
    sfp_encode_error(b, id, (uint16_t)status, error, detail);
    return status;
}

/* Version 2's rest, base and pins (all absent in a version-1 frame), with
 * the JSON API's meaning and checks (pose_json.c). */
static sf_code local_control(const sf_entry *e, const sfp_pose_request *m, sf_frame_request *out,
                             sf_error *err)
{
    const sf_model *model = &e->model;
    const sf_character *c = &model->character;
    sf_pose_request *req = &out->req;
    size_t n3 = 3 * (size_t)c->n_features;
    req->rest = m->rest == SFP_REST_KEEP    ? SF_REST_KEEP
                : m->rest == SFP_REST_INFER ? SF_REST_INFER
                                            : SF_REST_DEFAULT;
    if (m->base_kind == SFP_BASE_POSE) {
        int p = sf_entry_pose_index(e, m->base_pose.s, m->base_pose.len);
        if (p < 0)
            return sf_fail(err, SF_ERR_INVALID,
                           "base: no pose named \"%.*s\" (CHARACTERS lists each character's poses)",
                           m->base_pose.len > 32 ? 32 : (int)m->base_pose.len,
                           m->base_pose.s ? m->base_pose.s : "");
        if (!(out->base = malloc(sizeof *out->base * n3)))
            return sf_fail(err, SF_ERR_NOMEM, "out of memory");
        memcpy(out->base, model->fp_poses + (size_t)p * n3, sizeof *out->base * n3);
    } else if (m->base_kind == SFP_BASE_FPS) {
        if (m->n_base != c->n_features)
            return sf_fail(err, SF_ERR_INVALID,
                           "base has %u feature points; the character has %d (a base gives every FP)",
                           m->n_base, c->n_features);
        if (!(out->base = malloc(sizeof *out->base * n3)))
            return sf_fail(err, SF_ERR_NOMEM, "out of memory");
        for (size_t i = 0; i < n3; i++)
            out->base[i] = m->base_fps[i];
    }
    req->base = out->base;
    if (m->n_pins || m->n_pin_regions) {
        if (!(out->pinned = calloc((size_t)c->n_features, 1)))
            return sf_fail(err, SF_ERR_NOMEM, "out of memory");
        for (int i = 0; i < m->n_pins; i++) {
            if (m->pins[i] >= c->n_features)
                return sf_fail(err, SF_ERR_INVALID,
                               "pins: feature point index %u is out of range (0-%d)", m->pins[i],
                               c->n_features - 1);
            out->pinned[m->pins[i]] = 1;
        }
        for (int i = 0; i < m->n_pin_regions; i++) {
            char name[SF_NAME_LEN];
            const sfp_str *s = &m->pin_regions[i];
            int r = -1;
            if (s->len < sizeof name) {
                if (s->len)
                    memcpy(name, s->s, s->len);
                name[s->len] = 0;
                r = memchr(name, 0, s->len) ? -1 : sf_regions_find(&model->regions, name);
            }
            if (r < 0) {
                char names[256] = "";
                for (int k = 0; k < model->regions.n; k++)
                    snprintf(names + strlen(names), sizeof names - strlen(names), "%s%s",
                             k ? ", " : "", model->regions.r[k].name);
                return sf_fail(err, SF_ERR_INVALID, "pins: \"%.*s\" is not a region (%s)",
                               s->len > 32 ? 32 : (int)s->len, s->s ? s->s : "", names);
            }
            for (int k = 0; k < model->regions.r[r].n_fps; k++)
                out->pinned[model->regions.r[r].fps[k]] = 1;
        }
        req->pinned = out->pinned;
        if (sf_pose_rest(req) != SF_REST_KEEP)
            return sf_fail(err, SF_ERR_INVALID, "pins hold FPs where the base has them: they need "
                                                "rest keep (2) (or a base)");
    }
    return SF_OK;
}

/* Version 3's dragged FPs. */
static sf_code dragged(const sf_entry *e, const sfp_pose_request *m, sf_frame_request *out,
                       sf_error *err)
{
    int nf = e->model.character.n_features;
    if (!m->n_dragged)
        return SF_OK;
    if (!(out->dragged = calloc(m->n_dragged, sizeof *out->dragged)))
        return sf_fail(err, SF_ERR_NOMEM, "out of memory");
    for (int i = 0; i < m->n_dragged; i++) {
        const sfp_dragged_fp *d = &m->dragged[i];
        if (d->feature >= nf)
            return sf_fail(err, SF_ERR_INVALID,
                           "dragged: feature point index %u is out of range (0-%d)", d->feature,
                           nf - 1);
        if (fabs(d->uv[0]) > SF_MAX_COORD_CM || fabs(d->uv[1]) > SF_MAX_COORD_CM)
            return sf_fail(err, SF_ERR_INVALID, "dragged: FP %u beyond %g cm", d->feature,
                           SF_MAX_COORD_CM);
        out->dragged[i] = (sf_dragged_fp){.feature = d->feature, .uv = {d->uv[0], d->uv[1]}};
    }
    out->req.n_dragged = m->n_dragged;
    out->req.dragged = out->dragged;
    return SF_OK;
}

sf_code sf_frame_request_from(const sf_entry *e, const sfp_pose_request *m, sf_frame_request *out,
                              sf_error *err)
{
    memset(out, 0, sizeof *out);
    sf_pose_request *req = &out->req;
    sf_code rc;
    if (m->view_kind == SFP_VIEW_NAMED) {
        char name[32] = "front";
        if (m->view_name.len >= sizeof name)
            return sf_fail(err, SF_ERR_INVALID, "unknown view name");
        if (m->view_name.len) {
            memcpy(name, m->view_name.s, m->view_name.len);
            name[m->view_name.len] = 0;
        }
        rc = sf_view_named(name, &req->view, err);
    } else {
        double r[3], u[3];
        for (int i = 0; i < 3; i++) {
            r[i] = m->right[i];
            u[i] = m->up[i];
        }
        rc = sf_view_from_axes(r, u, &req->view, err);
    }
    if (rc != SF_OK)
        return rc;
    req->method = m->method == 1 ? SF_METHOD_PAPER : SF_METHOD_DEFAULT;
    if (m->n_strokes > SF_MAX_STROKES)
        return sf_fail(err, SF_ERR_INVALID, "at most %d strokes per request (got %u)",
                       SF_MAX_STROKES, m->n_strokes);
    size_t total = 0;
    for (int s = 0; s < m->n_strokes; s++) {
        if (m->strokes[s].n > SF_STROKE_MAX_POINTS)
            return sf_fail(err, SF_ERR_INVALID, "stroke %d: a stroke has at most %d points (has %u)",
                           s, SF_STROKE_MAX_POINTS, m->strokes[s].n);
        total += m->strokes[s].n;
    }
    const sf_character *c = &e->model.character;
    out->strokes = calloc((size_t)m->n_strokes + 1, sizeof *out->strokes);
    out->points = malloc(sizeof *out->points * 2 * (total + 1));
    out->fixed = calloc((size_t)m->n_fixed + 1, sizeof *out->fixed);
    if (!out->strokes || !out->points || !out->fixed) {
        sf_frame_request_free(out);
        return sf_fail(err, SF_ERR_NOMEM, "out of memory");
    }
    size_t at = 0;
    for (int s = 0; s < m->n_strokes; s++) {
        out->strokes[s].n = (int)m->strokes[s].n;
        out->strokes[s].uv = out->points + 2 * at;
        for (uint32_t i = 0; i < 2 * m->strokes[s].n; i++)
            out->points[2 * at + i] = m->strokes[s].uv[i];
        at += m->strokes[s].n;
    }
    for (int i = 0; i < m->n_fixed; i++) {
        if (m->fixed[i].feature >= c->n_features) {
            sf_frame_request_free(out);
            return sf_fail(err, SF_ERR_INVALID, "feature point index %u is out of range (0-%d)",
                           m->fixed[i].feature, c->n_features - 1);
        }
        out->fixed[i].feature = m->fixed[i].feature;
        for (int k = 0; k < 3; k++)
            out->fixed[i].xyz[k] = m->fixed[i].xyz[k];
    }
    req->n_strokes = m->n_strokes;
    req->strokes = out->strokes;
    req->n_fixed = m->n_fixed;
    req->fixed = out->fixed;
    if ((rc = local_control(e, m, out, err)) != SF_OK ||
        (rc = dragged(e, m, out, err)) != SF_OK) {
        sf_frame_request_free(out);
        return rc;
    }
    if (req->n_strokes == 0 && req->n_fixed == 0 && req->n_dragged == 0) {
        sf_frame_request_free(out);
        return sf_fail(err, SF_ERR_INVALID,
                       "a request needs strokes, feature points or dragged FPs");
    }
    return SF_OK;
}

void sf_frame_request_free(sf_frame_request *r)
{
    free(r->strokes);
    free(r->points);
    free(r->fixed);
    free(r->base);
    free(r->pinned);
    free(r->dragged);
    memset(r, 0, sizeof *r);
}

static sf_mesh_format format_of(uint8_t sfp_format)
{
    return sfp_format == SFP_MESH_RAW            ? SF_MESH_FORMAT_RAW
           : sfp_format == SFP_MESH_DRACO_POINTS ? SF_MESH_FORMAT_DRACO_STREAM_RAW
           : sfp_format == SFP_MESH_WEIGHTS      ? SF_MESH_FORMAT_WEIGHTS_RUNS
                                                 : SF_MESH_FORMAT_DRACO;
}

int sf_frame_mesh_format(const sfp_pose_request *m, sf_mesh_format *f)
{
    *f = format_of(m->mesh_format);
    return m->mesh_format != SFP_MESH_NONE;
}

void sf_frame_pose_reply(sfp_buf *b, uint32_t request_id, const sf_entry *e,
                         const sfp_pose_request *m, const sf_pose_outcome *o)
{
    const sf_character *c = &e->model.character;
    const sf_pose_result *res = &o->result;
    size_t points = 0, placed = 0;
    for (int s = 0; s < res->n_strokes; s++)
        points += (size_t)res->labels[s].n_points, placed += (size_t)res->labels[s].n_placed;
    /* The reply's arrays in the codec's types, in one block, the most
     * aligned first. */
    size_t n3 = 3 * (size_t)c->n_features;
    sfp_stroke_labels *strokes =
        malloc(sizeof *strokes * (size_t)res->n_strokes + sizeof(sfp_placed) * placed +
               sizeof(float) * (n3 + (size_t)o->n_rig) + sizeof(int16_t) * points + 1);
    if (!strokes) {
        b->failed = 1; /* as any allocation the frame needs */
        return;
    }
    sfp_placed *at = (sfp_placed *)(strokes + res->n_strokes);
    float *fps = (float *)(at + placed), *rig = fps + n3;
    int16_t *point_feature = (int16_t *)(rig + o->n_rig);
    for (size_t i = 0; i < n3; i++)
        fps[i] = (float)res->fps[i];
    for (int i = 0; i < o->n_rig; i++)
        rig[i] = (float)o->rig_weights[i];
    for (int s = 0; s < res->n_strokes; s++) {
        const sf_stroke_labels *l = &res->labels[s];
        strokes[s] = (sfp_stroke_labels){.n_points = (uint32_t)l->n_points,
                                         .point_feature = point_feature,
                                         .n_placed = (uint16_t)l->n_placed,
                                         .placed = at};
        for (int t = 0; t < l->n_points; t++)
            *point_feature++ = (int16_t)l->point_feature[t];
        for (int j = 0; j < l->n_placed; j++, at++)
            *at = (sfp_placed){.feature = (uint16_t)l->placed[j].feature,
                               .uv = {(float)l->placed[j].uv[0], (float)l->placed[j].uv[1]}};
    }
    /* A mesh computed only for the rig's weights is not sent. */
    size_t mesh_len = m->mesh_format ? o->mesh.len : 0;
    sfp_pose_reply r = {.component = (uint16_t)res->component,
                        .n_features = (uint16_t)c->n_features,
                        .fps = fps,
                        .n_strokes = (uint16_t)res->n_strokes,
                        .strokes = strokes,
                        .mesh_format = m->mesh_format,
                        .mesh_size = (uint32_t)mesh_len,
                        .mesh = o->mesh.data,
                        .n_rig = (uint16_t)o->n_rig,
                        .rig_weights = rig,
                        .rig_residual_cm = (float)o->rig_residual_cm};
    _Static_assert(SF_STAGE_COUNT == sizeof r.stage_ms / sizeof *r.stage_ms, "the reply's stages");
    for (int s = 0; s < SF_STAGE_COUNT; s++)
        r.stage_ms[s] = (float)(o->stage_seconds[s] * 1e3);
    sfp_encode_pose_reply(b, request_id, &r);
    free(strokes);
}

void sf_frame_characters(sfp_buf *b, uint32_t request_id, const sf_registry *r)
{
    size_t frame = sfp_frame_begin(b, SFP_CHARACTERS, request_id);
    sfp_put_u16(b, (uint16_t)r->n);
    for (int i = 0; i < r->n; i++) {
        const sf_character *c = &r->entries[i]->model.character;
        sfp_put_str(b, c->name, strlen(c->name));
        sfp_put_u32(b, (uint32_t)c->n_vertices);
        sfp_put_u32(b, (uint32_t)c->n_faces);
        sfp_put_u16(b, (uint16_t)c->n_features);
        for (int f = 0; f < c->n_features; f++) {
            const sf_feature *ft = &c->features[f];
            const char *group = c->groups[ft->group].name;
            sfp_put_str(b, ft->id, strlen(ft->id));
            sfp_put_str(b, ft->name, strlen(ft->name));
            sfp_put_str(b, group, strlen(group));
            sfp_put_u8(b, (uint8_t)((ft->sketchable ? SFP_FP_SKETCHABLE : 0) |
                                    (ft->boundary ? SFP_FP_BOUNDARY : 0)));
        }
        sfp_put_u16(b, (uint16_t)c->n_poses);
        for (int p = 0; p < c->n_poses; p++)
            sfp_put_str(b, c->pose_names[p], strlen(c->pose_names[p]));
    }
    sfp_frame_end(b, frame);
}

sf_code sf_training_pose_encode(const sf_entry *e, int pose, sf_mesh_format f, sfp_buf *out,
                                sf_error *err)
{
    const sf_model *m = &e->model;
    if (sf_mesh_format_is_weights(f)) { /* the pose through the global map; the neutral: 0 */
        float *w = malloc(sizeof *w * (m->morph.n_targets + 1));
        const double *fps = pose > 0 ? m->fp_poses + (size_t)pose * 3 * m->character.n_features
                                     : NULL;
        sf_code rc = !w ? sf_fail(err, SF_ERR_NOMEM, "out of memory")
                        : sf_morph_weights(m, fps, NULL, w, err);
        if (rc == SF_OK)
            rc = sf_weights_encode(e, w, f, out, err);
        free(w);
        return rc;
    }
    double *v = sf_model_training_mesh(m, pose, err);
    sf_code rc = v ? sf_mesh_encode(e, v, f, out, err) : err ? err->code : SF_ERR_NOMEM;
    free(v);
    return rc;
}

int sf_frame_serve_mesh(sfp_buf *b, uint32_t request_id, const sf_registry *r, const void *payload,
                        size_t n)
{
    sfp_mesh_request m;
    sfp_status st = sfp_decode_mesh_request(payload, n, &m);
    if (st != SFP_OK)
        return sf_frame_error(b, request_id, 400, "malformed mesh request", sfp_status_message(st));
    const sf_entry *e = sf_registry_find(r, m.character.s, m.character.len);
    if (!e)
        return sf_frame_error(b, request_id, 404, "unknown character",
                           "GET /v1/characters lists the characters");
    int pose = m.pose.len ? sf_entry_pose_index(e, m.pose.s, m.pose.len) : 0;
    if (pose < 0)
        return sf_frame_error(b, request_id, 404, "unknown pose",
                           "the character list names each character's poses");
    sf_error err = {0};
    sfp_buf mesh = {0};
    sf_mesh_format f = format_of(m.mesh_format);
    int status = 200;
    if (sf_training_pose_encode(e, pose, f, &mesh, &err) != SF_OK) {
        status = sf_frame_error(b, request_id, 500, "mesh encoding failed", err.message);
    } else {
        sfp_mesh_reply rep = {.mesh_format = m.mesh_format,
                              .n_vertices = (uint32_t)e->model.character.n_vertices,
                              .mesh_size = (uint32_t)mesh.len,
                              .mesh = mesh.data};
        sfp_encode_mesh_reply(b, request_id, &rep);
    }
    sfp_buf_free(&mesh);
    return status;
}
