/* The model file decoder (server/model/model_file.c) on the input as is,
 * and again with its length field and CRC-32 rewritten to match, so the
 * fuzzer gets past the checksum into the payload's counts and indices. A
 * model that decodes must round-trip (encode, decode, encode to the same
 * bytes) and must be usable: a poser is built and its neutral FPs are mapped to a mesh. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <zlib.h>

#include "fuzz_common.h"
#include "model_file.h"
#include "posing.h"

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    (void)argc;
    (void)argv;
    fuzz_init();
    return 0;
}

static void put_le(unsigned char *p, uint64_t v, int n)
{
    for (int i = 0; i < n; i++)
        p[i] = (unsigned char)(v >> (8 * i));
}

static void decode(const unsigned char *data, size_t size)
{
    sf_model m;
    sf_error err = {0};
    if (sf_model_decode(data, size, &m, &err) != SF_OK) {
        if (!err.message[0]) {
            fprintf(stderr, "fuzz_model_file: a refusal without a message\n");
            abort();
        }
        return;
    }
    /* Encoding is canonical after one round (a file may spell a flag as 2
     * where the encoder writes 1): encode ∘ decode is idempotent. */
    unsigned char *once = NULL, *twice = NULL;
    size_t once_size = 0, twice_size = 0;
    sf_model m2;
    int ok = sf_model_encode(&m, &once, &once_size, &err) == SF_OK &&
             sf_model_decode(once, once_size, &m2, &err) == SF_OK;
    if (ok) {
        ok = sf_model_encode(&m2, &twice, &twice_size, &err) == SF_OK &&
             twice_size == once_size && memcmp(once, twice, once_size) == 0;
        sf_model_free(&m2);
    }
    if (!ok) {
        fprintf(stderr, "fuzz_model_file: a decoded model does not round-trip: %s\n",
                err.message);
        abort();
    }
    free(once);
    free(twice);
    sf_poser poser;
    if (sf_poser_init(&poser, &m, &err) == SF_OK) {
        const sf_character *c = &m.character;
        double *fps = calloc((size_t)c->n_features * 3, sizeof *fps);
        double *mesh = calloc((size_t)c->n_vertices * 3, sizeof *mesh);
        if (fps && mesh)
            sf_model_fps_to_mesh(&m, fps, mesh, &err);
        free(fps);
        free(mesh);
        sf_poser_free(&poser);
    }
    sf_model_free(&m);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    decode(data, size);
    if (size < 28)
        return 0;
    unsigned char *fixed = malloc(size);
    if (!fixed)
        return 0;
    memcpy(fixed, data, size);
    put_le(fixed + 16, size - 28, 8);
    put_le(fixed + size - 4, crc32(0L, fixed, (uInt)(size - 4)), 4);
    if (memcmp(fixed, data, size) != 0)
        decode(fixed, size);
    free(fixed);
    return 0;
}
