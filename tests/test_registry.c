/* The character registry (server/posing/registry.h): the bundled
 * characters loaded from CHARACTERS_DIR (sorted, each with its model,
 * poser and encoders), lookup by id and by pose name, codec slots, freeing;
 * which folders count as characters; the model cache (written, loaded,
 * retrained when damaged or another character's, an unwritable cache
 * folder only logged); and the failures, which leave nothing allocated. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "model_file.h"
#include "registry.h"
#include "test_util.h"

static const sf_draco_opts draco = SF_DRACO_DEFAULTS;

/* Run a shell command made from fmt. */
__attribute__((format(printf, 1, 2))) static void run(const char *fmt, ...)
{
    char cmd[2048];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(cmd, sizeof cmd, fmt, ap);
    va_end(ap);
    if (system(cmd) != 0)
        fail_msg("failed: %s", cmd);
}

static int exists(const char *dir, const char *name)
{
    char path[1024];
    snprintf(path, sizeof path, "%s/%s", dir, name);
    return access(path, F_OK) == 0;
}

static void assert_registry_empty(const sf_registry *r)
{
    assert_int_equal(r->n, 0);
    assert_null(r->entries);
}

static void test_bundled_characters(void **state)
{
    (void)state;
    sf_registry r;
    sf_error err = {0};
    if (sf_registry_load(&r, CHARACTERS_DIR, NULL, &draco, NULL, &err) != SF_OK)
        fail_msg("%s", err.message);
    /* Both bundled characters, sorted by id. */
    assert_int_equal(r.n, 2);
    assert_string_equal(r.entries[0]->id, "ict-generic");
    assert_string_equal(r.entries[1]->id, "ict-identity-b");
    assert_int_equal(r.n_slots, 1);
    assert_int_equal(r.draco.position_bits, draco.position_bits);
    for (int i = 0; i < r.n; i++) {
        const sf_entry *e = r.entries[i];
        assert_ptr_equal(e->id, e->model.character.name);
        assert_ptr_equal(e->poser.model, &e->model);
        assert_int_equal(e->model.character.n_features, 46);
        assert_int_equal(e->model.character.n_poses, 36);
        assert_non_null(e->codecs[0].draco);
        assert_non_null(e->codecs[0].stream);
        assert_ptr_equal(e->draco, e->codecs[0].draco);
        assert_ptr_equal(sf_entry_codecs_here(e), &e->codecs[0]);
    }
    /* Lookup by id: exact bytes of exactly len. */
    assert_ptr_equal(sf_registry_find(&r, "ict-generic", 11), r.entries[0]);
    assert_ptr_equal(sf_registry_find(&r, "ict-identity-b", 14), r.entries[1]);
    assert_ptr_equal(sf_registry_find(&r, "ict-generic/poses", 11), r.entries[0]);
    char *exact = malloc(14);
    memcpy(exact, "ict-identity-b", 14);
    assert_ptr_equal(sf_registry_find(&r, exact, 14), r.entries[1]);
    free(exact);
    /* Unknown ids: prefixes, extensions, case, nothing. */
    assert_null(sf_registry_find(&r, "ict-generic", 10));
    assert_null(sf_registry_find(&r, "ict", 3));
    assert_null(sf_registry_find(&r, "ict-generic-x", 13));
    assert_null(sf_registry_find(&r, "ICT-GENERIC", 11));
    assert_null(sf_registry_find(&r, "ict-identity", 12));
    assert_null(sf_registry_find(&r, "", 0));
    assert_null(sf_registry_find(&r, "ict-generic\0", 12));
    assert_null(sf_registry_find(&r, "nobody", 6));
    /* Training poses by name. */
    const sf_entry *e = r.entries[0];
    const sf_character *c = &e->model.character;
    assert_int_equal(sf_entry_pose_index(e, "neutral", 7), 0);
    for (int p = 0; p < c->n_poses; p++)
        assert_int_equal(sf_entry_pose_index(e, c->pose_names[p], strlen(c->pose_names[p])), p);
    assert_int_equal(sf_entry_pose_index(e, "neutral", 3), -1);
    assert_int_equal(sf_entry_pose_index(e, "neutrals", 8), -1);
    assert_int_equal(sf_entry_pose_index(e, "NEUTRAL", 7), -1);
    assert_int_equal(sf_entry_pose_index(e, "", 0), -1);
    /* Codec slots: more are added, never fewer; each thread's own. */
    assert_int_equal(sf_registry_set_slots(&r, 3, &err), SF_OK);
    assert_int_equal(r.n_slots, 3);
    assert_int_equal(sf_registry_set_slots(&r, 2, &err), SF_OK);
    assert_int_equal(r.n_slots, 3);
    for (int i = 0; i < r.n; i++) {
        const sf_entry *x = r.entries[i];
        assert_ptr_equal(x->draco, x->codecs[0].draco);
        for (int k = 0; k < 3; k++) {
            assert_non_null(x->codecs[k].draco);
            assert_non_null(x->codecs[k].stream);
            for (int j = 0; j < k; j++) {
                assert_ptr_not_equal(x->codecs[k].draco, x->codecs[j].draco);
                assert_ptr_not_equal(x->codecs[k].stream, x->codecs[j].stream);
            }
        }
        sf_codec_slot = 2;
        assert_ptr_equal(sf_entry_codecs_here(x), &x->codecs[2]);
        sf_codec_slot = 0;
    }
    /* Freeing empties the registry; freeing again is harmless. */
    sf_registry_free(&r);
    assert_registry_empty(&r);
    sf_registry_free(&r);
    assert_registry_empty(&r);
}

