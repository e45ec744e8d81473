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
#include "pose_job.h"
#include "registry.h"
#include "server.h"

static const char *const offers[] = {SF_MEDIA_GLB, SF_MEDIA_JSON, SF_MEDIA_FRAMES};

/* Draco frames cost ~1-5 ms each: a bound keeps one reply to seconds. */
#define MAX_DRACO_FRAMES 600
/* Draco frames are streamed in parts of about this many bytes (~16 frames
 * of the bundled face): the next part is encoded once the client has read
 * most of what is queued, so a reply holds one part in memory. */
#define PART_BYTES (256u << 10)

/* An animation reply, built on a compute thread (a 600-frame Draco reply,
 * or a 256-keyframe JSON one, used to stall the event loop for seconds):
 * the job owns its keyframes; the loop only sends what it made. */
typedef struct anim_job {
    sf_job job;                 /* job.owner: the connection, NULL once it closed */
    const sf_entry *entry;
    sf_keyframes k;
    double fps;
    int offer;
    int weights;                /* ?mesh=weights (JSON): keyframe weights and frame blends */
    int rig;                    /* ?targets=rig (glTF): weight curves on the rig's own targets */
    /* the reply */
    int status;
    const char *error;
    sf_error err;
    sfp_buf body;               /* all of it, or (Draco frames) the part made last */
    char headers[128];
    /* Draco frames: the frames, the next to encode, the mesh being made */
    sf_anim_frames frames;
    int next_frame;
    int counted;                /* frames already in the metrics */
    int streaming;              /* its head went out: parts follow */
    sf_pose_outcome o;
} anim_job;

static int fail(anim_job *j, int status, const char *error)
{
    j->status = status;
    j->error = error;
    return status;
}

static void put_json(anim_job *j, json_t *doc)
{
    /* As every JSON reply is written (sf_http_respond_json). */
    char *text = doc ? json_dumps(doc, JSON_COMPACT | JSON_REAL_PRECISION(7)) : NULL;
    json_decref(doc);
    if (text)
        sfp_put_bytes(&j->body, text, strlen(text));
    free(text);
    if (!text || j->body.failed)
        fail(j, 503, "out of memory");
}

/* ?mesh=weights: the keyframes' morph weights (basis.glb's targets) once, and
 * per frame the spline's blend of the keyframes: frame i's weights are
 * Σ_k blend[i][k] keyframe_weights[k], exactly (the maps are linear), so a
 * client plays the animation on the face it already shows. */
static void frames_weights(anim_job *j, const sf_anim_frames *f)
{
    const sf_keyframes *k = &j->k;
    const sf_model *m = &j->entry->model;
    int n = m->morph.n_targets;
    float *w = k->weights ? NULL : malloc(sizeof *w * (size_t)n * k->n);
    const float *kw = k->weights ? k->weights : w;
    json_t *keys = json_array(), *frames = json_array();
    for (int i = 0; kw && i < k->n; i++) {
        if (w && sf_morph_weights(m, k->values + (size_t)i * k->dim, NULL, w + (size_t)n * i,
                                  &j->err) != SF_OK) {
            fail(j, 500, "posing failed");
            break;
        }
        json_t *row = json_array();
        for (int t = 0; t < n; t++)
            json_array_append_new(row, json_real(kw[(size_t)n * i + t]));
        json_array_append_new(keys, row);
    }
    for (int i = 0; i < f->n_frames; i++) {
        json_t *blend = json_array();
        for (int q = 0; q < k->n; q++)
            json_array_append_new(blend, json_real(f->weights[(size_t)i * k->n + q]));
        json_array_append_new(frames, json_pack("{s:f, s:o}", "time", f->times[i], "blend", blend));
    }
    free(w);
    char tag[16];
    snprintf(tag, sizeof tag, "%08x", (unsigned)m->morph.tag);
    if (j->status != 200 || !kw) {
        json_decref(keys), json_decref(frames);
        if (j->status == 200)
            fail(j, 503, "out of memory");
        return;
    }
    put_json(j, json_pack("{s:f, s:f, s:i, s:s, s:o, s:o}", "fps", j->fps, "tension", k->tension,
                          "keyframes", k->n, "basis", tag, "keyframe_weights", keys, "frames",
                          frames));
}

static void frames_json(anim_job *j)
{
    const sf_keyframes *k = &j->k;
    sf_anim_frames f;
    if (sf_animation_frames_timed(k->times, k->timing, k->n, k->tension, j->fps, &f, &j->err) !=
        SF_OK) {
        fail(j, 400, "bad animation");
        return;
    }
    if (j->weights) {
        frames_weights(j, &f);
        sf_anim_frames_free(&f);
        return;
    }
    json_t *frames = json_array();
    double *fp = malloc(sizeof *fp * (size_t)k->dim);
    for (int i = 0; fp && i < f.n_frames; i++) {
        sf_spline_blend(f.weights + (size_t)i * k->n, k->n, k->values, k->dim, fp);
        json_t *xyz = json_array();
        for (int d = 0; d < k->dim; d += 3)
            json_array_append_new(xyz, json_pack("[f,f,f]", fp[d], fp[d + 1], fp[d + 2]));
        json_array_append_new(frames, json_pack("{s:f, s:o}", "time", f.times[i],
                                                "feature_points", xyz));
    }
    free(fp);
    put_json(j, json_pack("{s:f, s:f, s:i, s:o}", "fps", j->fps, "tension", k->tension,
                          "keyframes", k->n, "frames", frames));
    sf_anim_frames_free(&f);
}

