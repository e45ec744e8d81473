/* The GLB container (glTF 2.0 binary, §5 of the spec) shared by the Draco
 * mesh replies (gltf_export.c) and the morph-target animations
 * (gltf_animation.c): a 12-byte header, a JSON chunk padded with spaces and
 * a BIN chunk padded with zeros, all lengths little-endian u32. */
#ifndef SF_GLB_CONTAINER_H
#define SF_GLB_CONTAINER_H

#include <jansson.h>
#include <stddef.h>
#include <stdint.h>

#include "character.h"
#include "gltf_export.h"

/* glTF enums the JSON of both writers uses. */
enum {
    SF_GL_ARRAY_BUFFER = 34962,
    SF_GL_ELEMENT_ARRAY_BUFFER = 34963,
    SF_GL_UNSIGNED_INT = 5125,
    SF_GL_FLOAT = 5126,
    SF_GL_TRIANGLES = 4
};

/* Write the header and the JSON chunk (json_len bytes) into out and make
 * room for a BIN chunk of bin_len bytes, zero-padded. Returns where the BIN
 * data goes (the caller fills bin_len bytes), or NULL with err set
 * (what names the writer in the message) and out->len 0. */
unsigned char *sf_glb_layout(sf_gltf_buf *out, const char *json, size_t json_len, size_t bin_len,
                             const char *what, sf_error *err);

/* Little-endian u32 / float32 at p; returns p + 4. */
unsigned char *sf_glb_put32(unsigned char *p, uint32_t v);
unsigned char *sf_glb_put_float(unsigned char *p, float x);

/* c's polygons as triangles, each fanned from its first vertex (OBJ vertex
 * order): their count, and their u32 indices written at p (3 per
 * triangle; returns the end). */
long long sf_glb_fan_triangles(const sf_character *c);
unsigned char *sf_glb_put_fan_indices(unsigned char *p, const sf_character *c);

/* The one material every writer gives its mesh (a matte skin tone: a
 * viewer shows the face lit, not in its default grey), as a new reference
 * for the "materials" array; NULL out of memory. */
json_t *sf_glb_material(void);

/* Area-weighted vertex normals of c's polygon fans at positions v
 * (n_vertices×3), unit length; a vertex of no polygon gets +z. */
void sf_glb_vertex_normals(const sf_character *c, const double *v, float *n);

#endif
