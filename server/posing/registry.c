#include "registry.h"

#include <dirent.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "character.h"
#include "model_file.h"

static int by_name(const void *a, const void *b)
{
    return strcmp(*(char *const *)a, *(char *const *)b);
}

/* Names of the sub-folders of dir holding a features.tsv, sorted. */
static char **character_folders(const char *dir, int *n, sf_error *err)
{
    DIR *d = opendir(dir);
    if (!d) {
        sf_fail(err, SF_ERR_IO, "%s: cannot open the characters folder", dir);
        return NULL;
    }
    char **names = NULL;
    int cap = 0;
    *n = 0;
    for (struct dirent *de; (de = readdir(d));) {
        if (de->d_name[0] == '.')
            continue;
        char path[4096];
        struct stat st;
        snprintf(path, sizeof path, "%s/%s/features.tsv", dir, de->d_name);
        if (stat(path, &st) != 0 || !S_ISREG(st.st_mode))
            continue;
        if (*n == cap) {
            char **nn = realloc(names, sizeof *names * (size_t)(cap = cap ? 2 * cap : 8));
            if (!nn)
                break;
            names = nn;
        }
        if (!(names[*n] = strdup(de->d_name)))
            break;
        ++*n;
    }
    closedir(d);
    if (names)
        qsort(names, (size_t)*n, sizeof *names, by_name);
    return names;
}

/* Add to names (n of them; the first `folders` the character folders) the
 * <id>.skfm files of models_dir whose id is no folder's: characters known
 * only by their model file (an imported glTF: sketchface-train --from-glb). */
static char **model_only_names(const char *models_dir, char **names, int *n, int folders)
{
    DIR *d = models_dir ? opendir(models_dir) : NULL;
    for (struct dirent *de; d && (de = readdir(d));) {
        size_t len = strlen(de->d_name);
        if (de->d_name[0] == '.' || len < 6 || strcmp(de->d_name + len - 5, ".skfm") != 0 ||
            len - 5 >= SF_NAME_LEN)
            continue;
        int known = 0;
        for (int i = 0; i < folders && !known; i++)
            known = strlen(names[i]) == len - 5 && !memcmp(names[i], de->d_name, len - 5);
        char **nn = known ? names : realloc(names, sizeof *names * (size_t)(*n + 1));
        if (!nn)
            break;
        names = nn;
        if (!known && (names[*n] = strndup(de->d_name, len - 5)))
            ++*n;
    }
    if (d)
        closedir(d);
    return names;
}

/* A cached model that matches the character folder's name, else NULL. */
static int load_cached(const char *path, const char *name, sf_model *m, FILE *log)
{
    if (access(path, R_OK) != 0)
        return 0;
    sf_error err = {0};
    if (sf_model_load(path, m, &err) != SF_OK) {
        if (log)
            fprintf(log, "sketchfaced: %s: %s; retraining\n", path, err.message);
        return 0;
    }
    if (strcmp(m->character.name, name) != 0) {
        if (log)
            fprintf(log, "sketchfaced: %s holds character %s, not %s; retraining\n", path,
                    m->character.name, name);
        sf_model_free(m);
        return 0;
    }
    return 1;
}

static sf_code train(const char *dir, sf_model *m, sf_error *err)
{
    sf_character c;
    sf_code rc = sf_character_load(dir, &c, err);
    if (rc != SF_OK)
        return rc;
    sf_train_opts o;
    sf_train_opts_default(&o);
    rc = sf_model_train(&c, &o, m, err);
    sf_character_free(&c);
    return rc;
}

_Thread_local int sf_codec_slot;

void sf_codec_slot_set(int slot) { sf_codec_slot = slot; }

static void codecs_free(sf_entry_codecs *k)
{
    sf_draco_encoder_free(k->draco);
    sf_draco_stream_free(k->stream);
    memset(k, 0, sizeof *k);
}

/* The box of every training pose (as the model reconstructs them): the
 * stream's quantisation grid. */
static sf_code training_box(const sf_entry *e, double lo[3], double hi[3], sf_error *err)
{
    for (int k = 0; k < 3; k++)
        lo[k] = HUGE_VAL, hi[k] = -HUGE_VAL;
    for (int p = 0; p < e->model.character.n_poses; p++) {
        double *v = sf_model_training_mesh(&e->model, p, err);
        if (!v)
            return err && err->code ? err->code : SF_ERR_NOMEM;
        sf_draco_box_grow(v, (size_t)e->model.character.n_vertices, lo, hi);
        free(v);
    }
    return SF_OK;
}

