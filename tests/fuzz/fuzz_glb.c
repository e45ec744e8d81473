/* The glTF importer (server/model/gltf_import.cpp) on hostile files: a
 * file it takes gives a character whose faces index its vertices and whose
 * coordinates are finite; one it refuses says why. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "fuzz_common.h"
#include "gltf_import.h"

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    (void)argc;
    (void)argv;
    fuzz_init();
    return 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    sf_character c;
    sf_error err = {0};
    if (sf_glb_read_character(data, size, "fuzz", 2, &c, &err) != SF_OK) {
        if (!err.message[0]) {
            fprintf(stderr, "fuzz_glb: a refusal without a message\n");
            abort();
        }
        return 0;
    }
    for (int i = 0; i < c.face_start[c.n_faces]; i++)
        if (c.face_vertices[i] < 0 || c.face_vertices[i] >= c.n_vertices)
            abort();
    for (size_t i = 0; i < 3 * (size_t)c.n_vertices * c.n_poses; i++)
        if (!isfinite(c.poses[i]))
            abort();
    sf_character_free(&c);
    return 0;
}
