/* A session's edit messages decoded: a WebSocket text message
 * ({"type": ..., "ref": ..., ...}) or a binary POSE frame becomes an edit,
 * or an error to send back. Pure: no session, no reply, no state. */
#ifndef SF_SESSION_EDIT_H
#define SF_SESSION_EDIT_H

#include <stddef.h>
#include <stdint.h>

#include "animation.h"
#include "pose_frames.h"
#include "pose_json.h"
#include "sketchface_proto.h"

typedef enum sf_edit_kind {
    SF_EDIT_INPUT,          /* stroke, set_fps (or a POSE frame): strokes and/or fixed FPs */
    SF_EDIT_CLEAR,
    SF_EDIT_UNDO,
    SF_EDIT_REDO,
    SF_EDIT_KEYFRAME_ADD,
    SF_EDIT_KEYFRAME_MOVE,
    SF_EDIT_KEYFRAME_DELETE,
    SF_EDIT_KEYFRAME_SET,   /* id, timing: how the curve leaves it */
    SF_EDIT_PIN,            /* ids: FPs and regions; pins are the session's */
    SF_EDIT_UNPIN,
    SF_EDIT_MIRROR,         /* to_left: which side receives the other's offsets */
    SF_EDIT_DELETE_STROKE,  /* index */
    SF_EDIT_RELABEL,        /* index, reading: another reading of a stroke of the input */
    SF_EDIT_SAVE_POSE,      /* name */
    SF_EDIT_APPLY_POSE,
    SF_EDIT_DELETE_POSE,
    SF_EDIT_RENAME_POSE,    /* name, to */
} sf_edit_kind;

typedef struct sf_edit {
    sf_edit_kind kind;
    char type[24];                /* its name on the wire (the state's "edit", the log's kind) */
    struct json_t *ref;           /* the client's "ref", echoed in the answer (held), or NULL */
    const sf_pose_request *input; /* SF_EDIT_INPUT: points into one of the three below */
    double time;                  /* keyframe add and move: seconds, in 0-3600 */
    int64_t key;                  /* keyframe move and delete: its id (-1: none given) */
    unsigned char *mask;          /* pin, unpin: per FP, the ones named */
    int to_left;                  /* mirror */
    int index;                    /* delete_stroke, relabel */
    sf_reading reading;           /* relabel (group -1: the labelling's own) */
    char name[64];                /* save_pose, apply_pose, delete_pose; keyframe_add: a pose, or "" */
    char to[64];                  /* rename_pose: the new name */
    char gesture[40];             /* drag_fp: the pointer gesture it is a step of, or "" */
    int scope;                    /* undo: 0 the last edit, 1 the pose's, 2 the keyframes' */
    sf_key_timing timing;         /* keyframe add, move, set: interpolation and easing */
    int has_timing;
    char *logged;                 /* the edit as the session log keeps it */
    sf_pose_json pj;
    sf_frame_request fr;
    sfp_pose_request frame;
    int have_pj, have_fr, have_frame;
} sf_edit;

/* Why a message is refused: its status, error and detail as the error
 * message carries them (PROTOCOL.md, sessions), and the ref to echo. */
typedef struct sf_edit_error {
    int status;
    const char *error;
    char detail[256];
    struct json_t *ref;           /* held, or NULL */
} sf_edit_error;

/* Decode one message for a session of e (frames up to max_frame bytes).
 * 0: *out holds the edit (sf_edit_free it); -1: *err says why (free it
 * with sf_edit_error_free). Either way the other one is empty. */
int sf_edit_decode(const unsigned char *data, size_t len, int binary, const sf_entry *e,
                   size_t max_frame, sf_edit *out, sf_edit_error *err);
void sf_edit_free(sf_edit *ed);
void sf_edit_error_free(sf_edit_error *err);

#endif