/* A slot's encoders: the first learns the mesh template and finds the
 * stream's point order, the others copy both from like (slot 0). */
static sf_code codecs_init(sf_entry_codecs *k, const sf_entry *e, const sf_entry_codecs *like,
                           const sf_draco_opts *o, sf_error *err)
{
    memset(k, 0, sizeof *k);
    const sf_character *c = &e->model.character;
    double lo[3], hi[3];
    sf_code rc = like ? SF_OK : training_box(e, lo, hi, err);
    if (rc != SF_OK)
        return rc;
    if (!(k->draco = like ? sf_draco_encoder_clone(like->draco, err)
                          : sf_draco_encoder_new(c, o, err)) ||
        !(k->stream = like ? sf_draco_stream_clone(like->stream, err)
                           : sf_draco_stream_new(c, e->model.neutral, lo, hi, o, err))) {
        codecs_free(k);
        return err && err->code ? err->code : SF_ERR_INVALID;
    }
    return SF_OK;
}

static sf_code load_entry(sf_entry *e, const char *characters_dir, const char *name,
                          const char *models_dir, const sf_draco_opts *draco, FILE *log,
                          sf_error *err)
{
    char dir[4096], cache[4096];
    snprintf(dir, sizeof dir, "%s/%s/features.tsv", characters_dir, name);
    struct stat st;
    int model_only = stat(dir, &st) != 0; /* no folder: the model file is all there is */
    snprintf(dir, sizeof dir, "%s/%s", characters_dir, name);
    snprintf(cache, sizeof cache, "%s/%s.skfm", models_dir ? models_dir : "", name);
    sf_code rc = SF_OK;
    if (model_only) {
        if ((rc = sf_model_load(cache, &e->model, err)) != SF_OK)
            return rc == SF_ERR_NOMEM ? rc : SF_ERR_INVALID;
        if (strcmp(e->model.character.name, name) != 0) {
            sf_model_free(&e->model);
            return sf_fail(err, SF_ERR_INVALID, "%s holds character %s: name it %s.skfm", cache,
                           e->model.character.name, e->model.character.name);
        }
        if (log)
            fprintf(log, "sketchfaced: %s: loaded %s (no character folder)\n", name, cache);
    } else if (models_dir && load_cached(cache, name, &e->model, log)) {
        if (log)
            fprintf(log, "sketchfaced: %s: loaded %s\n", name, cache);
    } else {
        if ((rc = train(dir, &e->model, err)) != SF_OK)
            return rc;
        if (log)
            fprintf(log, "sketchfaced: %s: trained in %.2f s\n", name, e->model.train_seconds);
        if (models_dir) {
            sf_error werr = {0};
            if (sf_model_save(&e->model, cache, NULL, &werr) != SF_OK && log)
                fprintf(log, "sketchfaced: cannot cache the model: %s\n", werr.message);
        }
    }
    e->id = e->model.character.name;
    if ((rc = sf_poser_init(&e->poser, &e->model, err)) != SF_OK)
        goto no_poser;
    if (!(e->codecs = calloc(1, sizeof *e->codecs))) {
        rc = sf_fail(err, SF_ERR_NOMEM, "out of memory");
        goto no_encoder;
    }
    if ((rc = codecs_init(e->codecs, e, NULL, draco, err)) != SF_OK)
        goto no_codecs;
    e->draco = e->codecs[0].draco;
    if ((rc = sf_gltf_draco_layout_init(&e->gltf, e->draco, e->model.neutral, err)) != SF_OK)
        goto no_layout;
    if (!(e->basis = sf_basis_cache_new())) {
        rc = sf_fail(err, SF_ERR_NOMEM, "out of memory");
        goto no_layout;
    }
    return SF_OK;
no_layout:
    codecs_free(e->codecs);
no_codecs:
    free(e->codecs);
no_encoder:
    sf_poser_free(&e->poser);
no_poser:
    sf_model_free(&e->model);
    return rc;
}