/* The frames' timing and the buffers every part reuses; the reply's status
 * (200, or the failure's with j's error set). */
static int frames_start(anim_job *j)
{
    const sf_keyframes *k = &j->k;
    const sf_model *m = &j->entry->model;
    if (sf_animation_frames_timed(k->times, k->timing, k->n, k->tension, j->fps, &j->frames,
                                  &j->err) != SF_OK)
        return fail(j, 400, "bad animation");
    if (j->frames.n_frames > MAX_DRACO_FRAMES) {
        sf_fail(&j->err, SF_ERR_INVALID,
                "%d frames; Draco frames are limited to %d: lower fps, or ask for glTF",
                j->frames.n_frames, MAX_DRACO_FRAMES);
        return fail(j, 400, "too many frames");
    }
    j->o.result.component = -1; /* no FP-model component: a blend of keyframes */
    j->o.result.fps = malloc(sizeof(double) * (size_t)k->dim);
    j->o.result.vertices = malloc(sizeof(double) * 3 * (size_t)m->character.n_vertices);
    if (!j->o.result.fps || !j->o.result.vertices)
        return fail(j, 503, "out of memory");
    snprintf(j->headers, sizeof j->headers, "Vary: Accept\r\nX-Sketchface-Frames: %d\r\n",
             j->frames.n_frames);
    return 200;
}

/* The next part of the Draco frames: frame i's mesh is posed from its own
 * FPs (as `sketchface animate --obj-dir`), or blended from the keyframes'
 * own meshes where they have them (a session's), and Draco-encoded; the
 * frames go back to back, request id i. */
static void frames_sketchface(anim_job *j)
{
    if (!j->o.result.vertices && frames_start(j) != 200)
        return;
    const sf_keyframes *k = &j->k;
    const sf_entry *e = j->entry;
    const sf_model *m = &e->model;
    const sf_anim_frames *f = &j->frames;
    sf_pose_outcome *o = &j->o;
    sfp_pose_request want = {.mesh_format = SFP_MESH_DRACO};
    j->body.len = 0;
    for (; j->next_frame < f->n_frames && j->status == 200 && j->body.len < PART_BYTES;
         j->next_frame++) {
        int i = j->next_frame;
        double t0 = sf_monotonic_seconds();
        sf_spline_blend(f->weights + (size_t)i * k->n, k->n, k->values, k->dim, o->result.fps);
        if (k->meshes) /* the FP → mesh map is affine: a blend of the keyframes' meshes */
            sf_spline_blend(f->weights + (size_t)i * k->n, k->n, k->meshes,
                            3 * m->character.n_vertices, o->result.vertices);
        else if (sf_model_fps_to_mesh(m, o->result.fps, o->result.vertices, &j->err) != SF_OK)
            j->status = 500;
        o->stage_seconds[2] = sf_monotonic_seconds() - t0;
        o->mesh.len = 0;
        if (j->status == 200 &&
            sf_pose_encode_mesh(e, o->result.vertices, SF_MESH_FORMAT_DRACO, &o->mesh,
                                &o->stage_seconds[3], &j->err) != SF_OK)
            j->status = 500;
        if (j->status == 200)
            sf_frame_pose_reply(&j->body, (uint32_t)i, e, &want, o);
    }
    if (j->body.failed && j->status == 200)
        j->status = 503;
    if (j->status != 200)
        j->error = "animation frames failed";
}

static void frames_glb(anim_job *j)
{
    sf_gltf_buf glb = {0};
    int n_frames = 0;
    double rms = 0.0;
    sf_code rc = j->rig ? sf_gltf_rig_animation(&j->entry->model, &j->k, j->fps, &glb, &n_frames,
                                                &rms, &j->err)
                        : sf_gltf_keyframe_animation(&j->entry->model, &j->k, j->fps, &glb,
                                                     &n_frames, &j->err);
    if (rc != SF_OK) {
        fail(j, j->err.code == SF_ERR_NOMEM ? 503 : 400, "bad animation");
    } else {
        sfp_put_bytes(&j->body, glb.data, glb.len);
        if (j->body.failed)
            fail(j, 503, "out of memory");
    }
    free(glb.data);
    if (j->rig) /* how far the rig's weights are from the frames' meshes */
        snprintf(j->headers, sizeof j->headers, "Vary: Accept\r\nX-Sketchface-Rig-Residual-Cm: %.4f\r\n",
                 rms);
    else
        snprintf(j->headers, sizeof j->headers, "Vary: Accept\r\n");
}

