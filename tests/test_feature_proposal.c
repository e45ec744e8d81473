/* Feature points proposed for a mesh of unknown topology
 * (feature_proposal.h): the second bundled face, its vertices shuffled (so
 * no topology matches) and moved, scaled and turned as another tool might
 * export it, or simplified to another mesh density, gets the first face's
 * FPs carried over; each lands within a few millimetres of where that
 * face's own artist put it. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <cmocka.h>
#include <meshoptimizer.h>

#include "character.h"
#include "feature_proposal.h"

#ifndef CHARACTERS_DIR
#error "CHARACTERS_DIR must point at the bundled characters"
#endif

static void load(const char *name, sf_character *c)
{
    char dir[1024];
    sf_error err = {0};
    snprintf(dir, sizeof dir, "%s/%s", CHARACTERS_DIR, name);
    assert_int_equal(sf_character_load(dir, c, &err), SF_OK);
}

/* c's neutral alone, its vertices renumbered by a fixed shuffle (perm[old] =
 * new), each moved by x -> s Ry(deg) x + t, without FPs. */
static void shuffled_neutral(const sf_character *c, double s, double deg, const double *t,
                             int *perm, sf_character *out)
{
    int n = c->n_vertices;
    memset(out, 0, sizeof *out);
    snprintf(out->name, sizeof out->name, "shuffled");
    out->n_vertices = n, out->n_faces = c->n_faces, out->n_poses = 1;
    for (int i = 0; i < n; i++)
        perm[i] = i;
    unsigned seed = 12345;
    for (int i = n - 1; i > 0; i--) {
        seed = seed * 1103515245u + 12345u;
        int j = (int)((seed >> 8) % (unsigned)(i + 1)), k = perm[i];
        perm[i] = perm[j], perm[j] = k;
    }
    out->poses = malloc(sizeof(double) * 3 * n);
    double a = deg * 3.14159265358979323846 / 180, ca = cos(a), sa = sin(a);
    for (int v = 0; v < n; v++) {
        const double *p = c->poses + 3 * v;
        double *q = out->poses + 3 * perm[v];
        q[0] = s * (ca * p[0] + sa * p[2]) + t[0];
        q[1] = s * p[1] + t[1];
        q[2] = s * (-sa * p[0] + ca * p[2]) + t[2];
    }
    int corners = c->face_start[c->n_faces];
    out->face_start = malloc(sizeof(int) * (c->n_faces + 1));
    out->face_vertices = malloc(sizeof(int) * corners);
    memcpy(out->face_start, c->face_start, sizeof(int) * (c->n_faces + 1));
    for (int k = 0; k < corners; k++)
        out->face_vertices[k] = perm[c->face_vertices[k]];
}

/* How far (cm, in the face's own scale) each proposed FP is from the one the
 * artist placed on target (whose vertex v is out's perm[v]). */
static void check_proposal(const char *ref_name, const char *target_name, double s, double deg,
                           double mean_cm, double max_cm)
{
    sf_character ref, target, t;
    load(ref_name, &ref);
    load(target_name, &target);
    int *perm = malloc(sizeof *perm * target.n_vertices);
    const double shift[3] = {3.0, -140.0, 2.5}; /* a head at standing height */
    shuffled_neutral(&target, s, deg, shift, perm, &t);
    assert_false(sf_character_same_topology(&ref, &t));
    sf_fp_proposal p;
    sf_error err = {0};
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    assert_int_equal(sf_features_propose(&ref, ref.poses, &t, &p, &err), SF_OK);
    clock_gettime(CLOCK_MONOTONIC, &t1);
    double ms = 1e3 * (double)(t1.tv_sec - t0.tv_sec) + 1e-6 * (double)(t1.tv_nsec - t0.tv_nsec);
    double sum = 0, worst = 0;
    int low = 0, contours = 0, sketchable = 0;
    for (int f = 0; f < t.n_features; f++) {
        const double *want = t.poses + 3 * perm[target.features[f].vertex];
        const double *got = t.poses + 3 * t.features[f].vertex;
        double d = sqrt((want[0] - got[0]) * (want[0] - got[0]) +
                        (want[1] - got[1]) * (want[1] - got[1]) +
                        (want[2] - got[2]) * (want[2] - got[2])) / s;
        sum += d;
        worst = fmax(worst, d);
        low += p.confidence[f] < 0.5;
        assert_true(p.confidence[f] >= 0 && p.confidence[f] <= 1);
        if (getenv("SF_TEST_VERBOSE"))
            printf("  %-16s %.3f cm  confidence %.2f\n", t.features[f].name, d, p.confidence[f]);
    }
    for (int g = 0; g < t.n_groups; g++)
        if (t.groups[g].sketchable) {
            char why[256];
            sketchable++;
            contours += t.groups[g].contour != NULL;
            if (t.groups[g].contour)
                assert_true(sf_contour_valid(&t, g, t.groups[g].contour, t.groups[g].contour_n,
                                             why, sizeof why));
        }
    printf("# %s -> %s (x%.2f, %.0f deg): FPs %.3f cm mean, %.3f cm worst; fit %.3f cm, "
           "scale %.3f; %d of %d below 0.5 confidence; %d contours; %.0f ms\n",
           ref_name, target_name, s, deg, sum / t.n_features, worst, p.fit_rms_cm, p.scale, low,
           t.n_features, contours, ms);
    assert_true(sum / t.n_features < mean_cm);
    assert_true(worst < max_cm);
    if (!strcmp(ref_name, target_name))
        assert_true(fabs(p.scale - s) < 0.01 * s); /* another face has its own size */
    assert_int_equal(contours, sketchable); /* every sketchable group has one */
    sf_fp_proposal_free(&p);
    free(perm);
    sf_character_free(&t);
    sf_character_free(&target);
    sf_character_free(&ref);
}

