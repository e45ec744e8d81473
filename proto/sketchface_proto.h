/* The sketchface binary protocol (proto/PROTOCOL.md): one C codec shared by
 * the server and the C client. Pure C11, no dependencies; every decoder
 * bounds-checks its input and never reads past the bytes it is given.
 *
 * A frame is a 16-byte header followed by a payload:
 *   u32 magic "SKFP" · u8 version (1 or 2) · u8 type · u16 flags (0)
 *   · u32 request id · u32 payload length        (all little-endian)
 * Replies carry the request id of the request they answer, so a client may
 * pipeline requests on one connection. */
#ifndef SKETCHFACE_PROTO_H
#define SKETCHFACE_PROTO_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define SFP_MAGIC 0x50464b53u /* "SKFP" read as a little-endian u32 */
/* A frame is written in the lowest version that holds it: SFP_VERSION (1)
 * for everything but a POSE request with local control (rest, base, pins),
 * which is version 2. Receivers take versions 1 to SFP_VERSION_MAX. */
#define SFP_VERSION 1
#define SFP_VERSION_2 2
#define SFP_VERSION_3 3
#define SFP_VERSION_MAX 3
#define SFP_HEADER_SIZE 16
#define SFP_MAX_STRING 65535
#define SFP_DEFAULT_MAX_PAYLOAD (16u << 20)

/* Message types. Requests have the high bit clear, replies set. */
typedef enum sfp_type {
    SFP_LIST_CHARACTERS = 0x01, /* empty payload */
    SFP_POSE = 0x02,
    SFP_MESH = 0x03,
    SFP_CHARACTERS = 0x81,
    SFP_POSE_REPLY = 0x82,
    SFP_MESH_REPLY = 0x83,
    SFP_ERROR = 0xff
} sfp_type;

/* Mesh encodings in pose and mesh replies. */
typedef enum sfp_mesh_format {
    SFP_MESH_NONE = 0,
    SFP_MESH_DRACO = 1, /* Draco bitstream */
    SFP_MESH_RAW = 2,   /* little-endian float32 xyz per vertex, OBJ order */
    SFP_MESH_DRACO_POINTS = 3, /* pose stream: a Draco point cloud, positions only, in
                                * the decoded order of the character's Draco mesh */
    SFP_MESH_WEIGHTS = 4 /* the mesh as weights of the character's morph basis (basis.glb):
                          * u32 basis tag, u16 n_targets, u16 n_runs, then per run
                          * u16 first, u16 count, count × f32 (sfp_put_weights) */
} sfp_mesh_format;

/* Result of a decode call. */
typedef enum sfp_status {
    SFP_OK = 0,
    SFP_NEED_MORE,     /* frame header: not enough bytes yet */
    SFP_BAD_MAGIC,
    SFP_BAD_VERSION,
    SFP_TOO_LARGE,     /* payload length over the caller's limit */
    SFP_TRUNCATED,     /* payload ends inside a field */
    SFP_TRAILING,      /* bytes left after the last field */
    SFP_BAD_VALUE,     /* a field is out of range (NaN, unknown enum, ...) */
    SFP_UNKNOWN_TYPE,
    SFP_NOMEM
} sfp_status;

const char *sfp_status_message(sfp_status s);

typedef struct sfp_header {
    uint8_t version, type;
    uint16_t flags;
    uint32_t request_id;
    uint32_t length; /* payload bytes */
} sfp_header;

/* Parse a frame header from the first n bytes of data. SFP_NEED_MORE while
 * n < SFP_HEADER_SIZE; then SFP_BAD_MAGIC, SFP_BAD_VERSION (not 1 to
 * SFP_VERSION_MAX), or SFP_TOO_LARGE
 * when length > max_payload. Once n >= SFP_HEADER_SIZE, h is filled even on
 * error, so the caller can answer with the frame's request id. The type is
 * not checked: that is the caller's job. */
sfp_status sfp_header_decode(const void *data, size_t n, size_t max_payload,
                             sfp_header *h);

/* A string inside a decoded message: points into the payload (not
 * NUL-terminated). */
typedef struct sfp_str {
    const char *s;
    uint16_t len;
} sfp_str;

/* ---- Growable output buffer used by every encoder ----
 * Start from a zeroed sfp_buf ({0}); frames are appended back to back. */
typedef struct sfp_buf {
    unsigned char *data;
    size_t len, cap;
    int failed; /* an allocation failed: the contents are incomplete */
} sfp_buf;

void sfp_buf_free(sfp_buf *b);
/* Start a frame: writes the header with a length to be patched by
 * sfp_frame_end. Returns the frame's offset in b. A payload-less request
 * (SFP_LIST_CHARACTERS) is sfp_frame_begin then sfp_frame_end. */
size_t sfp_frame_begin(sfp_buf *b, sfp_type type, uint32_t request_id);
/* Set the header flags, or the version, of the frame at frame_offset (after
 * sfp_frame_begin: a frame that needs a later version than SFP_VERSION). */
