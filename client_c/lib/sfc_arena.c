/* A bump allocator: the character table is many small strings and arrays
 * that live and die together. */
#include <stdalign.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include "sfc_internal.h"

struct sfc_arena {
    struct sfc_arena *next;
    size_t used, cap;
    alignas(max_align_t) unsigned char data[];
};

void *sfc_arena_alloc(sfc_arena **a, size_t size)
{
    const size_t align = alignof(max_align_t);
    if (size > SIZE_MAX / 2)
        return NULL;
    size = (size + align - 1) / align * align;
    if (!*a || (*a)->cap - (*a)->used < size) {
        size_t cap = size > 16384 ? size : 16384;
        sfc_arena *b = malloc(sizeof *b + cap);
        if (!b)
            return NULL;
        b->next = *a;
        b->used = 0;
        b->cap = cap;
        *a = b;
    }
    void *p = (*a)->data + (*a)->used;
    (*a)->used += size;
    memset(p, 0, size);
    return p;
}

char *sfc_arena_strndup(sfc_arena **a, const char *s, size_t n)
{
    char *p = sfc_arena_alloc(a, n + 1);
    if (p) {
        if (n)
            memcpy(p, s, n);
        p[n] = '\0';
    }
    return p;
}

void sfc_arena_free(sfc_arena *a)
{
    while (a) {
        sfc_arena *next = a->next;
        free(a);
        a = next;
    }
}
