/* One step of a shared session's history: what has been sketched or set
 * (the input the pose is computed from), the resulting pose, and the
 * keyframes. Copied on every edit (undo/redo walk the copies) and stored
 * as a blob in SQLite (session_store.h).
 *
 * A pose is an origin (FPs, posed through the model's global map) with
 * region coefficients on top (posing.h, sf_pose_layered). An input with
 * rest infer (the paper's whole-expression completion) accumulates its
 * strokes and poses them from nothing: the result is its own origin,
 * without coefficients. An input with rest keep is one edit of the pose
 * before it (origin, base_coeffs): the result keeps that origin and adds
 * the edit's coefficients; the input is that edit's alone. Either way the
 * state can be posed again from what it stores, byte for byte. */
#ifndef SF_SESSION_STATE_H
#define SF_SESSION_STATE_H

#include <stddef.h>
#include <stdint.h>

#include "posing.h"
#include "sketchface_proto.h"

#define SF_SESSION_MAX_KEYFRAMES 256

typedef struct sf_session_keyframe {
    int64_t id;
    double time;     /* seconds */
    double *fps;     /* 3·n_features */
    double *origin;  /* 3·n_features, and */
    double *coeffs;  /* n_coeffs: the pose's mesh (sf_pose_layered) */
} sf_session_keyframe;

typedef struct sf_session_state {
    int n_fp3;                  /* 3·n_features */
    /* Input: strokes of one view accumulate; FPs given explicitly (or left
     * by strokes of an earlier view) are fixed. */
    sf_view view;
    int n_strokes;
    int *stroke_n;              /* points per stroke */
    double *points;             /* all strokes' (u, v) */
    int n_points;
    unsigned char *fixed_mask;  /* n_features: 1 where fixed[] holds an FP */
    double *fixed;              /* 3·n_features */
    sf_rest rest;               /* SF_REST_KEEP or SF_REST_INFER */
    unsigned char *pinned;      /* n_features: the keep edit's pins */
    sf_reading *labels;         /* per stroke: the reading asked for (group -1: free) */
    int n_coeffs;               /* region coefficients per pose (sf_regions_n_coeffs) */
    double *base_coeffs;        /* keep: the pose the input edits, on origin */
    /* Result. */
    double *origin;             /* 3·n_features: the pose's origin (see above) */
    double *coeffs;             /* n_coeffs: its region coefficients */
    double *fps;                /* 3·n_features */
    int component;              /* -1: neutral (no input) */
    /* Animation. */
    int n_keys;
    sf_session_keyframe *keys;  /* sorted by time */
    int64_t next_key_id;
} sf_session_state;

/* The empty state (neutral FPs, no input, no keyframes; rest keep).
 * NULL on OOM. */
sf_session_state *sf_session_state_new(int n_features, const double *neutral_fps, int n_coeffs);
sf_session_state *sf_session_state_copy(const sf_session_state *s);
void sf_session_state_free(sf_session_state *s);

/* Append strokes (n points each; uv pairs) in view v; strokes of another
 * view first become fixed FPs (those the current result placed). labels
 * (per stroke, may be NULL) are their forced readings. -1 over
 * SF_MAX_STROKES or on OOM. */
int sf_session_state_add_strokes(sf_session_state *s, const sf_view *v, int n_strokes,
                                 const sf_stroke *strokes, const sf_reading *labels,
                                 const sf_pose_result *placed);

/* Make s the next step after its own result, for an input of rest mode
 * rest: keep starts a new edit of the pose (no input yet, the result as its
 * base); infer goes on accumulating (from the keep edit's input, if the
 * last was one: its strokes are drawn and not yet part of any infer). */
void sf_session_state_begin(sf_session_state *s, sf_rest rest);

/* Back to the neutral (no input, no coefficients); keyframes stay. */
void sf_session_state_clear(sf_session_state *s, const double *neutral_fps);

/* The request that recomputes s's result (arrays point into s and into
 * fixed_buf of n_features entries). n_strokes + n_fixed == 0: the result is
 * the origin with its coefficients, as stored. */
void sf_session_state_request(const sf_session_state *s, sf_method method, sf_stroke *strokes,
                              sf_fixed_fp *fixed_buf, sf_pose_request *req);

int sf_session_state_add_keyframe(sf_session_state *s, double time, int64_t *id);
int sf_session_state_move_keyframe(sf_session_state *s, int64_t id, double time);
int sf_session_state_delete_keyframe(sf_session_state *s, int64_t id);

/* Serialise into b / parse (NULL when the bytes are not a state of n_fp3).
 * A version-1 blob (before region coefficients) is an infer state; one of
 * another n_coeffs (the character's regions changed) keeps its FPs as its
 * origin, without coefficients or a keep edit to replay. */
void sf_session_state_encode(const sf_session_state *s, sfp_buf *b);
sf_session_state *sf_session_state_decode(const void *data, size_t len, int n_fp3, int n_coeffs);

#endif