void sfp_frame_set_flags(sfp_buf *b, size_t frame_offset, uint16_t flags);
void sfp_frame_set_version(sfp_buf *b, size_t frame_offset, uint8_t version);
/* POSE header flag: reply with the rig's weights (a version-2 POSE_REPLY).
 * A server that does not know it ignores it and replies in version 1. */
#define SFP_FLAG_RIG_WEIGHTS 0x0001u
void sfp_frame_end(sfp_buf *b, size_t frame_offset);
/* Primitive writers (little-endian). */
void sfp_put_u8(sfp_buf *b, uint8_t v);
void sfp_put_u16(sfp_buf *b, uint16_t v);
void sfp_put_u32(sfp_buf *b, uint32_t v);
void sfp_put_f32(sfp_buf *b, float v);
void sfp_put_str(sfp_buf *b, const char *s, size_t len); /* len clipped to 65535 */
void sfp_put_bytes(sfp_buf *b, const void *p, size_t n);

/* ---- Messages ----
 * Encoders append one whole frame to b and do not validate their input.
 * Decoders take a payload (the bytes after the header) and check every
 * field; on any status but SFP_OK, m holds nothing to free. */

/* SFP_ERROR: an HTTP-style status (400, 404, 413, ...), a short error and a
 * detail, as in the HTTP API's {"error", "detail"}. */
typedef struct sfp_error_msg {
    uint16_t status;
    sfp_str error, detail;
} sfp_error_msg;

void sfp_encode_error(sfp_buf *b, uint32_t request_id, uint16_t status,
                      const char *error, const char *detail);
sfp_status sfp_decode_error(const void *payload, size_t n, sfp_error_msg *m);

/* SFP_POSE request. */
#define SFP_VIEW_NAMED 0 /* view_name: front, left, right, top, ... */
#define SFP_VIEW_AXES 1  /* right[3], up[3] */

typedef struct sfp_stroke {
    uint32_t n;       /* points */
    const float *uv;  /* n×2 */
} sfp_stroke;

typedef struct sfp_fixed_fp {
    uint16_t feature; /* index in the character's FP table (features.tsv order) */
    float xyz[3];
} sfp_fixed_fp;

/* Version 2: what becomes of the FPs a request says nothing about. */
#define SFP_REST_DEFAULT 0 /* keep with a base, infer without */
#define SFP_REST_INFER 1
#define SFP_REST_KEEP 2
/* Version 2: the pose a request edits. */
#define SFP_BASE_NONE 0 /* the neutral */
#define SFP_BASE_POSE 1 /* base_pose: a training pose's name */
#define SFP_BASE_FPS 2  /* base_fps: every FP, table order */

/* Version 3: an FP moved by hand to a point of the request's view. */
typedef struct sfp_dragged_fp {
    uint16_t feature;
    float uv[2];
} sfp_dragged_fp;

typedef struct sfp_pose_request {
    sfp_str character;
    uint8_t view_kind;
    sfp_str view_name;
    float right[3], up[3];
    uint8_t method;      /* 0 default, 1 paper */
    uint8_t mesh_format; /* sfp_mesh_format */
    uint16_t n_strokes;
    sfp_stroke *strokes;
    uint16_t n_fixed;
    sfp_fixed_fp *fixed;
    /* Local control (version 2; all zero in a version-1 frame). */
    uint8_t rest;           /* SFP_REST_* */
    uint8_t base_kind;      /* SFP_BASE_* */
    sfp_str base_pose;      /* SFP_BASE_POSE */
    uint16_t n_base;        /* SFP_BASE_FPS: FPs in base_fps (the server wants them all) */
    float *base_fps;        /* n_base×3 */
    uint16_t n_pins;
    uint16_t *pins;         /* FP indices that must not move */
    uint16_t n_pin_regions;
    sfp_str *pin_regions;   /* region names ("brow_r", "mouth", ...): all their FPs */
    /* Version 3 (zero before). */
    uint16_t n_dragged;
    sfp_dragged_fp *dragged;
    void *storage_;      /* owned by the decoder: free with sfp_pose_request_free */
} sfp_pose_request;

/* The version r needs: SFP_VERSION_3 with dragged FPs, SFP_VERSION_2 when it
 * uses local control (rest, base_kind, pins or pin regions not zero), else
 * SFP_VERSION. */
uint8_t sfp_pose_request_version(const sfp_pose_request *r);
/* Written in the version r needs: without local control, byte for byte the
 * version-1 frame. */
void sfp_encode_pose_request(sfp_buf *b, uint32_t request_id, const sfp_pose_request *r);
/* The payload of a frame of the given header version (1 to 3; any other is
 * SFP_BAD_VERSION): version 1 ends after the fixed FPs, version 2 has the
 * local-control fields after them, version 3 the dragged FPs after those. Floats must be finite. The arrays are
 * allocated (one block); strings point into payload, which must outlive m. */
