#include "character_upload.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "character.h"
#include "file_io.h"
#include "gltf_import.h"
#include "model.h"
#include "model_file.h"

int sf_upload_id_valid(const char *id)
{
    size_t n = strlen(id);
    return n >= 1 && n < SF_NAME_LEN && id[0] != '.' &&
           strspn(id, "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789._-") == n;
}

static void path_of(char *out, size_t cap, const char *dir, const char *id, const char *ext)
{
    snprintf(out, cap, "%s/%s%s", dir, id, ext);
}

void sf_upload_remove_files(const char *dir, const char *id)
{
    static const char *const exts[] = {".skfm", ".glb", ".features.tsv"};
    char path[4096];
    for (size_t i = 0; i < sizeof exts / sizeof *exts; i++) {
        path_of(path, sizeof path, dir, id, exts[i]);
        unlink(path);
    }
}

static double now_seconds(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* c's FPs: the given features.tsv, else a served character's of c's
 * topology. 0: none known (needs features). */
static int find_features(sf_upload *u, sf_character *c, sf_code *rc)
{
    char path[4096];
    *rc = SF_OK;
    if (u->has_features) {
        path_of(path, sizeof path, u->dir, u->id, ".features.tsv");
        *rc = sf_character_add_features(c, path, NULL, &u->err);
        return 1;
    }
    for (int i = 0; i < u->n_known; i++) {
        const sf_character *k = &u->known[i]->model.character;
        if (!sf_character_same_topology(k, c))
            continue;
        snprintf(u->fps_from, sizeof u->fps_from, "%s", k->name);
        *rc = sf_character_copy_features(k, c, &u->err);
        return 1;
    }
    return 0;
}

static sf_character_state run(sf_upload *u)
{
    char path[4096];
    if (!u->glb) { /* features given later: the file kept when it came */
        path_of(path, sizeof path, u->dir, u->id, ".glb");
        if (!(u->glb = sf_file_read_all(path, &u->glb_len, &u->err)))
            return SF_CHARACTER_FAILED;
    }
    sf_character c;
    if (sf_glb_read_character(u->glb, u->glb_len, u->id, SF_MIN_POSES, &c, &u->err) != SF_OK)
        return SF_CHARACTER_FAILED;
    sf_code rc;
    if (!find_features(u, &c, &rc)) {
        sf_fail(&u->err, SF_ERR_INVALID,
                "no served character has this mesh's topology (%d vertices, %d faces): PUT its "
                "feature points to /v1/characters/%s/features.tsv", c.n_vertices, c.n_faces,
                u->id);
        sf_character_free(&c);
        /* Kept to be trained once its features come (also after a restart). */
        path_of(path, sizeof path, u->dir, u->id, ".glb");
        sf_error werr = {0};
        if (sf_file_write_atomic(path, u->glb, u->glb_len, &werr) != SF_OK) {
            u->err = werr;
            return SF_CHARACTER_FAILED;
        }
        return SF_CHARACTER_NEEDS_FEATURES;
    }
    if (rc != SF_OK) {
        sf_character_free(&c);
        return SF_CHARACTER_FAILED;
    }
    atomic_store(&u->status->state, SF_CHARACTER_TRAINING);
    sf_train_opts o;
    sf_train_opts_default(&o);
    sf_model m;
    rc = sf_model_train(&c, &o, &m, &u->err);
    sf_character_free(&c);
    if (rc != SF_OK)
        return SF_CHARACTER_FAILED;
    path_of(path, sizeof path, u->dir, u->id, ".skfm");
    if (sf_model_save(&m, path, NULL, &u->err) != SF_OK) {
        sf_model_free(&m);
        return SF_CHARACTER_FAILED;
    }
    if (!(u->entry = sf_entry_new(u->registry, &m, 1, &u->err))) {
        unlink(path);
        return SF_CHARACTER_FAILED;
    }
    /* The model holds everything now: the glTF and features are not needed again. */
    path_of(path, sizeof path, u->dir, u->id, ".glb");
    unlink(path);
    path_of(path, sizeof path, u->dir, u->id, ".features.tsv");
    unlink(path);
    return SF_CHARACTER_READY;
}

void sf_upload_run(sf_upload *u)
{
    double t0 = now_seconds();
    u->outcome = run(u);
    u->seconds = now_seconds() - t0;
}

void sf_upload_clear(sf_upload *u)
{
    free(u->glb);
    u->glb = NULL;
    for (int i = 0; i < u->n_known; i++)
        sf_entry_release(u->known[i]);
    free(u->known);
    u->known = NULL;
    u->n_known = 0;
    sf_entry_release(u->entry);
    u->entry = NULL;
}
