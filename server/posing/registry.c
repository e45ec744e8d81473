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

/* The model of character name: its folder trained (or its cached model
 * file), or the model file alone where there is no folder. */
static sf_code load_model(sf_model *m, const char *characters_dir, const char *name,
                          const char *models_dir, FILE *log, sf_error *err)
{
    char dir[4096], cache[4096];
    snprintf(dir, sizeof dir, "%s/%s/features.tsv", characters_dir, name);
    struct stat st;
    int model_only = stat(dir, &st) != 0; /* no folder: the model file is all there is */
    snprintf(dir, sizeof dir, "%s/%s", characters_dir, name);
    snprintf(cache, sizeof cache, "%s/%s.skfm", models_dir ? models_dir : "", name);
    sf_code rc = SF_OK;
    if (model_only) {
        if ((rc = sf_model_load(cache, m, err)) != SF_OK)
            return rc == SF_ERR_NOMEM ? rc : SF_ERR_INVALID;
        if (strcmp(m->character.name, name) != 0) {
            sf_model_free(m);
            return sf_fail(err, SF_ERR_INVALID, "%s holds character %s: name it %s.skfm", cache,
                           m->character.name, m->character.name);
        }
        if (log)
            fprintf(log, "sketchfaced: %s: loaded %s (no character folder)\n", name, cache);
    } else if (models_dir && load_cached(cache, name, m, log)) {
        if (log)
            fprintf(log, "sketchfaced: %s: loaded %s\n", name, cache);
    } else {
        if ((rc = train(dir, m, err)) != SF_OK)
            return rc;
        if (log)
            fprintf(log, "sketchfaced: %s: trained in %.2f s\n", name, m->train_seconds);
        if (models_dir) {
            sf_error werr = {0};
            if (sf_model_save(m, cache, NULL, &werr) != SF_OK && log)
                fprintf(log, "sketchfaced: cannot cache the model: %s\n", werr.message);
        }
    }
    return SF_OK;
}

static void entry_free(sf_entry *e)
{
    for (int k = 0; k < e->n_codecs; k++)
        codecs_free(&e->codecs[k]);
    free(e->codecs);
    sf_basis_cache_free(e->basis);
    sf_poser_free(&e->poser);
    sf_model_free(&e->model);
    free(e);
}

sf_entry *sf_entry_new(const sf_registry *r, sf_model *m, int uploaded, sf_error *err)
{
    sf_entry *e = calloc(1, sizeof *e);
    int slots = r->n_slots > 0 ? r->n_slots : 1;
    if (!e || !(e->codecs = calloc((size_t)slots, sizeof *e->codecs))) {
        free(e);
        sf_model_free(m);
        sf_fail(err, SF_ERR_NOMEM, "out of memory");
        return NULL;
    }
    e->model = *m;
    memset(m, 0, sizeof *m);
    e->id = e->model.character.name;
    e->uploaded = uploaded;
    atomic_init(&e->refs, 1);
    sf_code rc = sf_poser_init(&e->poser, &e->model, err);
    if (rc != SF_OK) {
        sf_model_free(&e->model);
        free(e->codecs);
        free(e);
        return NULL;
    }
    if (r->reach_cm >= 0) /* set by sf_registry_set_reach */
        e->poser.labeler.reach_cm = r->reach_cm;
    for (int k = 0; rc == SF_OK && k < slots; k++)
        if ((rc = codecs_init(&e->codecs[k], e, k ? &e->codecs[0] : NULL, &r->draco, err)) ==
            SF_OK)
            e->n_codecs = k + 1;
    if (rc == SF_OK) {
        e->draco = e->codecs[0].draco;
        rc = sf_gltf_draco_layout_init(&e->gltf, e->draco, e->model.neutral, err);
    }
    if (rc == SF_OK && !(e->basis = sf_basis_cache_new()))
        rc = sf_fail(err, SF_ERR_NOMEM, "out of memory");
    if (rc != SF_OK) {
        entry_free(e);
        return NULL;
    }
    return e;
}

const sf_entry *sf_entry_hold(const sf_entry *e)
{
    if (e)
        atomic_fetch_add(&((sf_entry *)e)->refs, 1);
    return e;
}

void sf_entry_release(const sf_entry *e)
{
    if (e && atomic_fetch_sub(&((sf_entry *)e)->refs, 1) == 1)
        entry_free((sf_entry *)e);
}