sfp_status sfp_decode_pose_request_version(const void *payload, size_t n, uint8_t version,
                                           sfp_pose_request *m);
/* A version-1 payload (sfp_decode_pose_request_version with SFP_VERSION). */
sfp_status sfp_decode_pose_request(const void *payload, size_t n, sfp_pose_request *m);
void sfp_pose_request_free(sfp_pose_request *m);

/* SFP_POSE_REPLY. */
typedef struct sfp_placed {
    uint16_t feature;
    float uv[2];
} sfp_placed;

typedef struct sfp_stroke_labels {
    uint32_t n_points;
    int16_t *point_feature; /* per point: FP index, or -1 */
    uint16_t n_placed;
    sfp_placed *placed;
} sfp_stroke_labels;

typedef struct sfp_pose_reply {
    uint16_t component;
    uint16_t n_features;
    float *fps;                 /* n_features×3, FP table order */
    float stage_ms[4];          /* labelling, completion, mesh, encoding */
    uint16_t n_strokes;
    sfp_stroke_labels *strokes;
    uint8_t mesh_format;
    uint32_t mesh_size;
    const unsigned char *mesh;  /* points into the payload */
    /* Version 2 (asked for by SFP_FLAG_RIG_WEIGHTS; zero before): the
     * weights of the rig's targets (the character's example poses after the
     * neutral, CHARACTERS order), each within its range ([0, 1], or an
     * imported rig's own), that best reproduce the mesh, and the RMS
     * distance (cm) they leave. */
    uint16_t n_rig;
    float *rig_weights;
    float rig_residual_cm;
    void *storage_;
} sfp_pose_reply;

/* Version 2 when r->n_rig > 0, else version 1. */
void sfp_encode_pose_reply(sfp_buf *b, uint32_t request_id, const sfp_pose_reply *r);
/* The payload of a frame of the given header version (1 or 2). */
sfp_status sfp_decode_pose_reply_version(const void *payload, size_t n, uint8_t version,
                                         sfp_pose_reply *m);
/* A version-1 payload. */
sfp_status sfp_decode_pose_reply(const void *payload, size_t n, sfp_pose_reply *m);
void sfp_pose_reply_free(sfp_pose_reply *m);

/* Mesh bytes of format SFP_MESH_WEIGHTS: weights w (n_targets) of basis
 * tag, whose targets come in n_blocks blocks starting at block_first (the
 * first 0, ascending): one run per block that has a non-zero weight, so a
 * pose that moves one region costs that region's weights alone. */
void sfp_put_weights(sfp_buf *b, uint32_t basis, uint16_t n_targets, const float *w,
                     uint16_t n_blocks, const uint16_t *block_first);
/* Decode such bytes (n of them) into w (cap floats: zero outside the runs);
 * *basis and *n_targets get the header's. SFP_BAD_VALUE for runs out of
 * order, past n_targets or cap, and non-finite weights. */
sfp_status sfp_decode_weights(const void *mesh, size_t n, uint32_t *basis, uint16_t *n_targets,
                              float *w, size_t cap);

/* SFP_MESH request: a training pose's mesh (empty pose name: neutral). */
typedef struct sfp_mesh_request {
    sfp_str character, pose;
    uint8_t mesh_format; /* SFP_MESH_DRACO, SFP_MESH_RAW or SFP_MESH_DRACO_POINTS */
} sfp_mesh_request;

void sfp_encode_mesh_request(sfp_buf *b, uint32_t request_id, const sfp_mesh_request *r);
sfp_status sfp_decode_mesh_request(const void *payload, size_t n, sfp_mesh_request *m);

/* SFP_MESH_REPLY. */
typedef struct sfp_mesh_reply {
    uint8_t mesh_format;
    uint32_t n_vertices;
    uint32_t mesh_size;
    const unsigned char *mesh; /* points into the payload */
} sfp_mesh_reply;

void sfp_encode_mesh_reply(sfp_buf *b, uint32_t request_id, const sfp_mesh_reply *r);
sfp_status sfp_decode_mesh_reply(const void *payload, size_t n, sfp_mesh_reply *m);

/* SFP_CHARACTERS reply. */
#define SFP_FP_SKETCHABLE 1u
#define SFP_FP_BOUNDARY 2u

typedef struct sfp_feature {
    sfp_str id, name, group;
    uint8_t flags; /* SFP_FP_* */
} sfp_feature;

typedef struct sfp_character {
    sfp_str id;
    uint32_t n_vertices, n_faces;
    uint16_t n_features;
    sfp_feature *features;
    uint16_t n_poses;
    sfp_str *poses;
} sfp_character;

typedef struct sfp_characters {
    uint16_t n;
    sfp_character *characters;
    void *storage_;
} sfp_characters;

void sfp_encode_characters(sfp_buf *b, uint32_t request_id, const sfp_characters *r);
sfp_status sfp_decode_characters(const void *payload, size_t n, sfp_characters *m);
void sfp_characters_free(sfp_characters *m);

#ifdef __cplusplus
}
#endif

#endif
