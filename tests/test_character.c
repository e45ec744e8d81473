/* Character loading: the bundled characters, a synthetic one, and every
 * rejection the loader promises (with the file and line it names),
 * contours.tsv's included. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "character.h"
#include "test_util.h"

#ifndef CHARACTERS_DIR
#error "CHARACTERS_DIR must point at the bundled characters"
#endif

static void test_bundled_characters_load(void **state)
{
    (void)state;
    const char *names[] = {"ict-generic", "ict-identity-b"};
    for (int i = 0; i < 2; i++) {
        char dir[1024];
        snprintf(dir, sizeof dir, "%s/%s", CHARACTERS_DIR, names[i]);
        sf_character c;
        sf_error err = {0};
        assert_int_equal(sf_character_load(dir, &c, &err), SF_OK);
        assert_string_equal(c.name, names[i]);
        assert_int_equal(c.n_poses, 36);
        assert_int_equal(c.n_vertices, 9409);
        assert_int_equal(c.n_faces, 9230);
        assert_int_equal(c.n_features, 46);
        assert_int_equal(sf_character_sketchable_count(&c), 32);
        assert_string_equal(c.pose_names[0], "neutral");
        assert_string_equal(c.features[14].id, "8.4");
        assert_int_equal(c.features[14].vertex, 5708);
        assert_true(c.features[14].boundary);
        /* Groups in path order, loops for eyes and lips. */
        assert_int_equal(c.n_groups, 9);
        assert_string_equal(c.groups[4].name, "lips_outer");
        assert_int_equal(c.groups[4].count, 10);
        assert_true(c.groups[4].closed);
        assert_false(c.groups[0].closed);
        assert_false(c.groups[6].sketchable);
        if (i == 0) { /* first vertex of its neutral: v 0.00000 -2.48251 11.83870 */
            assert_float_equal(c.poses[1], -2.48251, 1e-9);
            assert_float_equal(c.poses[2], 11.83870, 1e-9);
        }
        /* Quads in file order: f 874 12 871 873 (1-based). */
        assert_int_equal(c.face_start[1] - c.face_start[0], 4);
        assert_int_equal(c.face_vertices[0], 873);
        assert_int_equal(c.face_vertices[1], 11);
        /* The 6 sketchable groups' contours (contours.tsv), none for the others;
         * each starts at its first FP and passes the rest in row order. */
        static const int contour_n[9] = {21, 21, 50, 50, 80, 76, 0, 0, 0};
        for (int g = 0; g < c.n_groups; g++) {
            const sf_feature_group *gr = &c.groups[g];
            assert_int_equal(gr->contour_n, contour_n[g]);
            assert_true((gr->contour != NULL) == (contour_n[g] > 0));
            int pos[16];
            assert_int_equal(sf_contour_fp_positions(&c, g, pos), contour_n[g] > 0);
            for (int j = 0; contour_n[g] && j < gr->count; j++) {
                assert_int_equal(gr->contour[pos[j]], c.features[gr->first + j].vertex);
                assert_true(j == 0 ? pos[j] == 0 : pos[j] > pos[j - 1]);
            }
        }
        assert_int_equal(c.groups[4].contour[0], 5708); /* lip_corner_r */
        assert_int_equal(c.groups[4].contour[79], 5680);
        /* The topology copy owns copies of them. */
        sf_character copy;
        assert_int_equal(sf_character_copy_topology(&c, &copy, &err), SF_OK);
        for (int g = 0; g < c.n_groups; g++) {
            assert_int_equal(copy.groups[g].contour_n, c.groups[g].contour_n);
            if (c.groups[g].contour) {
                assert_ptr_not_equal(copy.groups[g].contour, c.groups[g].contour);
                assert_memory_equal(copy.groups[g].contour, c.groups[g].contour,
                                    sizeof(int) * (size_t)c.groups[g].contour_n);
            } else {
                assert_null(copy.groups[g].contour);
            }
        }
        sf_character_free(&copy);
        sf_character_free(&c);
    }
}

