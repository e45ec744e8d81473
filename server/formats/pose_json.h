/* Pose requests as JSON (CLI files and the HTTP API):
 *   {"view": "front" | {"right": [x,y,z], "up": [x,y,z]},
 *    "method": "default" | "paper",
 *    "strokes": [[[u,v], ...], ...],
 *    "feature_points": {"8.3": [x,y,z], ...},
 *    "drag": {"8.3": [u,v], ...},      (FPs moved by hand in the view)
 *    "rest": "keep" | "infer",
 *    "base": "pose name" | {"8.3": [x,y,z], ... every FP},
 *    "pins": ["8.3", "brow_l", ...],   (FP ids or region names)
 *    "labels": [{"group": "lips_outer", "first": "8.4", "last": "8.3"} | null, ...]}
 *             (per stroke, a reading forced on it: labeling.h, sf_reading)
 * All keys optional, but a request needs strokes, feature points or a drag.
 * "rest" defaults to keep with a base and infer without; pins need keep. */
#ifndef SF_POSE_JSON_H
#define SF_POSE_JSON_H

#include <stddef.h>

#include "posing.h"

/* A parsed request and the buffers it points into. */
typedef struct sf_pose_json {
    sf_pose_request req;
    sf_stroke *strokes;
    double *points;       /* all stroke points */
    sf_fixed_fp *fixed;
    double *base;         /* 3·n_features, or NULL */
    unsigned char *pinned; /* n_features, or NULL */
    sf_dragged_fp *dragged;
    sf_reading *labels;   /* n_strokes, or NULL */
} sf_pose_json;

/* Parse text (len bytes) for model m. On error returns SF_ERR_INVALID with a
 * message naming the offending key or position. */
sf_code sf_pose_json_parse(const char *text, size_t len, const sf_model *m,
                           sf_pose_json *out, sf_error *err);

/* The same from an object already parsed (a message whose other keys,
 * extra_keys, NULL-terminated, belong to someone else). */
struct json_t;
sf_code sf_pose_json_parse_object(const struct json_t *root, const sf_model *m,
                                  const char *const *extra_keys, sf_pose_json *out, sf_error *err);

void sf_pose_json_free(sf_pose_json *p);

/* A reading {"group", "first", "last"} (names and FP ids) or null (group
 * -1); what names it in messages. */
sf_code sf_pose_json_reading(const struct json_t *v, const sf_model *m, const char *what,
                             sf_reading *r, sf_error *err);

/* FP ids and region names (a JSON array, the value of key, named in
 * messages) into mask (n_features, set where named). */
sf_code sf_pose_json_fp_set(const struct json_t *v, const sf_model *m, const char *key,
                            unsigned char *mask, sf_error *err);

/* The one rule for every JSON document the server and the CLI read: a key
 * given twice is refused (jansson would keep the last silently). */
#define SF_JSON_DECODE_FLAGS JSON_REJECT_DUPLICATES

#endif
