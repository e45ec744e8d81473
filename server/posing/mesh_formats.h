/* The mesh encodings a reply can carry, chosen by the client (HTTP Accept
 * or the binary protocol's mesh format). */
#ifndef SF_MESH_FORMATS_H
#define SF_MESH_FORMATS_H

#include "registry.h"
#include "sketchface_proto.h"

typedef enum sf_mesh_format {
    SF_MESH_FORMAT_DRACO,  /* application/x-draco: Draco bitstream */
    SF_MESH_FORMAT_RAW,    /* application/octet-stream: float32 LE xyz, OBJ order */
    SF_MESH_FORMAT_OBJ,    /* model/obj */
    SF_MESH_FORMAT_GLB,    /* model/gltf-binary with KHR_draco_mesh_compression */
    SF_MESH_FORMAT_DRACO_STREAM, /* application/x-draco: a pose stream frame (positions
                                  * only, a point cloud in the Draco mesh's decoded order) */
    SF_MESH_FORMAT_DRACO_STREAM_RAW, /* the same positions, values stored as they are: for
                                      * one recipient (a stateless pose or mesh request),
                                      * where the encode costs more than the bytes */
    SF_MESH_FORMAT_GLB_PLAIN, /* model/gltf-binary without extensions (gltf_plain.h) */
    /* The mesh as weights of the character's morph basis (morph_basis.h),
     * no vertices computed: */
    SF_MESH_FORMAT_WEIGHTS,      /* application/octet-stream: float32 LE, one per target */
    SF_MESH_FORMAT_WEIGHTS_RUNS, /* the binary protocol's SFP_MESH_WEIGHTS (per block) */
    SF_MESH_FORMAT_COUNT
} sf_mesh_format;

/* Append the mesh (n_vertices×3 positions of e's topology) to out, with
 * this thread's encoders (sf_codec_slot). */
sf_code sf_mesh_encode(const sf_entry *e, const double *vertices, sf_mesh_format f,
                       sfp_buf *out, sf_error *err);

static inline int sf_mesh_format_is_weights(sf_mesh_format f)
{
    return f == SF_MESH_FORMAT_WEIGHTS || f == SF_MESH_FORMAT_WEIGHTS_RUNS;
}

/* Append weights w (e's morph.n_targets) in a weights format f. */
sf_code sf_weights_encode(const sf_entry *e, const float *w, sf_mesh_format f, sfp_buf *out,
                          sf_error *err);

#endif
