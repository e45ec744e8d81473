/* A character's example poses from a glTF 2.0 binary with morph targets —
 * what Blender writes for shape keys, and Maya, Houdini and three.js
 * exchange: the mesh is the neutral, each morph target one example pose.
 * Read with tinygltf behind this C header (gltf_import.cpp).
 *
 *  - The first mesh of the scene (in node order) with morph targets; all its
 *    triangle primitives, one after the other. Positions through the node's
 *    world transform, in metres (glTF's unit, Y up), converted to the
 *    project's centimetres; a target's displacements through its linear part.
 *  - Triangles, with consecutive pairs (a, b, c) (a, c, d) merged back into
 *    the quad (a, b, c, d) they were fanned from (as every exporter fans a
 *    quad, this one's own exports included), so a quad mesh keeps its faces.
 *  - Pose names from mesh.extras.targetNames (Blender's shape key names),
 *    else "pose_1", "pose_2", ...
 *  - Accessors: float, or integers (KHR_mesh_quantization, normalized or
 *    not), dense or sparse; buffer views compressed by EXT_meshopt_compression
 *    (meshoptimizer's decoders, its filters included); Draco-compressed
 *    primitives (KHR_draco_mesh_compression: Blender's Compression option)
 *    through Draco's decoder, their morph targets plain accessors in the
 *    decoded point order.
 *
 * Everything is checked as the folder loader checks it: counts, indices,
 * finite coordinates within SF_MAX_COORD_CM, unique names; a hostile file
 * gets a message (SF_ERR_FORMAT), never a crash (tests/fuzz/fuzz_glb.c). */
#ifndef SF_GLTF_IMPORT_H
#define SF_GLTF_IMPORT_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" { /* character.h is plain C, without guards of its own */
#endif

#include "character.h"
#include "sf_error.h"

/* c gets name, the poses (the neutral first), their names and the faces;
 * no FPs yet (sf_character_add_features). At least min_poses poses in all.
 * On failure c is left empty. */
sf_code sf_glb_read_character(const unsigned char *data, size_t size, const char *name,
                              int min_poses, sf_character *c, sf_error *err);

#ifdef __cplusplus
}
#endif

#endif
