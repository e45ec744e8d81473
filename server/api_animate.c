/* Keyframe animations over HTTP (paper §5): POST /v1/characters/{id}/animate
 * (keyframes in the body) and GET /v1/sessions/{id}/animation (a session's
 * keyframes). glTF with one morph target per keyframe, or the frames' FPs. */
#include <jansson.h>
#include <stdlib.h>
#include <string.h>

#include "gltf_animation.h"
#include "http_negotiate.h"
#include "http_routes.h"
#include "keyframes_json.h"
#include "registry.h"
#include "server.h"

static const char *const offers[] = {"model/gltf-binary", "application/json"};

static void frames_json(sf_conn *c, sf_http_request *r, const sf_keyframes *k, double fps)
{
    sf_anim_frames f;
    sf_error err = {0};
    if (sf_animation_frames(k->times, k->n, k->tension, fps, &f, &err) != SF_OK) {
        sf_http_respond_error(c, r, 400, "bad animation", err.message);
        return;
    }
    json_t *frames = json_array();
    double *fp = malloc(sizeof *fp * (size_t)k->dim);
    for (int j = 0; fp && j < f.n_frames; j++) {
        sf_spline_blend(f.weights + (size_t)j * k->n, k->n, k->values, k->dim, fp);
        json_t *xyz = json_array();
        for (int i = 0; i < k->dim; i += 3)
            json_array_append_new(xyz, json_pack("[f,f,f]", fp[i], fp[i + 1], fp[i + 2]));
        json_array_append_new(frames, json_pack("{s:f, s:o}", "time", f.times[j],
                                                "feature_points", xyz));
    }
    free(fp);
    sf_http_respond_json(c, r, 200,
                         json_pack("{s:f, s:f, s:i, s:o}", "fps", fps, "tension", k->tension,
                                   "keyframes", k->n, "frames", frames));
    sf_anim_frames_free(&f);
}

void sf_api_animate(sf_conn *c, sf_http_request *r, const sf_entry *e, const sf_keyframes *given)
{
    char text[32];
    double fps = 24;
    int q = sf_http_query_param(r, "fps", text, sizeof text);
    if (q < 0 || (q > 0 && !(fps = strtod(text, NULL)))) {
        sf_http_respond_error(c, r, 400, "bad query", "fps=N, frames per second in (0, 240]");
        return;
    }
    int offer = sf_http_negotiate(sf_http_header_value(r, "accept"), offers, 2);
    if (offer < 0) {
        sf_http_respond_error(c, r, 406, "not acceptable",
                              "animations come as model/gltf-binary or application/json");
        return;
    }
    sf_keyframes parsed = {0};
    sf_error err = {0};
    if (!given) {
        const char *type = sf_http_header_value(r, "content-type");
        if (type && !sf_http_media_is(type, "application/json")) {
            sf_http_respond_error(c, r, 415, "unsupported media type", "send application/json");
            return;
        }
        if (sf_keyframes_json_parse((const char *)r->body, r->body_len, &e->model, -1, &parsed,
                                    &err) != SF_OK) {
            sf_http_respond_error(c, r, 400, "bad keyframes", err.message);
            return;
        }
        given = &parsed;
    }
    if (offer == 1) {
        frames_json(c, r, given, fps);
    } else {
        sf_gltf_buf glb = {0};
        int n_frames = 0;
        if (sf_gltf_keyframe_animation(&e->model, given, fps, &glb, &n_frames, &err) != SF_OK)
            sf_http_respond_error(c, r, err.code == SF_ERR_NOMEM ? 503 : 400, "bad animation",
                                  err.message);
        else
            sf_http_respond(c, r, 200, offers[0], glb.data, glb.len, "Vary: Accept\r\n");
        free(glb.data);
    }
    if (given == &parsed)
        sf_keyframes_free(&parsed);
}
