/* A pose outcome as JSON: the application/json pose reply, and the pose
 * part of session messages. */
#include <jansson.h>

#include "pose_service.h"

/* Where each FP of the reply came from. */
static const char *fp_source(const sf_pose_request *req, const sf_pose_result *res, int f)
{
    for (int i = 0; i < req->n_fixed; i++)
        if (req->fixed[i].feature == f)
            return "given";
    for (int i = 0; i < req->n_dragged; i++)
        if (req->dragged[i].feature == f)
            return "dragged";
    for (int s = 0; s < res->n_strokes; s++)
        for (int j = 0; j < res->labels[s].n_placed; j++)
            if (res->labels[s].placed[j].feature == f)
                return "sketched";
    return "completed";
}

json_t *sf_pose_outcome_json(const sf_entry *e, const sf_pose_request *req, const sf_pose_outcome *o)
{
    const sf_character *c = &e->model.character;
    const sf_pose_result *res = &o->result;
    json_t *fps = json_array(), *strokes = json_array();
    for (int f = 0; f < c->n_features; f++)
        json_array_append_new(
            fps, json_pack("{s:s, s:s, s:[f,f,f], s:s}", "id", c->features[f].id, "name",
                           c->features[f].name, "xyz", res->fps[3 * f], res->fps[3 * f + 1],
                           res->fps[3 * f + 2], "source", fp_source(req, res, f)));
    for (int s = 0; s < res->n_strokes; s++) {
        const sf_stroke_labels *l = &res->labels[s];
        json_t *labels = json_array(), *placed = json_array();
        for (int t = 0; t < l->n_points; t++)
            json_array_append_new(labels, l->point_feature[t] >= 0
                                              ? json_string(c->features[l->point_feature[t]].id)
                                              : json_null());
        for (int j = 0; j < l->n_placed; j++)
            json_array_append_new(placed, json_pack("{s:s, s:[f,f]}", "id",
                                                    c->features[l->placed[j].feature].id, "uv",
                                                    l->placed[j].uv[0], l->placed[j].uv[1]));
        json_t *group = l->group >= 0 && l->group < c->n_groups ? json_string(c->groups[l->group].name)
                                                                 : json_null();
        json_t *alts = json_array();
        for (int a = 0; a < l->n_alternatives; a++) {
            const sf_alternative *x = &l->alternatives[a];
            json_array_append_new(alts, json_pack("{s:s, s:s, s:s, s:f}", "group",
                                                  c->groups[x->reading.group].name, "first",
                                                  c->features[x->reading.first].id, "last",
                                                  c->features[x->reading.last].id, "score", x->score));
        }
        json_array_append_new(strokes, json_pack("{s:o, s:o, s:o, s:o}", "group", group,
                                                 "point_labels", labels, "placed", placed,
                                                 "alternatives", alts));
    }
    return json_pack("{s:s, s:s, s:i, s:o, s:o, s:{s:f, s:f, s:f, s:f}}", "character", e->id,
                     "method", sf_method_name(req->method), "component", res->component,
                     "feature_points", fps, "strokes", strokes, "timing_ms", "labelling",
                     o->stage_seconds[0] * 1e3, "completion", o->stage_seconds[1] * 1e3, "mesh",
                     o->stage_seconds[2] * 1e3, "encoding", o->stage_seconds[3] * 1e3);
}

