/* POST /v1/characters/{id}/pose: a JSON or binary-frame request; the reply
 * follows Accept (Draco by default) or, for frames, is a frame. */
#include <jansson.h>
#include <stdlib.h>
#include <string.h>

#include "http_negotiate.h"
#include "media_types.h"
#include "api.h"
#include "http_request.h"
#include "pose_frames.h"
#include "pose_job.h"
#include "pose_json.h"
#include "server.h"

static const char *const pose_offers[] = {SF_MEDIA_DRACO, SF_MEDIA_JSON, SF_MEDIA_RAW,
                                          SF_MEDIA_OBJ, SF_MEDIA_GLB};
enum { OFFER_DRACO, OFFER_JSON, OFFER_RAW, OFFER_OBJ, OFFER_GLB, N_OFFERS };

static const sf_mesh_format offer_format[N_OFFERS] = {
    SF_MESH_FORMAT_DRACO, SF_MESH_FORMAT_DRACO, SF_MESH_FORMAT_RAW, SF_MESH_FORMAT_OBJ,
    SF_MESH_FORMAT_GLB};

/* ?weights=rig: the rig's targets (for the bundled characters, the example
 * poses) weighted within their ranges ([0, 1], or an imported rig's own)
 * to reproduce the pose's mesh, by bounded least squares (fitted with the
 * pose, pose_job.c), and how far that mesh is from
 * the pose (RMS, cm). */
static void add_rig_weights(json_t *doc, const sf_entry *e, const sf_pose_outcome *o)
{
    json_t *weights = json_object();
    for (int i = 0; i < o->n_rig; i++)
        json_object_set_new(weights, e->model.character.pose_names[i + 1],
                            json_real(o->rig_weights[i]));
    json_object_set_new(doc, "rig_weights", weights);
    json_object_set_new(doc, "rig_residual_cm", json_real(o->rig_residual_cm));
}

/* ?mesh=weights with a JSON reply: the basis's tag and every weight. */
static void add_morph_weights(json_t *doc, const sf_entry *e, const float *w)
{
    const sf_morph_basis *b = &e->model.morph;
    json_t *values = json_array();
    for (int t = 0; t < b->n_targets; t++)
        json_array_append_new(values, json_real(w[t]));
    char tag[16];
    snprintf(tag, sizeof tag, "%08x", (unsigned)b->tag);
    json_object_set_new(doc, "morph_weights", json_pack("{s:s, s:o}", "basis", tag, "values", values));
}

static void json_reply(sf_pose_job *j, sf_conn *c)
{
    sf_http_request *r = sf_http_current_request(c);
    if (j->status != 200) {
        sf_http_respond_error(c, r, j->status,
                              j->status == 400 ? "bad pose request" : "posing failed",
                              j->err.message);
    } else if (j->offer == OFFER_JSON) {
        json_t *doc = sf_pose_outcome_json(j->entry, j->req, &j->outcome);
        if (doc && j->rig)
            add_rig_weights(doc, j->entry, &j->outcome);
        if (doc && j->outcome.result.weights)
            add_morph_weights(doc, j->entry, j->outcome.result.weights);
        sf_http_respond_json(c, r, 200, doc);
    } else {
        char hdr[200], extra[80] = "";
        if (j->stream == 1)
            snprintf(extra, sizeof extra, "X-Sketchface-Mesh: stream\r\n");
        else if (j->stream == 2)
            snprintf(extra, sizeof extra, "X-Sketchface-Mesh: weights\r\nX-Sketchface-Basis: %08x\r\n",
                     (unsigned)j->entry->model.morph.tag);
        snprintf(hdr, sizeof hdr, "Vary: Accept\r\nX-Sketchface-Component: %d\r\n%s",
                 j->outcome.result.component, extra);
        sf_http_respond(c, r, 200, pose_offers[j->offer], j->outcome.mesh.data,
                        j->outcome.mesh.len, hdr);
    }
}

/* ?mesh=weights: float32 weights (application/octet-stream, also for
 * Accept absent or * / *) or JSON; OFFER_RAW, OFFER_JSON or -1. */
static int weights_offer(const sf_http_request *r)
{
    static const char *const offers[] = {SF_MEDIA_RAW, SF_MEDIA_JSON};
    int o = sf_http_negotiate(sf_http_header_value(r, "accept"), offers, 2);
    return o == 0 ? OFFER_RAW : o == 1 ? OFFER_JSON : -1;
}