/* A characters folder: tiny characters a-tiny and b-tiny (made in reverse
 * order) and things that are not characters. Caller frees. */
static char *tiny_characters(void)
{
    char tmpl[] = "/tmp/sf-registry-XXXXXX";
    if (!mkdtemp(tmpl))
        fail_msg("mkdtemp");
    char *dir = strdup(tmpl);
    const char *names[2] = {"b-tiny", "a-tiny"};
    for (int i = 0; i < 2; i++) {
        char *made = tu_make_character(8, 11u + (unsigned)i);
        char to[512];
        snprintf(to, sizeof to, "%s/%s", dir, names[i]);
        run("mv '%s' '%s'", made, to);
        free(made);
    }
    /* Hidden, without features.tsv, features.tsv not a file, a plain file. */
    run("cp -r '%s/a-tiny' '%s/.hidden'", dir, dir);
    run("mkdir '%s/empty' && mkdir -p '%s/weird/features.tsv'", dir, dir);
    tu_write_file(dir, "notes.txt", "not a character\n");
    return dir;
}

/* Load dir with the cache models (may be NULL); the log's text in *log
 * (caller frees). */
static sf_code load_logged(sf_registry *r, const char *dir, const char *models, char **log,
                           sf_error *err)
{
    size_t len;
    FILE *f = open_memstream(log, &len);
    assert_non_null(f);
    sf_code rc = sf_registry_load(r, dir, models, &draco, f, err);
    fclose(f);
    return rc;
}

static void expect_in_log(const char *log, const char *text)
{
    if (!strstr(log, text))
        fail_msg("\"%s\" is not in the log:\n%s", text, log);
}

static void test_which_folders_count(void **state)
{
    (void)state;
    char *dir = tiny_characters();
    sf_registry r;
    sf_error err = {0};
    if (sf_registry_load(&r, dir, NULL, &draco, NULL, &err) != SF_OK)
        fail_msg("%s", err.message);
    assert_int_equal(r.n, 2);
    assert_string_equal(r.entries[0]->id, "a-tiny");
    assert_string_equal(r.entries[1]->id, "b-tiny");
    assert_int_equal(r.entries[0]->model.character.n_vertices, TU_GRID * TU_GRID);
    assert_non_null(sf_registry_find(&r, "b-tiny", 6));
    assert_null(sf_registry_find(&r, ".hidden", 7));
    assert_null(sf_registry_find(&r, "empty", 5));
    assert_null(sf_registry_find(&r, "weird", 5));
    assert_int_equal(sf_entry_pose_index(r.entries[1], "pose_7", 6), 7);
    assert_int_equal(sf_entry_pose_index(r.entries[1], "pose_8", 6), -1);
    sf_registry_free(&r);
    tu_remove_dir(dir);
}