static int find_index(const sf_registry *r, const char *id, size_t len, int *at)
{
    int lo = 0, hi = r->n;
    while (lo < hi) { /* sorted by id (strcmp order) */
        int mid = (lo + hi) / 2;
        const char *x = r->entries[mid]->id;
        size_t xl = strlen(x);
        int c = memcmp(x, id, xl < len ? xl : len); /* strcmp's order; id may hold a NUL */
        if (c == 0)
            c = (xl > len) - (xl < len);
        if (c == 0) {
            *at = mid;
            return 1;
        }
        if (c < 0)
            lo = mid + 1;
        else
            hi = mid;
    }
    *at = lo;
    return 0;
}

sf_code sf_registry_add(sf_registry *r, sf_entry *e, sf_error *err)
{
    int at;
    if (find_index(r, e->id, strlen(e->id), &at))
        return sf_fail(err, SF_ERR_INVALID, "%s: a character of that id is served already", e->id);
    sf_entry **nn = realloc(r->entries, sizeof *nn * (size_t)(r->n + 1));
    if (!nn)
        return sf_fail(err, SF_ERR_NOMEM, "out of memory");
    r->entries = nn;
    memmove(&nn[at + 1], &nn[at], sizeof *nn * (size_t)(r->n - at));
    nn[at] = e;
    r->n++;
    sf_registry_drop_status(r, e->id);
    return SF_OK;
}

int sf_registry_remove(sf_registry *r, const char *id)
{
    int at;
    if (!find_index(r, id, strlen(id), &at))
        return 0;
    sf_entry *e = r->entries[at];
    memmove(&r->entries[at], &r->entries[at + 1], sizeof *r->entries * (size_t)(r->n - at - 1));
    r->n--;
    sf_entry_release(e);
    return 1;
}

static int status_index(const sf_registry *r, const char *id, size_t len)
{
    for (int i = 0; i < r->n_status; i++)
        if (strlen(r->status[i]->id) == len && memcmp(r->status[i]->id, id, len) == 0)
            return i;
    return -1;
}

sf_character_status *sf_registry_status(const sf_registry *r, const char *id, size_t len)
{
    int i = status_index(r, id, len);
    return i < 0 ? NULL : r->status[i];
}

sf_character_status *sf_registry_set_status(sf_registry *r, const char *id,
                                            sf_character_state state, int uploaded,
                                            const char *message)
{
    sf_character_status *st = sf_registry_status(r, id, strlen(id));
    if (!st) {
        sf_character_status **nn = realloc(r->status, sizeof *nn * (size_t)(r->n_status + 1));
        if (!nn || !(st = calloc(1, sizeof *st))) {
            if (nn)
                r->status = nn;
            return NULL;
        }
        r->status = nn;
        r->status[r->n_status++] = st;
        snprintf(st->id, sizeof st->id, "%.*s", (int)sizeof st->id - 1, id);
    }
    atomic_store(&st->state, (int)state);
    st->uploaded = uploaded;
    snprintf(st->message, sizeof st->message, "%.*s", (int)sizeof st->message - 1,
             message ? message : "");
    return st;
}

void sf_registry_drop_status(sf_registry *r, const char *id)
{
    int i = status_index(r, id, strlen(id));
    if (i < 0)
        return;
    free(r->status[i]);
    memmove(&r->status[i], &r->status[i + 1], sizeof *r->status * (size_t)(r->n_status - i - 1));
    r->n_status--;
}

const char *sf_character_state_name(sf_character_state s)
{
    static const char *const names[] = {"ready", "importing", "needs_features", "training",
                                        "failed"};
    return (unsigned)s < sizeof names / sizeof *names ? names[s] : "failed";
}

void sf_registry_set_reach(sf_registry *r, double reach_cm)
{
    r->reach_cm = reach_cm;
    for (int i = 0; i < r->n; i++)
        r->entries[i]->poser.labeler.reach_cm = reach_cm;
}

/* Log why name is not served and list it as failed. */
static void fail_character(sf_registry *r, const char *name, int uploaded, const char *why,
                           FILE *log)
{
    if (log)
        fprintf(log, "sketchfaced: %s: not served: %s\n", name, why);
    sf_registry_set_status(r, name, SF_CHARACTER_FAILED, uploaded, why);
}

