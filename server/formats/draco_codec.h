/* Draco mesh compression behind a C interface; the implementation is a thin
 * C++ shim over libdraco (draco_codec.cpp: meshes; draco_pose_stream.cpp:
 * the pose stream's frames). An encoder is built once per
 * character and thread (the others cloned from the first): connectivity
 * never changes between poses, so each encode only rewrites the positions. */
#ifndef SF_DRACO_CODEC_H
#define SF_DRACO_CODEC_H

#include <stddef.h>

#include "character.h"
#include "sf_error.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct sf_draco_opts {
    int position_bits; /* quantisation of positions, 1-30 (14 is a good default) */
    int speed;         /* Draco encoding speed 0 (smallest) - 10 (fastest) */
    int sequential;    /* 1: sequential connectivity (keeps vertex order, larger) */
    int stream_entropy; /* 1: sf_draco_stream_encode_raw gives entropy-coded frames
                           too (no template is built) */
    int draco_writer;   /* 1: every mesh from Draco's encoder, no templated writer
                           (the same bytes, slower; for A/B measurements) */
} sf_draco_opts;

/* sketchfaced's defaults: 14 bits, speed 5, edgebreaker. */
#define SF_DRACO_DEFAULTS ((sf_draco_opts){.position_bits = 14, .speed = 5})

typedef struct sf_draco_encoder sf_draco_encoder;

/* An encoder for meshes with c's topology (polygons are fanned into
 * triangles). NULL on failure, with err set. */
sf_draco_encoder *sf_draco_encoder_new(const sf_character *c, const sf_draco_opts *o,
                                       sf_error *err);

/* Another encoder like from (for another thread): the same connectivity
 * and options, and from's template (immutable, so shared) without learning
 * and verifying it again. NULL on failure. */
sf_draco_encoder *sf_draco_encoder_clone(const sf_draco_encoder *from, sf_error *err);

/* Encode one pose (n_vertices×3 positions). *data stays valid until the next
 * call or sf_draco_encoder_free. The bytes are Draco's encoder's: written
 * from a template learnt from it by sf_draco_encoder_new (for a clone, by
 * the encoder it was cloned from) and held to it byte for byte there
 * (draco_mesh_template.cpp), or, without one, by Draco's encoder itself. */
sf_code sf_draco_encode(sf_draco_encoder *e, const double *vertices,
                        const unsigned char **data, size_t *size, sf_error *err);

/* 1 if sf_draco_encode writes e's bitstreams from a template (learnt and
 * verified against Draco for e's connectivity and options), 0 if Draco's
 * encoder does (draco_writer, or options the template does not cover,
 * e.g. speeds 0-1's multi-parallelogram prediction). */
int sf_draco_templated(const sf_draco_encoder *e);

void sf_draco_encoder_free(sf_draco_encoder *e);

/* The Draco unique id of the position attribute in e's bitstreams (what a
 * glTF KHR_draco_mesh_compression primitive names as its POSITION). */
int sf_draco_position_id(const sf_draco_encoder *e);

/* Per-axis bounds of the positions a decoder gets from the last
 * sf_draco_encode's bitstream, bit for bit, without decoding: quantisation
 * snaps each coordinate to the grid min + k·range/(2^bits - 1), so a decoded
 * maximum can lie up to half a step beyond the input's (tests/test_gltf.c
 * holds this to the decoder's output). SF_ERR_INVALID before the first
 * encode. */
sf_code sf_draco_decoded_bounds(const sf_draco_encoder *e, float min[3], float max[3],
                                sf_error *err);

/* Decode a Draco mesh: positions (n×3 floats) and triangles (m×3 indices),
 * both malloc'd for the caller. */
sf_code sf_draco_decode(const unsigned char *data, size_t size, int *n_vertices,
                        float **positions, int *n_triangles, int **triangles,
                        sf_error *err);

/* Pose stream: the connectivity of a character never changes, so a client
 * decodes one full mesh (the "stream base": any bitstream of an encoder with
 * the same options, e.g. GET /v1/characters/{id}/mesh) and then, per pose,
 * only positions: a Draco point cloud (sequential, so the point order is
 * kept) whose point j is the base's decoded point j. Edgebreaker renumbers
 * points by its traversal, which depends on the connectivity and the speed
 * only, never on the positions; sf_draco_stream_new finds that numbering
 * once, by encoding the vertex indices as positions, and checks it on the
 * neutral. Positions are quantised on a fixed grid (the training poses'
 * bounding box, padded) so a vertex that does not move does not jitter
 * between poses; a pose outside it falls back to its own bounding box. */
typedef struct sf_draco_stream sf_draco_stream;

/* A stream encoder for c's topology, matching the mesh encoder of the same
 * options; neutral (n_vertices×3) checks the point order; [lo, hi] is the
 * box the grid covers (padded here), e.g. every training pose's, as
 * sf_draco_box_grow accumulates it. NULL on failure. */
sf_draco_stream *sf_draco_stream_new(const sf_character *c, const double *neutral,
                                     const double lo[3], const double hi[3],
                                     const sf_draco_opts *o, sf_error *err);

/* Another encoder like from (for another thread), without finding the
 * order or learning the raw frames' template again (it copies both). NULL
 * on failure. */
sf_draco_stream *sf_draco_stream_clone(const sf_draco_stream *from, sf_error *err);

/* Grow [lo, hi] (start at +inf/-inf) to hold n points (xyz). */
void sf_draco_box_grow(const double *points, size_t n, double lo[3], double hi[3]);

/* Encode one pose's positions (n_vertices×3, our vertex order) as a point
 * cloud in the base's decoded order, with Draco's delta prediction and
 * entropy coder: the compact frame (about 32 KB, 0.9 ms for 9409 points),
 * for a frame sent to many (a session's participants). *data stays valid
 * until the next call or sf_draco_stream_free. */
sf_code sf_draco_stream_encode(sf_draco_stream *s, const double *vertices,
                               const unsigned char **data, size_t *size, sf_error *err);

/* The same positions as a frame of quantised values stored as they are
 * (Draco's sequential encoding, prediction NONE, no entropy coder; about
 * 56 KB, 0.05 ms): for a frame sent to one client, where the encode costs
 * more than the bytes. Written from a template held to Draco byte for byte
 * at set-up; without one (stream_entropy, or another Draco layout) and for
 * a pose beyond the grid, the frame of sf_draco_stream_encode. Both decode
 * alike with any Draco decoder. */
sf_code sf_draco_stream_encode_raw(sf_draco_stream *s, const double *vertices,
                                   const unsigned char **data, size_t *size, sf_error *err);

/* Points per stream frame (= vertices of the decoded base mesh), and the
 * vertex of ours that decoded point j is (for tests and tools). */
int sf_draco_stream_points(const sf_draco_stream *s);
const int *sf_draco_stream_order(const sf_draco_stream *s);

/* 1 if sf_draco_stream_encode_raw writes its fixed-grid frames itself
 * (stream_entropy 0, and Draco's layout held byte for byte at set-up), 0 if
 * it gives sf_draco_stream_encode's frames. */
int sf_draco_stream_templated(const sf_draco_stream *s);

void sf_draco_stream_free(sf_draco_stream *s);

/* Decode a Draco point cloud (or a mesh's points): n×3 floats malloc'd for
 * the caller. */
sf_code sf_draco_decode_points(const unsigned char *data, size_t size, int *n_points,
                               float **positions, sf_error *err);

#ifdef __cplusplus
}
#endif

#endif
