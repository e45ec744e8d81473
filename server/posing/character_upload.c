#include "character_upload.h"

#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "character.h"
#include "character_tables.h"
#include "feature_proposal.h"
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
    static const char *const exts[] = {".skfm", ".glb", ".features.tsv", ".proposed.tsv",
                                       ".proposal.json"};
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

/* The proposal for the guided page and the API (GET .../proposal): the
 * reference, the fit, each FP with its vertex, position, confidence and
 * where the reference has it (on the reference's neutral, cm),
 * and the neutral mesh (cm to 1 µm, triangles) to place them on. */
static json_t *proposal_json(const sf_character *c, const sf_model *ref, const sf_fp_proposal *p)
{
    const char *reference = ref->character.name;
    json_t *fps = json_array(), *pos = json_array(), *tris = json_array();
    for (int f = 0; f < c->n_features; f++) {
        const sf_feature *ft = &c->features[f];
        const double *x = c->poses + 3 * ft->vertex;
        const double *y = ref->neutral + 3 * ref->character.features[f].vertex;
        json_array_append_new(
            fps, json_pack("{s:s, s:s, s:s, s:i, s:b, s:b, s:f, s:[f,f,f], s:[f,f,f]}", "id",
                           ft->id, "name", ft->name, "group", c->groups[ft->group].name, "vertex",
                           ft->vertex, "sketchable", ft->sketchable, "boundary", ft->boundary,
                           "confidence", round(p->confidence[f] * 1000) / 1000, "position",
                           round(x[0] * 1e4) / 1e4, round(x[1] * 1e4) / 1e4,
                           round(x[2] * 1e4) / 1e4, "reference_position", y[0], y[1], y[2]));
    }
    for (int i = 0; i < 3 * c->n_vertices; i++)
        json_array_append_new(pos, json_real(round(c->poses[i] * 1e4) / 1e4));
    for (int f = 0; f < c->n_faces; f++) /* polygons as fans */
        for (int k = c->face_start[f] + 1; k + 1 < c->face_start[f + 1]; k++) {
            json_array_append_new(tris, json_integer(c->face_vertices[c->face_start[f]]));
            json_array_append_new(tris, json_integer(c->face_vertices[k]));
            json_array_append_new(tris, json_integer(c->face_vertices[k + 1]));
        }
    return json_pack("{s:s, s:s, s:f, s:f, s:o, s:{s:o, s:o}}", "character", c->name, "reference",
                     reference, "fit_rms_cm", round(p->fit_rms_cm * 1e4) / 1e4, "scale",
                     round(p->scale * 1e4) / 1e4, "feature_points", fps, "mesh", "positions",
                     pos, "triangles", tris);
}

/* Store c's proposed FPs: <id>.proposed.tsv (a features.tsv to PUT back as
 * it is, or edited) and <id>.proposal.json. */
static sf_code store_proposal(sf_upload *u, const sf_character *c, const sf_model *ref,
                              const sf_fp_proposal *p)
{
    char path[4096], *text = NULL;
    size_t n = 0;
    FILE *f = open_memstream(&text, &n);
    int ok = f && sf_character_write_features(c, f) == 0;
    ok = f && fclose(f) == 0 && ok;
    path_of(path, sizeof path, u->dir, u->id, ".proposed.tsv");
    sf_code rc = ok ? sf_file_write_atomic(path, text, n, &u->err)
                    : sf_fail(&u->err, SF_ERR_NOMEM, "out of memory");
    free(text);
    json_t *doc = rc == SF_OK ? proposal_json(c, ref, p) : NULL;
    text = doc ? json_dumps(doc, JSON_COMPACT | JSON_REAL_PRECISION(7)) : NULL;
    json_decref(doc);
    path_of(path, sizeof path, u->dir, u->id, ".proposal.json");
    if (rc == SF_OK)
        rc = text ? sf_file_write_atomic(path, text, strlen(text), &u->err)
                  : sf_fail(&u->err, SF_ERR_NOMEM, "out of memory");
    free(text);
    return rc;
}

/* FPs proposed from the served character whose face fits c's best, stored
 * for the user to confirm; u->err says where to look. */
static sf_code propose_features(sf_upload *u, sf_character *c)
{
    const sf_character **refs = malloc(sizeof *refs * (size_t)(u->n_known + 1));
    const double **neutrals = malloc(sizeof *neutrals * (size_t)(u->n_known + 1));
    if (!refs || !neutrals) {
        free(refs), free(neutrals);
        return sf_fail(&u->err, SF_ERR_NOMEM, "out of memory");
    }
    for (int i = 0; i < u->n_known; i++)
        refs[i] = &u->known[i]->model.character, neutrals[i] = u->known[i]->model.neutral;
    sf_fp_proposal p;
    sf_error why = {0};
    int chosen;
    sf_code rc = sf_features_propose_best(refs, neutrals, u->n_known, c, &p, &chosen, &why);
    free(refs), free(neutrals);
    if (rc != SF_OK) {
        sf_fail(&u->err, SF_ERR_INVALID,
                "no served character has this mesh's topology (%d vertices, %d faces), nor a "
                "face that aligns with it (Y up, facing +Z): PUT its feature points to "
                "/v1/characters/%s/features.tsv", c->n_vertices, c->n_faces, u->id);
        return SF_OK; /* waiting for a features.tsv */
    }
    const sf_model *m = &u->known[chosen]->model;
    int lowest = 0;
    for (int f = 1; f < c->n_features; f++)
        if (p.confidence[f] < p.confidence[lowest])
            lowest = f;
    rc = store_proposal(u, c, m, &p);
    if (rc == SF_OK) /* (the status keeps 255 bytes of it) */
        sf_fail(&u->err, SF_ERR_INVALID,
                "a new topology: feature points proposed from %s (fit %.2f cm; least sure "
                "%s, %.2f): check them (/features.html?character=%s, or GET .../proposal), "
                "then PUT /v1/characters/%s/features.tsv",
                m->character.name, p.fit_rms_cm, c->features[lowest].name, p.confidence[lowest],
                u->id, u->id);
    sf_fp_proposal_free(&p);
    sf_character_clear_features(c);
    return rc;
}

/* c's FPs: the given features.tsv (contours derived on c's edges), else a
 * served character's of c's topology. 0: none known (needs features). */
static int find_features(sf_upload *u, sf_character *c, sf_code *rc)
{
    char path[4096];
    *rc = SF_OK;
    if (u->has_features) {
        path_of(path, sizeof path, u->dir, u->id, ".features.tsv");
        *rc = sf_character_add_features(c, path, NULL, &u->err);
        if (*rc == SF_OK)
            *rc = sf_features_derive_contours(c, &u->err);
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
        rc = propose_features(u, &c);
        sf_character_free(&c);
        if (rc != SF_OK)
            return SF_CHARACTER_FAILED;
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
    static const char *const done_with[] = {".features.tsv", ".proposed.tsv", ".proposal.json"};
    for (size_t i = 0; i < sizeof done_with / sizeof *done_with; i++) {
        path_of(path, sizeof path, u->dir, u->id, done_with[i]);
        unlink(path);
    }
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