static void test_synthetic_character_loads(void **state)
{
    (void)state;
    char *dir = tu_make_character(5, 7);
    sf_character c;
    sf_error err = {0};
    assert_int_equal(sf_character_load(dir, &c, &err), SF_OK);
    assert_int_equal(c.n_vertices, TU_GRID * TU_GRID);
    assert_int_equal(c.n_poses, 5);
    assert_int_equal(c.n_features, 9);
    assert_int_equal(c.n_groups, 3);
    assert_int_equal(c.features[6].order, 3);
    double *P = sf_character_feature_matrix(&c);
    assert_float_equal(P[3 * 8 + 0], 3.0, 1e-12); /* nose_bridge on vertex 3 of the neutral */
    free(P);
    sf_character_free(&c);
    tu_remove_dir(dir);
}

/* Load must fail with `code` and a message containing every needle. */
static void expect_rejection(const char *dir, sf_code code, const char *needle1,
                             const char *needle2)
{
    sf_character c;
    sf_error err = {0};
    sf_code rc = sf_character_load(dir, &c, &err);
    if (rc != code || !strstr(err.message, needle1) ||
        (needle2 && !strstr(err.message, needle2)))
        fail_msg("expected %s error mentioning '%s'%s%s, got %s: %s",
                 sf_code_name(code), needle1, needle2 ? " and " : "",
                 needle2 ? needle2 : "", sf_code_name(rc), err.message);
    /* Nothing is left allocated on failure. */
    assert_null(c.poses);
    assert_null(c.features);
}

static void test_missing_files(void **state)
{
    (void)state;
    char *dir = tu_make_character(4, 1);
    char path[4200];
    snprintf(path, sizeof path, "%s/poses/02.obj", dir);
    unlink(path);
    expect_rejection(dir, SF_ERR_IO, "poses.tsv:4", "02.obj: cannot open");
    snprintf(path, sizeof path, "%s/poses.tsv", dir);
    unlink(path);
    expect_rejection(dir, SF_ERR_IO, "poses.tsv", "cannot open");
    snprintf(path, sizeof path, "%s/features.tsv", dir);
    unlink(path);
    expect_rejection(dir, SF_ERR_IO, "features.tsv", "cannot open");
    tu_remove_dir(dir);
    expect_rejection("/nonexistent/character", SF_ERR_IO, "features.tsv", NULL);
}

static void test_vertex_count_mismatch(void **state)
{
    (void)state;
    char *dir = tu_make_character(4, 2);
    size_t n;
    char *obj = tu_read_file(dir, "poses/03.obj", &n);
    char *extra = malloc(n + 64);
    char *f = strstr(obj, "\nf ");
    snprintf(extra, n + 64, "%.*s\nv 9 9 9%s", (int)(f - obj), obj, f);
    tu_write_file(dir, "poses/03.obj", extra);
    expect_rejection(dir, SF_ERR_FORMAT, "03.obj", "37 vertices");
    free(obj), free(extra);
    tu_remove_dir(dir);
}

static void test_connectivity_mismatch(void **state)
{
    (void)state;
    char *dir = tu_make_character(4, 3);
    tu_replace_in_file(dir, "poses/02.obj", "f 1 2 8 7", "f 1 2 8 7 13");
    /* OpenMesh may refuse the odd face outright; either way it is rejected
     * as this pose's problem. */
    sf_character c;
    sf_error err = {0};
    assert_int_not_equal(sf_character_load(dir, &c, &err), SF_OK);
    assert_non_null(strstr(err.message, "02.obj"));
    tu_replace_in_file(dir, "poses/02.obj", "f 1 2 8 7 13", "f 2 8 7 1");
    expect_rejection(dir, SF_ERR_FORMAT, "02.obj", "connectivity differs");
    tu_remove_dir(dir);
}

/* Faces OpenMesh's OBJ reader would assert on (a corner without a vertex
 * index) or skip with a warning: rejected, naming the file and line. */
