/* Mesh output formats that need no library: OBJ text and raw float32. */
#ifndef SF_MESH_EXPORT_H
#define SF_MESH_EXPORT_H

#include <stdio.h>

#include "character.h"

/* OBJ: "v x y z" per vertex, "vt u v" per vertex where the character has
 * texture coordinates, then its faces (1-based, "v/vt" with them). */
int sf_write_obj(FILE *f, const sf_character *c, const double *vertices);

/* Little-endian float32 x, y, z per vertex, in OBJ vertex order. */
int sf_write_raw(FILE *f, int n_vertices, const double *vertices);

#endif
