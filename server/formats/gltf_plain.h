/* A plain glTF 2.0 binary of one pose, for pipelines: float32 positions and
 * normals, uint32 indices (each polygon fanned from its first vertex, OBJ
 * vertex order), one default material, the node scaled by 0.01 (the
 * accessors in cm, readers in metres: life size). No extension is needed,
 * so tools without Draco (Debian's assimp 5.2, gltfpack) read it. */
#ifndef SF_GLTF_PLAIN_H
#define SF_GLTF_PLAIN_H

#include "character.h"
#include "gltf_export.h"
#include "sf_error.h"

/* vertices: n_vertices×3 of c's topology, finite. out as in gltf_export.h. */
sf_code sf_gltf_write_plain(const sf_character *c, const double *vertices, sf_gltf_buf *out,
                            sf_error *err);

#endif