static void pose_from_json(sf_conn *c, sf_http_request *r, const sf_entry *e)
{
    int offer = sf_http_negotiate(sf_http_header_value(r, "accept"), pose_offers, N_OFFERS);
    int stream = sf_api_mesh_stream(c, r, offer == OFFER_DRACO, 1);
    if (stream == 2 && (offer = weights_offer(r)) < 0) {
        sf_http_respond_error(c, r, 406, "not acceptable",
                              "mesh=weights replies come as application/octet-stream (float32 "
                              "weights) or application/json");
        return;
    }
    if (stream >= 0 && offer < 0) {
        sf_http_respond_error(c, r, 406, "not acceptable",
                              "pose replies come as application/x-draco, application/json, "
                              "application/octet-stream, model/obj or model/gltf-binary");
        return;
    }
    int plain = stream < 0 ? 0 : sf_api_gltf_plain(c, r, offer == OFFER_GLB);
    char wq[8];
    int rig = sf_http_query_param(r, "weights", wq, sizeof wq);
    if (stream < 0 || plain < 0)
        return;
    if (rig < 0 || (rig > 0 && (strcmp(wq, "rig") || offer != OFFER_JSON || stream == 2))) {
        sf_http_respond_error(c, r, 400, "bad query",
                              "weights=rig, with Accept: application/json (the reply lists them) "
                              "and without mesh=weights");
        return;
    }
    sf_pose_job *j = sf_pose_job_new(e, json_reply);
    if (!j) {
        sf_http_respond_error(c, r, 503, "out of memory", "");
        return;
    }
    sf_error err = {0};
    if (sf_pose_json_parse((const char *)r->body, r->body_len, &e->model, &j->json, &err) != SF_OK) {
        sf_http_respond_error(c, r, sf_status_of(err.code), "bad pose request", err.message);
        sf_pose_job_free(j);
        return;
    }
    j->req = &j->json.req;
    j->offer = offer;
    j->stream = stream;
    j->rig = rig > 0;
    j->with_mesh = offer != OFFER_JSON || j->rig || stream == 2;
    j->json.req.want_alternatives = offer == OFFER_JSON; /* only the JSON reply lists them */
    j->format = stream == 2 ? SF_MESH_FORMAT_WEIGHTS
                : stream ? SF_MESH_FORMAT_DRACO_STREAM_RAW
                : plain ? SF_MESH_FORMAT_GLB_PLAIN
                : j->rig ? SF_MESH_FORMAT_RAW /* the vertices are what is wanted */
                         : offer_format[offer];
    sf_pose_job_submit(j, c);
}

static void respond_frame(sf_conn *c, sf_http_request *r, int status, sfp_buf *reply)
{
    if (reply->failed)
        sf_http_respond_error(c, r, 503, "out of memory", "");
    else
        sf_http_respond(c, r, status, SF_MEDIA_FRAMES, reply->data, reply->len, NULL);
    sfp_buf_free(reply);
}

static void frame_reply(sf_pose_job *j, sf_conn *c)
{
    sfp_buf reply = {0};
    int status = sf_frame_pose_job_reply(&reply, j);
    respond_frame(c, sf_http_current_request(c), status, &reply);
}

static void pose_from_frame(sf_conn *c, sf_http_request *r, const char *id, size_t id_len)
{
    sfp_buf reply = {0};
    sfp_header h;
    sfp_status st = sfp_header_decode(r->body, r->body_len, c->srv->cfg.max_body_bytes, &h);
    int status;
    if (st == SFP_OK && h.length != r->body_len - SFP_HEADER_SIZE)
        st = h.length > r->body_len - SFP_HEADER_SIZE ? SFP_TRUNCATED : SFP_TRAILING;
    if (st != SFP_OK) {
        status = 400, sfp_encode_error(&reply, 0, 400, "malformed frame", sfp_status_message(st));
    } else if (h.type != SFP_POSE) {
        status = 400, sfp_encode_error(&reply, h.request_id, 400, "unknown message type",
                                       "this route takes SFP_POSE frames");
    } else {
        sf_pose_job *j;
        status = sf_frame_pose_job(&reply, &h, c->srv->registry, id, id_len,
                                   r->body + SFP_HEADER_SIZE, h.length, &j);
        if (j) {
            j->reply = frame_reply;
            sf_pose_job_submit(j, c);
            return;
        }
    }
    respond_frame(c, r, status, &reply);
}

void sf_api_pose(sf_conn *c, sf_http_request *r, const char *id, size_t id_len)
{
    const char *type = sf_http_header_value(r, "content-type");
    if (sf_http_media_is(type, SF_MEDIA_FRAMES)) {
        pose_from_frame(c, r, id, id_len);
    } else if (!type || sf_http_media_is(type, SF_MEDIA_JSON)) {
        pose_from_json(c, r, sf_registry_find(c->srv->registry, id, id_len));
    } else {
        sf_http_respond_error(c, r, 415, "unsupported media type",
                              "send application/json or application/x-sketchface");
    }
}
