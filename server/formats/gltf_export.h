/* glTF 2.0 binary (.glb) replies, HTTP type model/gltf-binary: one mesh whose
 * only primitive is Draco-compressed (KHR_draco_mesh_compression, required),
 * the BIN chunk holding nothing but the Draco bitstream.
 *
 * glTF accessors must describe the DECODED mesh, and Draco's edgebreaker may
 * reorder and split points, so the counts come from a decoder. Connectivity
 * is the same for every pose of a character: sf_gltf_draco_layout_init
 * decodes one pose once per encoder, and each pose is then wrapped without
 * decoding (sf_gltf_encode_glb, or sf_gltf_write_glb for a bitstream at
 * hand). The accessors stay in the character's units (cm) and the node is
 * scaled by 0.01, so a glTF reader (metres) shows the face life size, as the
 * animation export does. */
#ifndef SF_GLTF_EXPORT_H
#define SF_GLTF_EXPORT_H

#include <stddef.h>

#include "draco_codec.h"
#include "sf_error.h"

/* What the accessors say of every decoded pose of one encoder. */
typedef struct sf_gltf_draco_layout {
    int n_points;    /* decoded point count: the POSITION accessor's count */
    int n_triangles; /* decoded triangles: the indices accessor counts 3 × this */
    int position_id; /* Draco unique id of the positions (sf_draco_position_id) */
} sf_gltf_draco_layout;

/* Where a GLB goes. The caller owns the struct and data: zero it before first
 * use, reuse it pose after pose (data grows with realloc, never shrinks), and
 * free(data) when done, after a failure too. On success data[0..len) is the
 * whole GLB; on failure len is 0. */
typedef struct sf_gltf_buf {
    unsigned char *data;
    size_t len, cap;
} sf_gltf_buf;

/* Fill l for e's bitstreams by encoding one pose (n_vertices×3, e.g. the
 * neutral) with e and decoding it. This replaces e's last bitstream. */
sf_code sf_gltf_draco_layout_init(sf_gltf_draco_layout *l, sf_draco_encoder *e,
                                  const double *vertices, sf_error *err);

/* Wrap a Draco bitstream (size bytes) described by l into out. min/max are
 * the POSITION accessor's bounds, which glTF wants equal to the decoded
 * values' (sf_draco_decoded_bounds gives them); they must be finite. */
sf_code sf_gltf_write_glb(const sf_gltf_draco_layout *l, const unsigned char *draco,
                          size_t size, const float min[3], const float max[3],
                          sf_gltf_buf *out, sf_error *err);

/* Encode one pose with e (whose layout is l) and wrap it into out, the
 * bounds exact via sf_draco_decoded_bounds: no decoding. Replaces e's last
 * bitstream. */
sf_code sf_gltf_encode_glb(sf_draco_encoder *e, const sf_gltf_draco_layout *l,
                           const double *vertices, sf_gltf_buf *out, sf_error *err);

#endif
