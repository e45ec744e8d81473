/* A character's basis.glb (basis_glb.h), built once, on the first request
 * that wants it, on a compute thread (about 0.2 s and 25 MB for the bundled
 * face), and kept for the server's life: the model never changes while it
 * runs. */
#ifndef SF_BASIS_CACHE_H
#define SF_BASIS_CACHE_H

#include "gltf_export.h"
#include "model.h"
#include "sf_error.h"

typedef struct sf_basis_cache sf_basis_cache;

sf_basis_cache *sf_basis_cache_new(void);
void sf_basis_cache_free(sf_basis_cache *b);

/* Its variants: plain float32, or meshopt-compressed (basis_glb.h). */
enum { SF_BASIS_PLAIN, SF_BASIS_MESHOPT, SF_BASIS_VARIANTS };

/* The GLB variant if built, else NULL: never waits (the loop thread asks). */
const sf_gltf_buf *sf_basis_cache_peek(sf_basis_cache *b, int variant);

/* The GLB variant of m, building it now if no one has (a compute thread: it
 * can take a fraction of a second, and a concurrent caller waits for the
 * same build); NULL with err set when the build failed. */
const sf_gltf_buf *sf_basis_cache_get(sf_basis_cache *b, int variant, const sf_model *m,
                                      sf_error *err);

#endif
