/* Keyframe animations as JSON, for `sketchface animate` and
 * POST /v1/characters/{id}/animate:
 *   {"tension": 0, "keyframes": [{"time": 0.0, "pose": "smile", "name": "..."},
 *                                {"time": 0.5, "feature_points": {"8.3": [x,y,z], ... all}}]} */
#ifndef SF_KEYFRAMES_JSON_H
#define SF_KEYFRAMES_JSON_H

#include <stddef.h>

#include "animation.h"
#include "model.h"

/* text into k (sorted and checked); tension < 0: the text's (default 0). */
sf_code sf_keyframes_json_parse(const char *text, size_t len, const sf_model *m, double tension,
                                sf_keyframes *k, sf_error *err);

#endif