sf_code sf_registry_load(sf_registry *r, const char *characters_dir, const char *models_dir,
                         const sf_draco_opts *draco, FILE *log, sf_error *err)
{
    memset(r, 0, sizeof *r);
    r->draco = *draco;
    r->n_slots = 1;
    r->reach_cm = -1; /* the labeler's default until set */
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
    /* One bad folder does not stop the others: it is logged, listed as
     * failed with its message, and skipped; only running out of memory, or
     * no character at all, stops the load. */
    for (int i = 0; rc == SF_OK && i < n; i++) {
        sf_error one = {0};
        sf_model m;
        sf_code c = load_model(&m, characters_dir, names[i], models_dir, log, &one);
        sf_entry *e = c == SF_OK ? sf_entry_new(r, &m, 0, &one) : NULL;
        if (e && (c = sf_registry_add(r, e, &one)) != SF_OK)
            sf_entry_release(e);
        else if (!e && c == SF_OK)
            c = one.code ? one.code : SF_ERR_NOMEM;
        if (c == SF_ERR_NOMEM)
            rc = sf_fail(err, c, "%s: %s", names[i], one.message);
        else if (c != SF_OK)
            fail_character(r, names[i], 0, one.message, log);
    }
    if (rc == SF_OK && r->n == 0)
        rc = sf_fail(err, SF_ERR_INVALID, "%s: no character could be loaded (%s: %s)",
                     characters_dir, r->status[0]->id, r->status[0]->message);
    for (int i = 0; i < n; i++)
        free(names[i]);
    free(names);
    if (rc != SF_OK)
        sf_registry_free(r);
    return rc;
}

sf_code sf_registry_load_uploads(sf_registry *r, const char *dir, FILE *log, sf_error *err)
{
    struct dirent **names = NULL;
    int n = scandir(dir, &names, NULL, alphasort);
    if (n < 0)
        return SF_OK; /* nothing uploaded yet */
    sf_code rc = SF_OK;
    for (int i = 0; i < n; i++) {
        const char *f = names[i]->d_name;
        size_t len = strlen(f);
        int model = len > 5 && !strcmp(f + len - 5, ".skfm");
        int glb = len > 4 && !strcmp(f + len - 4, ".glb");
        char id[SF_NAME_LEN], path[4096];
        if (rc != SF_OK || f[0] == '.' || !(model || glb) ||
            len - (model ? 5 : 4) >= sizeof id)
            continue;
        snprintf(id, sizeof id, "%.*s", (int)(len - (model ? 5 : 4)), f);
        if (sf_registry_find(r, id, strlen(id)) ||
            (sf_registry_status(r, id, strlen(id)) && glb))
            continue; /* a bundled one of that id, or its model read already */
        if (glb) {
            sf_registry_set_status(r, id, SF_CHARACTER_NEEDS_FEATURES, 1,
                                   "no character of its topology: PUT its features.tsv");
            continue;
        }
        snprintf(path, sizeof path, "%s/%s", dir, f);
        sf_error one = {0};
        sf_model m;
        sf_code c = sf_model_load(path, &m, &one);
        if (c == SF_OK && strcmp(m.character.name, id) != 0) {
            c = sf_fail(&one, SF_ERR_INVALID, "%s holds character %s", path, m.character.name);
            sf_model_free(&m);
        }
        sf_entry *e = c == SF_OK ? sf_entry_new(r, &m, 1, &one) : NULL;
        if (e && (c = sf_registry_add(r, e, &one)) != SF_OK)
            sf_entry_release(e);
        else if (!e && c == SF_OK)
            c = one.code ? one.code : SF_ERR_NOMEM;
        if (c == SF_ERR_NOMEM)
            rc = sf_fail(err, c, "%s: %s", id, one.message);
        else if (c != SF_OK)
            fail_character(r, id, 1, one.message, log);
        else if (log)
            fprintf(log, "sketchfaced: %s: loaded %s (uploaded)\n", id, path);
    }
    for (int i = 0; i < n; i++)
        free(names[i]);
    free(names);
    return rc;
}

void sf_registry_free(sf_registry *r)
{
    for (int i = 0; i < r->n; i++)
        sf_entry_release(r->entries[i]);
    free(r->entries);
    for (int i = 0; i < r->n_status; i++)
        free(r->status[i]);
    free(r->status);
    memset(r, 0, sizeof *r);
}

const sf_entry *sf_registry_find(const sf_registry *r, const char *id, size_t len)
{
    int at;
    return find_index(r, id, len, &at) ? r->entries[at] : NULL;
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
    for (int i = 0; i < r->n; i++) {
        sf_entry *e = r->entries[i];
        if (n_slots <= e->n_codecs)
            continue;
        sf_entry_codecs *k = realloc(e->codecs, sizeof *k * (size_t)n_slots);
        if (!k)
            return sf_fail(err, SF_ERR_NOMEM, "out of memory");
        e->codecs = k;
        for (int s = e->n_codecs; s < n_slots; s++) {
            sf_code rc = codecs_init(&k[s], e, &k[0], &r->draco, err);
            if (rc != SF_OK)
                return rc; /* the slots made so far are kept (n_codecs), freed with e */
            e->n_codecs = s + 1;
        }
        e->draco = k[0].draco;
    }
    if (n_slots > r->n_slots)
        r->n_slots = n_slots;
    return SF_OK;
}
