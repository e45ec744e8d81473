/* POST /v1/characters/{id}/pose: a JSON or binary-frame request; the reply
 * follows Accept (Draco by default) or, for frames, is a frame. */
#include <jansson.h>
#include <stdlib.h>
#include <string.h>

#include "http_negotiate.h"
#include "http_routes.h"
#include "pose_frames.h"
#include "pose_json.h"
#include "server.h"

static const char *const pose_offers[] = {"application/x-draco", "application/json",
                                          "application/octet-stream", "model/obj",
                                          "model/gltf-binary"};
enum { OFFER_DRACO, OFFER_JSON, OFFER_RAW, OFFER_OBJ, OFFER_GLB, N_OFFERS };

static const sf_mesh_format offer_format[N_OFFERS] = {
    SF_MESH_FORMAT_DRACO, SF_MESH_FORMAT_DRACO, SF_MESH_FORMAT_RAW, SF_MESH_FORMAT_OBJ,
    SF_MESH_FORMAT_GLB};

static void pose_from_json(sf_conn *c, sf_http_request *r, const sf_entry *e)
{
    int offer = sf_http_negotiate(sf_http_header_value(r, "accept"), pose_offers, N_OFFERS);
    if (offer < 0) {
        sf_http_respond_error(c, r, 406, "not acceptable",
                              "pose replies come as application/x-draco, application/json, "
                              "application/octet-stream, model/obj or model/gltf-binary");
        return;
    }
    int stream = sf_http_mesh_stream(c, r, offer == OFFER_DRACO);
    if (stream < 0)
        return;
    sf_error err = {0};
    sf_pose_json pj;
    if (sf_pose_json_parse((const char *)r->body, r->body_len, &e->model, &pj, &err) != SF_OK) {
        sf_http_respond_error(c, r, sf_status_of(err.code), "bad pose request", err.message);
        return;
    }
    sf_pose_outcome o;
    int status = sf_pose_serve(e, &pj.req, offer != OFFER_JSON,
                               stream ? SF_MESH_FORMAT_DRACO_STREAM : offer_format[offer],
                               &c->srv->metrics, &o, &err);
    if (status != 200) {
        sf_http_respond_error(c, r, status, status == 400 ? "bad pose request" : "posing failed",
                              err.message);
    } else if (offer == OFFER_JSON) {
        sf_http_respond_json(c, r, 200, sf_pose_outcome_json(e, &pj.req, &o));
    } else {
        char hdr[160];
        snprintf(hdr, sizeof hdr, "Vary: Accept\r\nX-Sketchface-Component: %d\r\n%s",
                 o.result.component, stream ? "X-Sketchface-Mesh: stream\r\n" : "");
        sf_http_respond(c, r, 200, pose_offers[offer], o.mesh.data, o.mesh.len, hdr);
    }
    sf_pose_outcome_free(&o);
    sf_pose_json_free(&pj);
}

static void pose_from_frame(sf_conn *c, sf_http_request *r, const char *id, size_t id_len)
{
    sfp_buf reply = {0};
    sfp_header h;
    sfp_status st = sfp_header_decode(r->body, r->body_len, c->srv->cfg.max_body_bytes, &h);
    int status;
    if (st == SFP_OK && h.length != r->body_len - SFP_HEADER_SIZE)
        st = h.length > r->body_len - SFP_HEADER_SIZE ? SFP_TRUNCATED : SFP_TRAILING;
    if (st != SFP_OK)
        status = 400, sfp_encode_error(&reply, 0, 400, "malformed frame", sfp_status_message(st));
    else if (h.type != SFP_POSE)
        status = 400, sfp_encode_error(&reply, h.request_id, 400, "unknown message type",
                                       "this route takes SFP_POSE frames");
    else
        status = sf_frame_serve_pose(&reply, h.request_id, &c->srv->registry, id, id_len,
                                     r->body + SFP_HEADER_SIZE, h.length, &c->srv->metrics);
    if (reply.failed)
        sf_http_respond_error(c, r, 503, "out of memory", "");
    else
        sf_http_respond(c, r, status, "application/x-sketchface", reply.data, reply.len, NULL);
    sfp_buf_free(&reply);
}

void sf_api_pose(sf_conn *c, sf_http_request *r, const char *id, size_t id_len)
{
    const char *type = sf_http_header_value(r, "content-type");
    if (sf_http_media_is(type, "application/x-sketchface")) {
        pose_from_frame(c, r, id, id_len);
    } else if (!type || sf_http_media_is(type, "application/json")) {
        pose_from_json(c, r, sf_registry_find(&c->srv->registry, id, id_len));
    } else {
        sf_http_respond_error(c, r, 415, "unsupported media type",
                              "send application/json or application/x-sketchface");
    }
}