sf_code sf_registry_load(sf_registry *r, const char *characters_dir, const char *models_dir,
                         const sf_draco_opts *draco, FILE *log, sf_error *err)
{
    memset(r, 0, sizeof *r);
    r->draco = *draco;
    int n = 0;
    char **names = character_folders(characters_dir, &n, err);
    if (!names && n == 0 && err && err->code)
        return err->code;
    names = model_only_names(models_dir, names, &n, n);
    if (names)
        qsort(names, (size_t)n, sizeof *names, by_name);
    sf_code rc = SF_OK;
    if (n == 0)
        rc = sf_fail(err, SF_ERR_INVALID, "%s: no character folders (with features.tsv)",
                     characters_dir);
    else if (!(r->entries = calloc((size_t)n, sizeof *r->entries)))
        rc = sf_fail(err, SF_ERR_NOMEM, "out of memory");
    /* One bad folder does not stop the others: it is logged, listed as
     * failed with its message, and skipped; only running out of memory, or
     * no character at all, stops the load. */
    if (rc == SF_OK && !(r->failed = calloc((size_t)n, sizeof *r->failed)))
        rc = sf_fail(err, SF_ERR_NOMEM, "out of memory");
    for (int i = 0; rc == SF_OK && i < n; i++) {
        sf_error one = {0};
        sf_code c = load_entry(&r->entries[r->n], characters_dir, names[i], models_dir, draco,
                               log, &one);
        if (c == SF_OK) {
            r->n++;
        } else if (c == SF_ERR_NOMEM) {
            rc = sf_fail(err, c, "%s: %s", names[i], one.message);
        } else {
            if (log)
                fprintf(log, "sketchfaced: %s: not served: %s\n", names[i], one.message);
            sf_failed_character *f = &r->failed[r->n_failed++];
            snprintf(f->id, sizeof f->id, "%.*s", (int)sizeof f->id - 1, names[i]);
            snprintf(f->message, sizeof f->message, "%.*s", (int)sizeof f->message - 1, one.message);
            memset(&r->entries[r->n], 0, sizeof r->entries[r->n]);
        }
    }
    if (rc == SF_OK && r->n == 0)
        rc = sf_fail(err, SF_ERR_INVALID, "%s: no character could be loaded (%s: %s)",
                     characters_dir, r->failed[0].id, r->failed[0].message);
    r->n_slots = 1;
    for (int i = 0; i < n; i++)
        free(names[i]);
    free(names);
    if (rc != SF_OK)
        sf_registry_free(r);
    return rc;
}

void sf_registry_free(sf_registry *r)
{
    for (int i = 0; i < r->n; i++) {
        for (int k = 0; k < r->n_slots; k++)
            codecs_free(&r->entries[i].codecs[k]);
        free(r->entries[i].codecs);
        sf_basis_cache_free(r->entries[i].basis);
        sf_poser_free(&r->entries[i].poser);
        sf_model_free(&r->entries[i].model);
    }
    free(r->entries);
    free(r->failed);
    memset(r, 0, sizeof *r);
}

const sf_failed_character *sf_registry_failed(const sf_registry *r, const char *id, size_t len)
{
    for (int i = 0; i < r->n_failed; i++)
        if (strlen(r->failed[i].id) == len && memcmp(r->failed[i].id, id, len) == 0)
            return &r->failed[i];
    return NULL;
}

const sf_entry *sf_registry_find(const sf_registry *r, const char *id, size_t len)
{
    for (int i = 0; i < r->n; i++)
        if (strlen(r->entries[i].id) == len && memcmp(r->entries[i].id, id, len) == 0)
            return &r->entries[i];
    return NULL;
}

int sf_entry_pose_index(const sf_entry *e, const char *name, size_t len)
{
    const sf_character *c = &e->model.character;
    for (int p = 0; p < c->n_poses; p++)
        if (strlen(c->pose_names[p]) == len && memcmp(c->pose_names[p], name, len) == 0)
            return p;
    return -1;
}

sf_entry_codecs *sf_entry_codecs_here(const sf_entry *e)
{
    return &e->codecs[sf_codec_slot];
}

sf_code sf_registry_set_slots(sf_registry *r, int n_slots, sf_error *err)
{
    for (int i = 0; i < r->n && n_slots > r->n_slots; i++) {
        sf_entry *e = &r->entries[i];
        sf_entry_codecs *k = realloc(e->codecs, sizeof *k * (size_t)n_slots);
        if (!k)
            return sf_fail(err, SF_ERR_NOMEM, "out of memory");
        e->codecs = k;
        for (int s = r->n_slots; s < n_slots; s++) {
            sf_code rc = codecs_init(&k[s], e, &k[0], &r->draco, err);
            if (rc != SF_OK) {
                /* Entries before i got every slot; free theirs and ours beyond the old count. */
                while (--s >= r->n_slots)
                    codecs_free(&k[s]);
                for (int j = 0; j < i; j++)
                    for (int t = r->n_slots; t < n_slots; t++)
                        codecs_free(&r->entries[j].codecs[t]);
                return rc;
            }
        }
        e->draco = k[0].draco;
    }
    if (n_slots > r->n_slots)
        r->n_slots = n_slots;
    return SF_OK;
}
