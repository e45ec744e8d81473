/* A glTF binary with morph targets rewritten as Blender writes it with
 * Draco compression on: the base mesh's positions, indices and texture
 * coordinates (TEXCOORD_0, where it has them) in one
 * KHR_draco_mesh_compression buffer (Draco's own encoder, sequential, so
 * the points keep their order), the morph targets left as plain accessors.
 * For the importer's tests (tests/support/draco_glb.cpp). */
#ifndef TU_DRACO_GLB_H
#define TU_DRACO_GLB_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

/* The new file (malloc'd, *out_n bytes), positions quantised to bits (0:
 * stored as float), or NULL if glb is not one this can rewrite. */
unsigned char *tu_draco_glb(const unsigned char *glb, size_t n, int bits, size_t *out_n);

#ifdef __cplusplus
}
#endif

#endif
