/* Keyframe animations over HTTP (paper §5): POST /v1/characters/{id}/animate
 * (keyframes in the body) and GET /v1/sessions/{id}/animation (a session's
 * keyframes). glTF with one morph target per keyframe, the frames' FPs, or
 * (application/x-sketchface) one SFP_POSE_REPLY frame per animation frame,
 * each with its Draco mesh (proto/PROTOCOL.md, "Animation frames"). */
#include <jansson.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "gltf_animation.h"
#include "http_negotiate.h"
#include "api.h"
#include "http_request.h"
#include "keyframes_json.h"
#include "media_types.h"
#include "mesh_formats.h"
#include "pose_frames.h"
#include "registry.h"
#include "server.h"

static const char *const offers[] = {SF_MEDIA_GLB, SF_MEDIA_JSON, SF_MEDIA_FRAMES};

/* Draco frames are encoded on the event loop (~5 ms each) until encoding
 * moves to a compute pool: a bound keeps one reply under a few seconds. */
#define MAX_DRACO_FRAMES 600

static void frames_json(sf_conn *c, sf_http_request *r, const sf_keyframes *k, double fps)
{
    sf_anim_frames f;
    sf_error err = {0};
    if (sf_animation_frames_timed(k->times, k->timing, k->n, k->tension, fps, &f, &err) != SF_OK) {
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

/* Frame j's mesh is posed from its own FPs (as `sketchface animate
 * --obj-dir`), or blended from the keyframes' own meshes where they have
 * them (a session's), and Draco-encoded; the frames go back to back,
 * request id j. */
static void frames_sketchface(sf_conn *c, sf_http_request *r, const sf_entry *e,
                              const sf_keyframes *k, double fps)
{
    sf_anim_frames f;
    sf_error err = {0};
    if (sf_animation_frames_timed(k->times, k->timing, k->n, k->tension, fps, &f, &err) != SF_OK) {
        sf_http_respond_error(c, r, 400, "bad animation", err.message);
        return;
    }
    if (f.n_frames > MAX_DRACO_FRAMES) {
        char detail[160];
        snprintf(detail, sizeof detail,
                 "%d frames; Draco frames are limited to %d: lower fps, or ask for glTF",
                 f.n_frames, MAX_DRACO_FRAMES);
        sf_http_respond_error(c, r, 400, "too many frames", detail);
        sf_anim_frames_free(&f);
        return;
    }
    const sf_model *m = &e->model;
    sf_pose_outcome o = {0};
    o.result.component = -1; /* no FP-model component: a blend of keyframes */
    o.result.fps = malloc(sizeof(double) * (size_t)k->dim);
    o.result.vertices = malloc(sizeof(double) * 3 * (size_t)m->character.n_vertices);
    sfp_pose_request want = {.mesh_format = SFP_MESH_DRACO};
    sfp_buf body = {0};
    int status = o.result.fps && o.result.vertices ? 200 : 503;
    for (int j = 0; j < f.n_frames && status == 200; j++) {
        double t0 = sf_monotonic_seconds();
        sf_spline_blend(f.weights + (size_t)j * k->n, k->n, k->values, k->dim, o.result.fps);
        if (k->meshes) /* the FP → mesh map is affine: a blend of the keyframes' meshes */
            sf_spline_blend(f.weights + (size_t)j * k->n, k->n, k->meshes,
                            3 * m->character.n_vertices, o.result.vertices);
        else if (sf_model_fps_to_mesh(m, o.result.fps, o.result.vertices, &err) != SF_OK) {
            status = 500;
            break;
        }
        o.stage_seconds[2] = sf_monotonic_seconds() - t0;
        o.mesh.len = 0;
        if (sf_pose_encode_mesh(e, o.result.vertices, SF_MESH_FORMAT_DRACO, &o.mesh,
                                &o.stage_seconds[3], &err) != SF_OK) {
            status = 500;
            break;
        }
        sf_frame_pose_reply(&body, (uint32_t)j, e, &want, &o);
    }
    if (body.failed && status == 200)
        status = 503;
    if (status != 200) {
        sf_http_respond_error(c, r, status, "animation frames failed",
                              status == 503 ? "out of memory" : err.message);
    } else {
        char headers[96];
        snprintf(headers, sizeof headers, "Vary: Accept\r\nX-Sketchface-Frames: %d\r\n",
                 f.n_frames);
        sf_http_respond(c, r, 200, offers[2], body.data, body.len, headers);
    }
    sfp_buf_free(&body);
    sf_pose_outcome_free(&o);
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
    int offer = sf_http_negotiate(sf_http_header_value(r, "accept"), offers, 3);
    if (offer < 0) {
        sf_http_respond_error(c, r, 406, "not acceptable",
                              "animations come as model/gltf-binary, application/json or "
                              "application/x-sketchface (Draco frames)");
        return;
    }
    sf_keyframes parsed = {0};
    sf_error err = {0};
    if (!given) {
        const char *type = sf_http_header_value(r, "content-type");
        if (type && !sf_http_media_is(type, SF_MEDIA_JSON)) {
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
    } else if (offer == 2) {
        frames_sketchface(c, r, e, given, fps);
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
