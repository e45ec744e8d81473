/* One step of a shared session's history: what has been sketched or set
 * (the input the pose is computed from), the resulting FPs, and the
 * keyframes. Copied on every edit (undo/redo walk the copies) and stored
 * as a blob in SQLite (session_store.h). */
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
    /* Result. */
    double *fps;                /* 3·n_features */
    int component;              /* -1: neutral (no input) */
    /* Animation. */
    int n_keys;
    sf_session_keyframe *keys;  /* sorted by time */
    int64_t next_key_id;
} sf_session_state;

/* The empty state (neutral FPs, no input, no keyframes). NULL on OOM. */
sf_session_state *sf_session_state_new(int n_features, const double *neutral_fps);
sf_session_state *sf_session_state_copy(const sf_session_state *s);
void sf_session_state_free(sf_session_state *s);

/* Append strokes (n points each; uv pairs) in view v; strokes of another
 * view first become fixed FPs (those the current result placed). -1 over
 * SF_MAX_STROKES or on OOM. */
int sf_session_state_add_strokes(sf_session_state *s, const sf_view *v, int n_strokes,
                                 const sf_stroke *strokes, const sf_pose_result *placed);

/* The request that recomputes s->fps (arrays point into s and into fixed_buf
 * of n_features entries). n_strokes + n_fixed == 0 means neutral. */
void sf_session_state_request(const sf_session_state *s, sf_method method, sf_stroke *strokes,
                              sf_fixed_fp *fixed_buf, sf_pose_request *req);

int sf_session_state_add_keyframe(sf_session_state *s, double time, int64_t *id);
int sf_session_state_move_keyframe(sf_session_state *s, int64_t id, double time);
int sf_session_state_delete_keyframe(sf_session_state *s, int64_t id);

/* Serialise into b / parse (NULL when the bytes are not a state of n_fp3). */
void sf_session_state_encode(const sf_session_state *s, sfp_buf *b);
sf_session_state *sf_session_state_decode(const void *data, size_t len, int n_fp3);

#endif