static void test_same_face_shuffled_comes_back_exactly(void **state)
{
    (void)state;
    check_proposal("ict-generic", "ict-generic", 1.0, 0, 0.01, 0.01);
}

static void test_another_face_shuffled_and_moved(void **state)
{
    (void)state;
    check_proposal("ict-generic", "ict-identity-b", 1.0, 0, 0.2, 0.8); /* 0.10, 0.36 measured */
}

static void test_another_face_scaled_and_turned(void **state)
{
    (void)state;
    check_proposal("ict-identity-b", "ict-generic", 1.15, 8, 0.2, 0.8); /* 0.12, 0.53 */
}

/* Another mesh density: the second face simplified by meshoptimizer to
 * 40 % of its triangles (vertices renumbered, the artist's FP vertices
 * mostly gone). Each proposed FP is measured against the artist's point
 * itself, beside the best any vertex left could do. */
static void test_a_simplified_mesh(void **state)
{
    (void)state;
    sf_character ref, target;
    load("ict-generic", &ref);
    load("ict-identity-b", &target);
    size_t n_idx = 0;
    for (int f = 0; f < target.n_faces; f++)
        n_idx += 3 * (size_t)(target.face_start[f + 1] - target.face_start[f] - 2);
    unsigned *idx = malloc(sizeof *idx * n_idx), *kept = malloc(sizeof *kept * n_idx);
    size_t k = 0;
    for (int f = 0; f < target.n_faces; f++)
        for (int j = target.face_start[f] + 1; j + 1 < target.face_start[f + 1]; j++) {
            idx[k++] = (unsigned)target.face_vertices[target.face_start[f]];
            idx[k++] = (unsigned)target.face_vertices[j];
            idx[k++] = (unsigned)target.face_vertices[j + 1];
        }
    int nv = target.n_vertices;
    float *pos = malloc(sizeof *pos * 3 * (size_t)nv);
    for (int i = 0; i < 3 * nv; i++)
        pos[i] = (float)target.poses[i];
    size_t n_kept = meshopt_simplify(kept, idx, n_idx, pos, (size_t)nv, 12,
                                     (size_t)(0.4 * (double)n_idx) / 3 * 3, 0.01f, 0, NULL);
    int *remap = malloc(sizeof *remap * (size_t)nv), m = 0;
    for (int i = 0; i < nv; i++)
        remap[i] = -1;
    for (size_t i = 0; i < n_kept; i++)
        if (remap[kept[i]] < 0)
            remap[kept[i]] = m++;
    sf_character t;
    memset(&t, 0, sizeof t);
    snprintf(t.name, sizeof t.name, "simplified");
    t.n_vertices = m, t.n_faces = (int)(n_kept / 3), t.n_poses = 1;
    t.poses = malloc(sizeof(double) * 3 * (size_t)m);
    for (int i = 0; i < nv; i++)
        if (remap[i] >= 0)
            memcpy(t.poses + 3 * remap[i], target.poses + 3 * i, sizeof(double) * 3);
    t.face_start = malloc(sizeof(int) * ((size_t)t.n_faces + 1));
    t.face_vertices = malloc(sizeof(int) * n_kept);
    for (int f = 0; f <= t.n_faces; f++)
        t.face_start[f] = 3 * f;
    for (size_t i = 0; i < n_kept; i++)
        t.face_vertices[i] = remap[kept[i]];
    sf_fp_proposal p;
    sf_error err = {0};
    assert_int_equal(sf_features_propose(&ref, ref.poses, &t, &p, &err), SF_OK);
    double sum = 0, worst = 0, floor_sum = 0;
    for (int f = 0; f < t.n_features; f++) {
        const double *want = target.poses + 3 * target.features[f].vertex;
        const double *got = t.poses + 3 * t.features[f].vertex;
        double d = sqrt((want[0] - got[0]) * (want[0] - got[0]) + (want[1] - got[1]) * (want[1] - got[1]) +
                        (want[2] - got[2]) * (want[2] - got[2]));
        double best = INFINITY;
        for (int v = 0; v < m; v++) {
            const double *q = t.poses + 3 * v;
            best = fmin(best, sqrt((want[0] - q[0]) * (want[0] - q[0]) +
                                   (want[1] - q[1]) * (want[1] - q[1]) +
                                   (want[2] - q[2]) * (want[2] - q[2])));
        }
        sum += d, floor_sum += best, worst = fmax(worst, d);
    }
    printf("# ict-generic -> ict-identity-b simplified to %d vertices, %d triangles: FPs %.3f cm "
           "mean (the nearest vertex left: %.3f), %.3f cm worst; fit %.3f cm\n",
           m, t.n_faces, sum / t.n_features, floor_sum / t.n_features, worst, p.fit_rms_cm);
    assert_true(sum / t.n_features < 0.3);
    assert_true(worst < 1.0);
    sf_fp_proposal_free(&p);
    sf_character_free(&t);
    free(idx), free(kept), free(pos), free(remap);
    sf_character_free(&target);
    sf_character_free(&ref);
}