static void test_model_cache(void **state)
{
    (void)state;
    char *dir = tiny_characters();
    char models[600];
    snprintf(models, sizeof models, "%s/.models", dir);
    assert_int_equal(mkdir(models, 0700), 0);
    sf_registry first, r;
    sf_error err = {0};
    char *log;
    /* Trained, and the cache written. */
    assert_int_equal(load_logged(&first, dir, models, &log, &err), SF_OK);
    expect_in_log(log, "a-tiny: trained");
    expect_in_log(log, "b-tiny: trained");
    free(log);
    assert_true(exists(models, "a-tiny.skfm"));
    assert_true(exists(models, "b-tiny.skfm"));
    /* Loaded from the cache: the same models. */
    assert_int_equal(load_logged(&r, dir, models, &log, &err), SF_OK);
    expect_in_log(log, "a-tiny: loaded");
    expect_in_log(log, "b-tiny: loaded");
    assert_null(strstr(log, "trained"));
    free(log);
    assert_int_equal(r.n, 2);
    for (int i = 0; i < 2; i++) {
        const sf_model *a = &first.entries[i]->model, *b = &r.entries[i]->model;
        assert_string_equal(b->character.name, a->character.name);
        size_t n3 = 3 * (size_t)a->character.n_vertices;
        assert_memory_equal(b->neutral, a->neutral, sizeof *a->neutral * n3);
    }
    sf_registry_free(&r);
    /* A damaged cache file: retrained and rewritten. */
    char path[700];
    snprintf(path, sizeof path, "%s/a-tiny.skfm", models);
    struct stat st;
    assert_int_equal(stat(path, &st), 0);
    assert_int_equal(truncate(path, st.st_size / 2), 0);
    assert_int_equal(load_logged(&r, dir, models, &log, &err), SF_OK);
    expect_in_log(log, "a-tiny.skfm");
    expect_in_log(log, "retraining");
    expect_in_log(log, "a-tiny: trained");
    expect_in_log(log, "b-tiny: loaded");
    free(log);
    sf_registry_free(&r);
    assert_int_equal(load_logged(&r, dir, models, &log, &err), SF_OK);
    expect_in_log(log, "a-tiny: loaded");
    free(log);
    sf_registry_free(&r);
    /* Another character's model under this one's name: retrained. */
    run("cp '%s/b-tiny.skfm' '%s/a-tiny.skfm'", models, models);
    assert_int_equal(load_logged(&r, dir, models, &log, &err), SF_OK);
    expect_in_log(log, "holds character b-tiny, not a-tiny; retraining");
    free(log);
    assert_string_equal(r.entries[0]->id, "a-tiny");
    assert_memory_equal(r.entries[0]->model.neutral, first.entries[0]->model.neutral,
                        sizeof(double) * 3 * TU_GRID * TU_GRID);
    sf_registry_free(&r);
    /* A cache folder that can't be written: served anyway, and said. */
    char unwritable[700];
    snprintf(unwritable, sizeof unwritable, "%s/notes.txt/models", dir);
    assert_int_equal(load_logged(&r, dir, unwritable, &log, &err), SF_OK);
    expect_in_log(log, "cannot cache the model");
    free(log);
    assert_int_equal(r.n, 2);
    sf_registry_free(&r);
    sf_registry_free(&first);
    tu_remove_dir(dir);
}

static void test_failures_leave_nothing(void **state)
{
    (void)state;
    sf_registry r;
    sf_error err = {0};
    /* No such folder. */
    assert_int_equal(sf_registry_load(&r, "/nonexistent/characters", NULL, &draco, NULL, &err),
                     SF_ERR_IO);
    assert_non_null(strstr(err.message, "/nonexistent/characters"));
    assert_registry_empty(&r);
    /* A folder without characters. */
    char *dir = tiny_characters();
    char path[600];
    snprintf(path, sizeof path, "%s/empty", dir);
    err = (sf_error){0};
    assert_int_equal(sf_registry_load(&r, path, NULL, &draco, NULL, &err), SF_ERR_INVALID);
    assert_non_null(strstr(err.message, "no character folders"));
    assert_registry_empty(&r);
    /* A broken character after a good one, and before: it is listed as
     * failed with its message, the good one serves (ASan checks that the
     * broken one's half-loaded parts are freed). */
    tu_write_file(dir, "b-tiny/features.tsv", "id\tname\n1\n");
    for (int order = 0; order < 2; order++) {
        if (order)
            run("mv '%s/b-tiny' '%s/0-broken'", dir, dir);
        err = (sf_error){0};
        assert_int_equal(sf_registry_load(&r, dir, NULL, &draco, NULL, &err), SF_OK);
        assert_int_equal(r.n, 1);
        assert_string_equal(r.entries[0]->id, "a-tiny");
        assert_int_equal(r.n_status, 1);
        const sf_character_status *st = r.status[0];
        assert_string_equal(st->id, order ? "0-broken" : "b-tiny");
        assert_int_equal(atomic_load(&st->state), SF_CHARACTER_FAILED);
        assert_non_null(strstr(st->message, "features.tsv"));
        assert_ptr_equal(sf_registry_status(&r, st->id, strlen(st->id)), st);
        assert_null(sf_registry_find(&r, st->id, strlen(st->id)));
        sf_registry_free(&r);
        assert_registry_empty(&r);
    }
    /* The only character broken (its pose file missing): nothing to serve. */
    run("rm -r '%s/0-broken' && rm '%s/a-tiny/poses/03.obj'", dir, dir);
    err = (sf_error){0};
    assert_int_not_equal(sf_registry_load(&r, dir, NULL, &draco, NULL, &err), SF_OK);
    assert_non_null(strstr(err.message, "03.obj"));
    assert_registry_empty(&r);
    tu_remove_dir(dir);
}

