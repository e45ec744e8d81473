/* The character's morph basis (morph_basis.h) as a glTF 2.0 binary, so a
 * client loads it once and rebuilds every pose from a weights reply on the
 * GPU (GET /v1/characters/{id}/basis.glb).
 *
 *   mesh 0, one primitive: POSITION = the neutral (float32 VEC3, min/max),
 *     NORMAL = its vertex normals, indices UNSIGNED_INT (each polygon fanned
 *     from its first vertex, OBJ vertex order), one default material;
 *     targets[t] = { POSITION: target t (float32 displacements, min/max),
 *     NORMAL: the unit normals of neutral + target t minus the neutral's }:
 *     dense for the global block, sparse accessors over the vertices a
 *     region's polygons touch for a region's targets;
 *     mesh.extras.targetNames = "global.mean", "global.1", …, "<region>.<k>";
 *     mesh.extras.sketchface = { "basis": tag (8 hex digits), "blocks":
 *     [{ "name", "first", "count" }] }.
 *   node 0 (mesh 0, "scale": [0.01, 0.01, 0.01]): accessors in cm, readers
 *     in metres, as the other exports.
 * A viewer showing neutral + Σ w_t target_t for a reply's weights w shows the
 * reply's mesh (within 1e-5 cm); the normal targets blend linearly, the
 * usual approximation of morph-target rigs. */
#ifndef SF_BASIS_GLB_H
#define SF_BASIS_GLB_H

#include "gltf_export.h"
#include "model.h"
#include "sf_error.h"

/* out as in gltf_export.h (zero it first; free(out->data) when done).
 * compress: every buffer view through meshoptimizer's vertex codec
 * (EXT_meshopt_compression, required), float views first through its
 * exponential filter: 18 bits of mantissa per target position vector
 * (within 4e-6 of its largest component), 12 per normal; about a tenth of
 * the plain file. */
sf_code sf_basis_glb_write(const sf_model *m, int compress, sf_gltf_buf *out, sf_error *err);

#endif
