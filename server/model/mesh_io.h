/* Polygon mesh I/O behind a C interface; the implementation is a thin C++
 * shim over OpenMesh (mesh_io_openmesh.cpp). */
#ifndef SF_MESH_IO_H
#define SF_MESH_IO_H

#include "sf_error.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct sf_mesh {
    int n_vertices, n_faces;
    double *positions;  /* n_vertices×3, in file order */
    int *face_start;    /* n_faces+1 offsets into face_vertices */
    int *face_vertices; /* vertex indices of each face, in file order */
} sf_mesh;

/* Read a mesh file (OBJ, or any format OpenMesh knows by its extension).
 * An OBJ's lines must have been checked first (character.c does): OpenMesh's
 * reader aborts on some bad face lines, e.g. "f /1 /2 /3". */
sf_code sf_mesh_read(const char *path, sf_mesh *mesh, sf_error *err);

void sf_mesh_free(sf_mesh *mesh);

#ifdef __cplusplus
}
#endif

#endif