static void test_bad_face_corners(void **state)
{
    (void)state;
    static const struct { const char *face, *why; } bad[] = {
        {"f /1 /2 /8 /7", "bad face corner"}, {"f 1 2 0 7", "bad face corner"},
        {"f 1 2 99 7", "bad face corner"},    {"f 1 2 x 7", "bad face corner"},
        {"f 1 2", "3 corners"}};
    for (size_t i = 0; i < sizeof bad / sizeof *bad; i++) {
        char *dir = tu_make_character(4, 3);
        tu_replace_in_file(dir, "poses/02.obj", "f 1 2 8 7", bad[i].face);
        expect_rejection(dir, SF_ERR_FORMAT, "02.obj:", bad[i].why);
        tu_remove_dir(dir);
    }
}

static void test_non_finite_coordinates(void **state)
{
    (void)state;
    const char *bad[] = {"nan", "inf", "-inf", "1e999"};
    for (int i = 0; i < 4; i++) {
        char *dir = tu_make_character(3, 4);
        char *obj = tu_read_file(dir, "poses/01.obj", NULL);
        /* Third vertex record, on line 4 (line 1 is a comment). */
        char *l = strstr(strstr(strstr(obj, "\nv ") + 1, "\nv ") + 1, "\nv ");
        char *eol = strchr(l + 1, '\n');
        char repl[64];
        snprintf(repl, sizeof repl, "\nv 0 %s 0", bad[i]);
        size_t n = strlen(obj) + 64;
        char *out = malloc(n);
        snprintf(out, n, "%.*s%s%s", (int)(l - obj), obj, repl, eol);
        tu_write_file(dir, "poses/01.obj", out);
        sf_character c;
        sf_error err = {0};
        sf_code rc = sf_character_load(dir, &c, &err);
        assert_int_equal(rc, SF_ERR_FORMAT);
        if (!strstr(err.message, "01.obj:4: vertex 2 has a non-finite"))
            fail_msg("(%s) rejected as: %s", bad[i], err.message);
        free(obj), free(out);
        tu_remove_dir(dir);
    }
}

/* One edit of a file of a fresh synthetic character, and the rejection it
 * must cause. */
typedef struct edit_case {
    const char *from, *to, *needle1, *needle2;
} edit_case;

static void run_edit_cases(const char *file, const edit_case *cases, size_t n,
                           int n_poses, unsigned seed)
{
    for (size_t i = 0; i < n; i++) {
        char *dir = tu_make_character(n_poses, seed);
        tu_replace_in_file(dir, file, cases[i].from, cases[i].to);
        expect_rejection(dir, SF_ERR_FORMAT, cases[i].needle1, cases[i].needle2);
        tu_remove_dir(dir);
    }
}

static void test_feature_table_rejections(void **state)
{
    (void)state;
    static const edit_case cases[] = {
        {"\t20\t1\t1", "\t36\t1\t1", "features.tsv:7", "out of range"},
        {"\t20\t1\t1", "\t-1\t1\t1", "features.tsv:7", "non-negative"},
        {"\t20\t1\t1", "\tx\t1\t1", "features.tsv:7", "not a non-negative"},
        {"3.12\t", "4.4\t", "features.tsv:7", "duplicate feature id '4.4' (first on line 3)"},
        {"eye_upper\teye_r\t19\t1", "eye_upper\teye_r\t19\t0", "group 'eye_r' has 3 sketchable FPs of 4", "features.tsv:5"},
        {"eye_upper\teye_r", "eye_upper\tbrow_r", "features.tsv:6", "contiguous"},
        {"\t1\t0\n9.3", "\t2\t0\n9.3", "features.tsv:8", "0 or 1"},
        {"boundary\n", "edge\n", "features.tsv:1", "header"},
        {"\tnose\t2\t0\t0", "\tnose\t2\t0", "features.tsv:9", "6 fields"},
    };
    run_edit_cases("features.tsv", cases, sizeof cases / sizeof *cases, 3, 5);
    /* A sketchable group of one FP cannot carry a stroke. */
    char *dir = tu_make_character(3, 5);
    tu_write_file(dir, "features.tsv",
                  "id\tname\tgroup\tvertex\tsketchable\tboundary\n"
                  "1\ta\tsolo\t1\t1\t1\n");
    expect_rejection(dir, SF_ERR_FORMAT, "features.tsv:2", "at least 2 FPs");
    tu_write_file(dir, "features.tsv", "");
    expect_rejection(dir, SF_ERR_FORMAT, "features.tsv", "empty");
    tu_remove_dir(dir);
}

