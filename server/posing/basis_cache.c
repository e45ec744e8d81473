#include "basis_cache.h"

#include <pthread.h>
#include <stdatomic.h>
#include <stdlib.h>

#include "basis_glb.h"

struct sf_basis_cache {
    pthread_mutex_t lock;                 /* held by the one thread building */
    atomic_int built[SF_BASIS_VARIANTS];  /* set, with release, once glb[i] is complete */
    sf_gltf_buf glb[SF_BASIS_VARIANTS];
};

sf_basis_cache *sf_basis_cache_new(void)
{
    sf_basis_cache *b = calloc(1, sizeof *b);
    if (b && pthread_mutex_init(&b->lock, NULL) != 0) {
        free(b);
        return NULL;
    }
    return b;
}

void sf_basis_cache_free(sf_basis_cache *b)
{
    if (!b)
        return;
    pthread_mutex_destroy(&b->lock);
    for (int i = 0; i < SF_BASIS_VARIANTS; i++)
        free(b->glb[i].data);
    free(b);
}

const sf_gltf_buf *sf_basis_cache_peek(sf_basis_cache *b, int variant)
{
    return atomic_load_explicit(&b->built[variant], memory_order_acquire) ? &b->glb[variant]
                                                                          : NULL;
}

const sf_gltf_buf *sf_basis_cache_get(sf_basis_cache *b, int variant, const sf_model *m,
                                      sf_error *err)
{
    const sf_gltf_buf *ready = sf_basis_cache_peek(b, variant);
    if (ready)
        return ready;
    pthread_mutex_lock(&b->lock);
    sf_code rc = SF_OK;
    if (!atomic_load_explicit(&b->built[variant], memory_order_relaxed)) {
        sf_gltf_buf glb = {0};
        if ((rc = sf_basis_glb_write(m, variant == SF_BASIS_MESHOPT, &glb, err)) == SF_OK) {
            b->glb[variant] = glb;
            atomic_store_explicit(&b->built[variant], 1, memory_order_release);
        } else {
            free(glb.data);
        }
    }
    pthread_mutex_unlock(&b->lock);
    return rc == SF_OK ? &b->glb[variant] : NULL;
}
