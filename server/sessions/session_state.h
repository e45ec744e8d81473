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

#include "animation.h"
#include "posing.h"
#include "sketchface_proto.h"

#define SF_SESSION_MAX_KEYFRAMES 256
#define SF_SESSION_MAX_POSES 256
#define SF_SESSION_NAME_LEN 64 /* a saved pose's name and its saver's, with the NUL */

typedef struct sf_session_keyframe {
    int64_t id;
    double time;     /* seconds */
    double *fps;     /* 3·n_features */
    double *origin;  /* 3·n_features, and */
    double *coeffs;  /* n_coeffs: the pose's mesh (sf_pose_layered) */
    sf_key_timing timing; /* how the curve leaves it (animation.h) */
} sf_session_keyframe;

/* A stroke of an earlier keep edit, kept to be shown: the view it was drawn
 * in, its points, the group it was read as (-1: none). */
typedef struct sf_drawn_stroke {
    double right[3], up[3];
    int n;
    double *uv;
    int group;
} sf_drawn_stroke;

/* A pose of the session's library: saved by name, applied or keyframed later. */
typedef struct sf_session_pose {
    char name[SF_SESSION_NAME_LEN];
    char saved_by[SF_SESSION_NAME_LEN];
    double time;     /* wall seconds when saved */
    double *fps;     /* 3·n_features */
    double *origin;  /* 3·n_features, and */
    double *coeffs;  /* n_coeffs, as a keyframe's */
} sf_session_pose;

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
    unsigned char *dragged_mask; /* n_features: 1 where dragged_uv holds a point of the view */
    double *dragged_uv;         /* 2·n_features */
    sf_rest rest;               /* SF_REST_KEEP or SF_REST_INFER */
    unsigned char *pinned;      /* n_features: the pins the input was posed with */
    unsigned char *pins;        /* n_features: the session's pins, for edits to come */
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
    /* The pose library, in the order saved. */
    int n_poses;
    sf_session_pose *poses;
    /* The strokes of the keep edits before this one, oldest first (at most
     * SF_MAX_STROKES): shown, not posed from. */
    int n_drawn;
    sf_drawn_stroke *drawn;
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

/* Keep the input's strokes as drawn ones (read as groups[k], per stroke, or
 * NULL), before a keep edit replaces the input; the oldest go past
 * SF_MAX_STROKES. -1 on OOM (s unchanged). */
int sf_session_state_keep_drawn(sf_session_state *s, const int *groups);
/* dst's drawn strokes become a copy of src's (-1 on OOM); or none. */
int sf_session_state_copy_drawn(sf_session_state *dst, const sf_session_state *src);
void sf_session_state_drop_drawn(sf_session_state *s);

/* Back to the neutral (no input, no coefficients, no drawn strokes);
 * keyframes, pins and the library stay. */
void sf_session_state_clear(sf_session_state *s, const double *neutral_fps);

/* The pose library. save: the current pose under name (1 to 63 bytes, no
 * control characters); -1 if the name is taken or bad, the library full,
 * or on OOM. find: its index or -1. apply: make pose k the base of a keep
 * edit with no input yet (the result is the saved pose). */
int sf_session_state_save_pose(sf_session_state *s, const char *name, const char *by, double time);
int sf_session_state_find_pose(const sf_session_state *s, const char *name);
int sf_session_state_delete_pose(sf_session_state *s, const char *name);
/* -1 if there is no pose `name`, or `to` is taken or not a good name. */
int sf_session_state_rename_pose(sf_session_state *s, const char *name, const char *to);
void sf_session_state_apply_pose(sf_session_state *s, int k);

/* The two parts an undo may take back on their own: the keyframes, and the
 * pose (input and result). same: a and b have the same part; take: dst
 * gets src's (-1 on OOM, dst unchanged). Pins and the library are neither. */
int sf_session_state_same_keys(const sf_session_state *a, const sf_session_state *b);
int sf_session_state_same_pose(const sf_session_state *a, const sf_session_state *b);
int sf_session_state_take_keys(sf_session_state *dst, const sf_session_state *src);
int sf_session_state_take_pose(sf_session_state *dst, const sf_session_state *src);

/* Remove stroke k of the input (its points and reading); -1 if none. */
int sf_session_state_delete_stroke(sf_session_state *s, int k);

/* The request that recomputes s's result (arrays point into s and into
 * fixed_buf and dragged_buf of n_features entries each). No strokes, fixed
 * or dragged FPs: the result is the origin with the base's coefficients
 * (keep) or the neutral (infer). */
void sf_session_state_request(const sf_session_state *s, sf_method method, sf_stroke *strokes,
                              sf_fixed_fp *fixed_buf, sf_dragged_fp *dragged_buf,
                              sf_pose_request *req);

/* A keyframe of the current pose (pose < 0) or of library pose `pose`. */
int sf_session_state_add_keyframe(sf_session_state *s, double time, int pose, int64_t *id);
int sf_session_state_move_keyframe(sf_session_state *s, int64_t id, double time);
/* How the curve leaves keyframe id; -1 if none. */
int sf_session_state_time_keyframe(sf_session_state *s, int64_t id, sf_key_timing timing);
int sf_session_state_delete_keyframe(sf_session_state *s, int64_t id);

/* Serialise into b / parse (NULL when the bytes are not a state of n_fp3).
 * A version-1 blob (before region coefficients) is an infer state; one of
 * another n_coeffs (the character's regions changed) keeps its FPs as its
 * origin, without coefficients or a keep edit to replay. */
void sf_session_state_encode(const sf_session_state *s, sfp_buf *b);
sf_session_state *sf_session_state_decode(const void *data, size_t len, int n_fp3, int n_coeffs);

#endif