static void test_pose_table_rejections(void **state)
{
    (void)state;
    static const edit_case cases[] = {
        {"2\tpose_2", "7\tpose_2", "poses.tsv:4", "index must be 2"},
        {"pose_2", "pose_1", "poses.tsv:4", "duplicate pose name"},
        {"index\tname", "idx\tname", "poses.tsv:1", "header"},
    };
    run_edit_cases("poses.tsv", cases, sizeof cases / sizeof *cases, 4, 6);
    char *dir = tu_make_character(1, 6);
    expect_rejection(dir, SF_ERR_FORMAT, "poses.tsv", "at least 2 poses");
    tu_remove_dir(dir);
    /* Garbage instead of a mesh. */
    dir = tu_make_character(3, 6);
    tu_write_file(dir, "poses/01.obj", "this is not a mesh\n\x01\x02\x03");
    sf_character c;
    sf_error err = {0};
    assert_int_not_equal(sf_character_load(dir, &c, &err), SF_OK);
    assert_non_null(strstr(err.message, "01.obj"));
    tu_remove_dir(dir);
}

/* Contours for the synthetic character (brow_r FPs on vertices 30, 31, 32;
 * eye_r, closed, on 13, 19, 20, 14): line 2 brow_r, line 3 eye_r. */
static const char contours_tsv[] = "group\tclosed\tvertices\n"
                                   "brow_r\t0\t30 31 25 32\n"
                                   "eye_r\t1\t13 19 20 21 15 14\n";

/* A folder without contours.tsv still loads (the file is optional: strokes
 * then follow the FP polylines); with one, its chains are the groups'. */
static void test_contours_optional(void **state)
{
    (void)state;
    char *dir = tu_make_character(3, 8);
    sf_character c;
    sf_error err = {0};
    assert_int_equal(sf_character_load(dir, &c, &err), SF_OK);
    for (int g = 0; g < c.n_groups; g++) {
        assert_null(c.groups[g].contour);
        assert_int_equal(c.groups[g].contour_n, 0);
        assert_false(sf_contour_fp_positions(&c, g, (int[8]){0}));
    }
    sf_character copy;
    assert_int_equal(sf_character_copy_topology(&c, &copy, &err), SF_OK);
    assert_null(copy.groups[0].contour);
    sf_character_free(&copy);
    sf_character_free(&c);

    tu_write_file(dir, "contours.tsv", contours_tsv);
    assert_int_equal(sf_character_load(dir, &c, &err), SF_OK);
    assert_int_equal(c.groups[0].contour_n, 4);
    assert_memory_equal(c.groups[0].contour, ((int[]){30, 31, 25, 32}), sizeof(int) * 4);
    assert_int_equal(c.groups[1].contour_n, 6);
    assert_memory_equal(c.groups[1].contour, ((int[]){13, 19, 20, 21, 15, 14}), sizeof(int) * 6);
    assert_null(c.groups[2].contour); /* nose */
    int pos[4];
    assert_true(sf_contour_fp_positions(&c, 1, pos));
    assert_memory_equal(pos, ((int[]){0, 1, 2, 5}), sizeof pos);
    sf_character_free(&c);

    /* A sketchable group may go without a row: it keeps no contour. Blank
     * lines and runs of spaces are fine. */
    tu_write_file(dir, "contours.tsv", "group\tclosed\tvertices\n\neye_r\t1\t13  19 20 14 \n");
    assert_int_equal(sf_character_load(dir, &c, &err), SF_OK);
    assert_null(c.groups[0].contour);
    assert_int_equal(c.groups[1].contour_n, 4);
    sf_character_free(&c);
    /* A header alone: no contours. */
    tu_write_file(dir, "contours.tsv", "group\tclosed\tvertices\n");
    assert_int_equal(sf_character_load(dir, &c, &err), SF_OK);
    assert_null(c.groups[1].contour);
    sf_character_free(&c);
    tu_remove_dir(dir);
}

