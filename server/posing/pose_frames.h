/* Binary-protocol pose requests and replies ↔ the posing library's types
 * (shared by the binary port and HTTP bodies of type application/x-sketchface). */
#ifndef SF_POSE_FRAMES_H
#define SF_POSE_FRAMES_H

#include "pose_service.h"
#include "sketchface_proto.h"

/* What a decoded frame asks for, in library terms. The arrays live in
 * storage (free with sf_frame_request_free). */
typedef struct sf_frame_request {
    sf_pose_request req;
    sf_stroke *strokes;
    double *points;
    sf_fixed_fp *fixed;
    double *base;          /* version 2: the base's FPs, or NULL */
    unsigned char *pinned; /* version 2: per FP, or NULL */
    sf_dragged_fp *dragged; /* version 3 */
} sf_frame_request;

/* Everything the frame says, version 2's local control included (rest,
 * base by pose name or FPs, pins by FP index or region name), checked
 * against e's character as the JSON API checks its "rest", "base", "pins". */
sf_code sf_frame_request_from(const sf_entry *e, const sfp_pose_request *m, sf_frame_request *out,
                              sf_error *err);
void sf_frame_request_free(sf_frame_request *r);

/* mesh format of the frame → ours; 0 when the frame asks for no mesh. */
int sf_frame_mesh_format(const sfp_pose_request *m, sf_mesh_format *f);

/* Append the SFP_POSE_REPLY frame of an outcome. */
void sf_frame_pose_reply(sfp_buf *b, uint32_t request_id, const sf_entry *e,
                         const sfp_pose_request *m, const sf_pose_outcome *o);

/* Append the SFP_CHARACTERS frame listing every character. */
void sf_frame_characters(sfp_buf *b, uint32_t request_id, const sf_registry *r);

/* Append an SFP_ERROR frame; returns status. */
int sf_frame_error(sfp_buf *b, uint32_t request_id, int status, const char *error,
                   const char *detail);

/* Serve one SFP_MESH payload likewise. */
int sf_frame_serve_mesh(sfp_buf *b, uint32_t request_id, const sf_registry *r,
                        const void *payload, size_t n);

/* A training pose's mesh (sf_model_training_mesh) encoded as f, appended
 * to out. */
sf_code sf_training_pose_encode(const sf_entry *e, int pose, sf_mesh_format f, sfp_buf *out,
                                sf_error *err);

#endif