/* On a compute thread: only the job's own data and the read-only model. */
static void anim_run(sf_job *job)
{
    anim_job *j = (anim_job *)job;
    j->status = 200;
    if (j->offer == 1)
        frames_json(j);
    else if (j->offer == 2)
        frames_sketchface(j);
    else
        frames_glb(j);
}

/* Draco frames: queue the part made, and have the next made once the
 * client has read most of it. 1 while parts are still to come. */
static int stream_part(anim_job *j, sf_conn *c, sf_http_request *r)
{
    if (!j->streaming && j->status == 200) {
        sf_http_stream_begin(c, r, 200, offers[j->offer], j->headers);
        j->streaming = 1;
    }
    if (j->status == 200)
        sf_http_stream_write(c, r, j->body.data, j->body.len);
    c->srv->metrics.animation_frames += (uint64_t)(j->next_frame - j->counted);
    j->counted = j->next_frame;
    if (j->status == 200 && j->next_frame < j->frames.n_frames && !r->head) {
        sf_conn_job_resume_when_drained(c, c->srv->pool, &j->job);
        return 1;
    }
    sf_http_stream_end(c, r, j->status == 200);
    return 0;
}

static void anim_done(sf_job *job)
{
    anim_job *j = (anim_job *)job;
    sf_conn *c = job->owner;
    if (c) {
        c->job = NULL;
        sf_http_request *r = sf_http_current_request(c);
        if (j->offer == 2 && (j->streaming || j->status == 200)) {
            if (stream_part(j, c, r)) {
                sf_conn_progress(c); /* write it; the job comes back when drained */
                return;
            }
        } else if (j->status != 200) {
            sf_http_respond_error(c, r, j->status, j->error,
                                  j->status == 503 && !j->err.message[0] ? "out of memory"
                                                                        : j->err.message);
        } else {
            sf_http_respond(c, r, 200, offers[j->offer], j->body.data, j->body.len, j->headers);
        }
    }
    sf_keyframes_free(&j->k);
    sfp_buf_free(&j->body);
    sf_anim_frames_free(&j->frames);
    sf_pose_outcome_free(&j->o);
    sf_entry_release(j->entry);
    free(j);
    if (c)
        sf_conn_progress(c); /* write the reply, then the pipelined requests */
}

void sf_api_animate(sf_conn *c, sf_http_request *r, const sf_entry *e, sf_keyframes *given)
{
    char text[32];
    double fps = 24;
    int q = sf_http_query_param(r, "fps", text, sizeof text);
    if (q < 0 || (q > 0 && !(fps = strtod(text, NULL)))) {
        sf_http_respond_error(c, r, 400, "bad query", "fps=N, frames per second in (0, 240]");
        return;
    }
    int offer = sf_http_negotiate(sf_http_header_value(r, "accept"), offers, 3);
    char mq[16], tq[16];
    int weights = sf_http_query_param(r, "mesh", mq, sizeof mq) > 0 && !strcmp(mq, "weights") ? 2 : 0;
    int tf = sf_http_query_param(r, "targets", tq, sizeof tq);
    int rig = tf > 0 && !strcmp(tq, "rig");
    if (tf < 0 || (tf > 0 && (!rig || offer != 0))) {
        sf_http_respond_error(c, r, 400, "bad query",
                              "targets=rig, with a glTF reply (model/gltf-binary): weight curves "
                              "on the rig's own targets");
        return;
    }
    if (weights && offer != 1) {
        sf_http_respond_error(c, r, 406, "not acceptable",
                              "mesh=weights animations come as application/json");
        return;
    }
    if (offer < 0) {
        sf_http_respond_error(c, r, 406, "not acceptable",
                              "animations come as model/gltf-binary, application/json or "
                              "application/x-sketchface (Draco frames)");
        return;
    }
    anim_job *j = calloc(1, sizeof *j);
    if (!j) {
        sf_http_respond_error(c, r, 503, "out of memory", "");
        return;
    }
    if (given) { /* the session's: the job takes them */
        j->k = *given;
        memset(given, 0, sizeof *given);
    } else {
        const char *type = sf_http_header_value(r, "content-type");
        sf_error err = {0};
        if (type && !sf_http_media_is(type, SF_MEDIA_JSON)) {
            sf_http_respond_error(c, r, 415, "unsupported media type", "send application/json");
            free(j);
            return;
        }
        if (sf_keyframes_json_parse((const char *)r->body, r->body_len, &e->model, -1, &j->k,
                                    &err) != SF_OK) {
            sf_http_respond_error(c, r, 400, "bad keyframes", err.message);
            free(j);
            return;
        }
    }
    j->entry = sf_entry_hold(e);
    j->fps = fps;
    j->offer = offer;
    j->weights = weights == 2;
    j->rig = rig;
    j->job.run = anim_run;
    j->job.done = anim_done;
    sf_conn_job_submit(c, &j->job);
}