/* Of several references the one whose face fits wins: the first face,
 * shuffled, offered the second face then itself, comes back exactly. */
static void test_the_best_fitting_reference_wins(void **state)
{
    (void)state;
    sf_character a, b, t;
    load("ict-identity-b", &a);
    load("ict-generic", &b);
    int *perm = malloc(sizeof *perm * b.n_vertices);
    const double shift[3] = {0, 0, 0};
    shuffled_neutral(&b, 1.0, 0, shift, perm, &t);
    const sf_character *refs[2] = {&a, &b};
    const double *neutrals[2] = {a.poses, b.poses};
    sf_fp_proposal p;
    sf_error err = {0};
    int chosen = -1;
    assert_int_equal(sf_features_propose_best(refs, neutrals, 2, &t, &p, &chosen, &err), SF_OK);
    assert_int_equal(chosen, 1);
    for (int f = 0; f < t.n_features; f++)
        assert_int_equal(t.features[f].vertex, perm[b.features[f].vertex]);
    sf_fp_proposal_free(&p);
    sf_character_free(&t);
    free(perm);
    sf_character_free(&a);
    sf_character_free(&b);
}

static void test_derived_contours_on_a_bundled_face(void **state)
{
    (void)state;
    sf_character c;
    sf_error err = {0};
    load("ict-generic", &c);
    assert_int_equal(sf_features_derive_contours(&c, &err), SF_OK);
    for (int g = 0; g < c.n_groups; g++) {
        if (!c.groups[g].sketchable) {
            assert_null(c.groups[g].contour);
            continue;
        }
        assert_non_null(c.groups[g].contour);
        assert_true(sf_contour_valid(&c, g, c.groups[g].contour, c.groups[g].contour_n, NULL, 0));
    }
    sf_character_free(&c);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_same_face_shuffled_comes_back_exactly),
        cmocka_unit_test(test_another_face_shuffled_and_moved),
        cmocka_unit_test(test_another_face_scaled_and_turned),
        cmocka_unit_test(test_a_simplified_mesh),
        cmocka_unit_test(test_the_best_fitting_reference_wins),
        cmocka_unit_test(test_derived_contours_on_a_bundled_face),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