static void test_contour_rejections(void **state)
{
    (void)state;
    static const edit_case cases[] = {
        {"brow_r\t0", "brow_x\t0", "contours.tsv:2", "unknown group 'brow_x'"},
        {"eye_r\t1", "nose\t0\t2 3\neye_r\t1", "contours.tsv:3", "group 'nose' is not sketchable"},
        {"14\n", "14\nbrow_r\t0\t30 31 32\n", "contours.tsv:4", "group 'brow_r' listed twice (first on line 2)"},
        {"brow_r\t0", "brow_r\t2", "contours.tsv:2", "closed must be 0 or 1"},
        {"brow_r\t0", "brow_r\tyes", "contours.tsv:2", "closed must be 0 or 1"},
        {"eye_r\t1", "eye_r\t0", "contours.tsv:3", "closed is 0 but group 'eye_r' is a closed loop"},
        {"brow_r\t0", "brow_r\t1", "contours.tsv:2", "closed is 1 but group 'brow_r' is an open chain"},
        {"30 31 25 32", "30 31 36 32", "contours.tsv:2", "contour vertex 36 of group 'brow_r' is out of range (mesh has 36 vertices)"},
        {"30 31 25 32", "30 31 -1 32", "contours.tsv:2", "contour vertex '-1' is not a non-negative integer"},
        {"30 31 25 32", "30 31 2x5 32", "contours.tsv:2", "contour vertex '2x5' is not a non-negative integer"},
        {"30 31 25 32", "30", "contours.tsv:2", "group 'brow_r' has 1 vertices; it needs at least 2"},
        {"\t30 31 25 32", "\t", "contours.tsv:2", "group 'brow_r' has 0 vertices"},
        {"30 31 25 32", "24 30 31 32", "contours.tsv:2", "starts at vertex 24, not at its first FP's (4.6, vertex 30)"},
        {"30 31 25 32", "30 32 31", "contours.tsv:2", "does not pass FP 4.2 (vertex 32) after FP 4.4 (vertex 31)"},
        {"13 19 20 21 15 14", "13 20 19 14", "contours.tsv:3", "does not pass FP 3.12 (vertex 20) after FP 3.2 (vertex 19)"},
        {"13 19 20 21 15 14", "19 20 14 13", "contours.tsv:3", "starts at vertex 19, not at its first FP's (3.8, vertex 13)"},
        {"30 31 25 32", "30 31 31 25 32", "contours.tsv:2", "repeats vertex 31 (at 1 and 2 in the chain)"},
        {"15 14", "15 14 13", "contours.tsv:3", "ends at its first vertex 13"},
        {"25 32", "25 32\textra", "contours.tsv:2", "expected 3 fields, found 4"},
        {"\tvertices", "\tchain", "contours.tsv:1", "header must be the columns: group closed vertices"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof *cases; i++) {
        char *dir = tu_make_character(3, 8);
        tu_write_file(dir, "contours.tsv", contours_tsv);
        tu_replace_in_file(dir, "contours.tsv", cases[i].from, cases[i].to);
        expect_rejection(dir, SF_ERR_FORMAT, cases[i].needle1, cases[i].needle2);
        tu_remove_dir(dir);
    }
    char *dir = tu_make_character(3, 8);
    tu_write_file(dir, "contours.tsv", "");
    expect_rejection(dir, SF_ERR_FORMAT, "contours.tsv", "empty file");
    tu_remove_dir(dir);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_bundled_characters_load),
        cmocka_unit_test(test_synthetic_character_loads),
        cmocka_unit_test(test_missing_files),
        cmocka_unit_test(test_vertex_count_mismatch),
        cmocka_unit_test(test_connectivity_mismatch),
        cmocka_unit_test(test_bad_face_corners),
        cmocka_unit_test(test_non_finite_coordinates),
        cmocka_unit_test(test_feature_table_rejections),
        cmocka_unit_test(test_pose_table_rejections),
        cmocka_unit_test(test_contours_optional),
        cmocka_unit_test(test_contour_rejections),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