/* While serving: an entry added in id order (replacing the id's status),
 * removed while a job holds it (freed by the last release: ASan checks),
 * statuses set, moved on and dropped. */
static void test_changes_while_serving(void **state)
{
    (void)state;
    char *dir = tiny_characters();
    sf_registry r;
    sf_error err = {0};
    if (sf_registry_load(&r, dir, NULL, &draco, NULL, &err) != SF_OK)
        fail_msg("%s", err.message);
    assert_int_equal(sf_registry_set_slots(&r, 2, &err), SF_OK);
    sf_registry_set_reach(&r, 0.5);
    /* A copy of a-tiny under another id, as an upload makes it. */
    sf_model m;
    char path[600];
    snprintf(path, sizeof path, "%s/a.skfm", dir);
    assert_int_equal(sf_model_save(&r.entries[0]->model, path, NULL, &err), SF_OK);
    assert_int_equal(sf_model_load(path, &m, &err), SF_OK);
    snprintf(m.character.name, sizeof m.character.name, "ab-tiny");
    sf_character_status *st = sf_registry_set_status(&r, "ab-tiny", SF_CHARACTER_TRAINING, 1, "");
    assert_non_null(st);
    assert_ptr_equal(sf_registry_status(&r, "ab-tiny", 7), st);
    assert_string_equal(sf_character_state_name(SF_CHARACTER_TRAINING), "training");
    sf_entry *e = sf_entry_new(&r, &m, 1, &err);
    assert_non_null(e);
    assert_null(m.neutral); /* taken */
    assert_int_equal(e->n_codecs, 2);
    assert_true(e->poser.labeler.reach_cm == 0.5);
    assert_int_equal(sf_registry_add(&r, e, &err), SF_OK);
    assert_null(sf_registry_status(&r, "ab-tiny", 7)); /* served now */
    assert_int_equal(r.n, 3);
    assert_string_equal(r.entries[1]->id, "ab-tiny"); /* between a-tiny and b-tiny */
    assert_ptr_equal(sf_registry_find(&r, "ab-tiny", 7), e);
    assert_ptr_equal(sf_registry_find(&r, "b-tiny", 6), r.entries[2]);
    /* The same id again: refused. */
    sf_entry dup = {.id = "ab-tiny"};
    assert_int_equal(sf_registry_add(&r, &dup, &err), SF_ERR_INVALID);
    /* Removed while held: still whole for its holder. */
    const sf_entry *held = sf_entry_hold(e);
    assert_int_equal(sf_registry_remove(&r, "ab-tiny"), 1);
    assert_int_equal(sf_registry_remove(&r, "ab-tiny"), 0);
    assert_null(sf_registry_find(&r, "ab-tiny", 7));
    assert_int_equal(r.n, 2);
    assert_int_equal(held->model.character.n_vertices, TU_GRID * TU_GRID);
    sf_entry_release(held);
    /* Statuses: set, changed in place, dropped. */
    st = sf_registry_set_status(&r, "up", SF_CHARACTER_IMPORTING, 1, NULL);
    assert_ptr_equal(sf_registry_set_status(&r, "up", SF_CHARACTER_FAILED, 1, "why"), st);
    assert_int_equal(atomic_load(&st->state), SF_CHARACTER_FAILED);
    assert_string_equal(st->message, "why");
    sf_registry_drop_status(&r, "up");
    assert_null(sf_registry_status(&r, "up", 2));
    sf_registry_drop_status(&r, "up");
    sf_registry_free(&r);
    tu_remove_dir(dir);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_bundled_characters),
        cmocka_unit_test(test_which_folders_count),
        cmocka_unit_test(test_model_cache),
        cmocka_unit_test(test_failures_leave_nothing),
        cmocka_unit_test(test_changes_while_serving),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
