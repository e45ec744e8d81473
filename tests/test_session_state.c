/* A shared session's state (server/sessions/session_state.h): the empty
 * state, strokes accumulating in one view and becoming fixed FPs in
 * another, the request built from a state, keyframes (sorted, unique
 * times, stable ids), copies as undo steps, and the blob: round trips byte
 * for byte, each undo step's blob its own, and every truncated, extended,
 * mis-sized, non-finite or garbage blob refused; the next step of a keep or
 * an infer edit, clear, and version-1 blobs and blobs of another region
 * coefficient count read. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "session_state.h"

#define NF 4 /* features of the test states */
#define F3 (3 * NF)
#define NZ 6 /* region coefficients per pose */

static const double neutral[F3] = {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11};

static sf_view view_named(const char *name)
{
    sf_view v;
    assert_int_equal(sf_view_named(name, &v, NULL), SF_OK);
    return v;
}

static void assert_states_equal(const sf_session_state *a, const sf_session_state *b)
{
    assert_int_equal(a->n_fp3, b->n_fp3);
    assert_memory_equal(a->view.right, b->view.right, sizeof a->view.right);
    assert_memory_equal(a->view.up, b->view.up, sizeof a->view.up);
    for (int j = 0; j < 3; j++)
        assert_float_equal(a->view.toward[j], b->view.toward[j], 1e-12);
    assert_int_equal(a->n_strokes, b->n_strokes);
    if (a->n_strokes)
        assert_memory_equal(a->stroke_n, b->stroke_n, sizeof *a->stroke_n * (size_t)a->n_strokes);
    assert_int_equal(a->n_points, b->n_points);
    if (a->n_points)
        assert_memory_equal(a->points, b->points, sizeof *a->points * 2 * (size_t)a->n_points);
    assert_memory_equal(a->fixed_mask, b->fixed_mask, (size_t)a->n_fp3 / 3);
    assert_memory_equal(a->fixed, b->fixed, sizeof *a->fixed * (size_t)a->n_fp3);
    assert_memory_equal(a->fps, b->fps, sizeof *a->fps * (size_t)a->n_fp3);
    assert_int_equal(a->component, b->component);
    assert_int_equal(a->n_keys, b->n_keys);
    for (int k = 0; k < a->n_keys; k++) {
        assert_int_equal(a->keys[k].id, b->keys[k].id);
        assert_memory_equal(&a->keys[k].time, &b->keys[k].time, sizeof a->keys[k].time);
        assert_memory_equal(a->keys[k].fps, b->keys[k].fps, sizeof(double) * (size_t)a->n_fp3);
    }
    assert_int_equal(a->next_key_id, b->next_key_id);
    assert_int_equal(a->rest, b->rest);
    assert_int_equal(a->n_coeffs, b->n_coeffs);
    assert_memory_equal(a->pinned, b->pinned, (size_t)a->n_fp3 / 3);
    for (int k = 0; k < a->n_strokes; k++) {
        assert_int_equal(a->labels[k].group, b->labels[k].group);
        assert_int_equal(a->labels[k].first, b->labels[k].first);
        assert_int_equal(a->labels[k].last, b->labels[k].last);
    }
    size_t z = sizeof(double) * (size_t)a->n_coeffs, fp = sizeof(double) * (size_t)a->n_fp3;
    assert_memory_equal(a->base_coeffs, b->base_coeffs, z);
    assert_memory_equal(a->origin, b->origin, fp);
    assert_memory_equal(a->coeffs, b->coeffs, z);
    for (int k = 0; k < a->n_keys; k++) {
        assert_memory_equal(a->keys[k].origin, b->keys[k].origin, fp);
        assert_memory_equal(a->keys[k].coeffs, b->keys[k].coeffs, z);
        assert_int_equal(a->keys[k].timing.interp, b->keys[k].timing.interp);
        assert_int_equal(a->keys[k].timing.ease, b->keys[k].timing.ease);
    }
    assert_memory_equal(a->pins, b->pins, (size_t)a->n_fp3 / 3);
    assert_memory_equal(a->dragged_mask, b->dragged_mask, (size_t)a->n_fp3 / 3);
    for (int f = 0; f < a->n_fp3 / 3; f++)
        if (a->dragged_mask[f])
            assert_memory_equal(a->dragged_uv + 2 * f, b->dragged_uv + 2 * f, 2 * sizeof(double));
    assert_int_equal(a->n_drawn, b->n_drawn);
    for (int k = 0; k < a->n_drawn; k++) {
        assert_memory_equal(a->drawn[k].right, b->drawn[k].right, sizeof a->drawn[k].right);
        assert_memory_equal(a->drawn[k].up, b->drawn[k].up, sizeof a->drawn[k].up);
        assert_int_equal(a->drawn[k].group, b->drawn[k].group);
        assert_int_equal(a->drawn[k].n, b->drawn[k].n);
        assert_memory_equal(a->drawn[k].uv, b->drawn[k].uv, sizeof(double) * 2 * (size_t)a->drawn[k].n);
    }
    assert_int_equal(a->n_poses, b->n_poses);
    for (int k = 0; k < a->n_poses; k++) {
        assert_string_equal(a->poses[k].name, b->poses[k].name);
        assert_string_equal(a->poses[k].saved_by, b->poses[k].saved_by);
        assert_memory_equal(&a->poses[k].time, &b->poses[k].time, sizeof(double));
        assert_memory_equal(a->poses[k].fps, b->poses[k].fps, fp);
        assert_memory_equal(a->poses[k].origin, b->poses[k].origin, fp);
        assert_memory_equal(a->poses[k].coeffs, b->poses[k].coeffs, z);
    }
}

/* Encode s, decode the blob (from an exactly sized copy), check the two
 * alike and the blob re-encoded byte for byte. Returns the blob. */
static sfp_buf round_trip(const sf_session_state *s)
{
    sfp_buf b = {0};
    sf_session_state_encode(s, &b);
    assert_false(b.failed);
    unsigned char *copy = malloc(b.len);
    memcpy(copy, b.data, b.len);
    sf_session_state *d = sf_session_state_decode(copy, b.len, s->n_fp3, s->n_coeffs);
    free(copy);
    assert_non_null(d);
    assert_states_equal(s, d);
    sfp_buf again = {0};
    sf_session_state_encode(d, &again);
    assert_int_equal(again.len, b.len);
    assert_memory_equal(again.data, b.data, b.len);
    sfp_buf_free(&again);
    sf_session_state_free(d);
    return b;
}

/* Strokes of n_strokes strokes, stroke k having 2 + k points. */
static int make_strokes(int n_strokes, double base, sf_stroke *st, double *uv)
{
    int at = 0;
    for (int k = 0; k < n_strokes; k++) {
        st[k].n = 2 + k;
        st[k].uv = uv + 2 * at;
        for (int i = 0; i < st[k].n; i++, at++) {
            uv[2 * at] = base + k + 0.25 * i;
            uv[2 * at + 1] = -base - 0.5 * i;
        }
    }
    return at;
}

/* A state with everything: strokes, fixed FPs, a result and keyframes. */
static sf_session_state *full_state(void)
{
    sf_session_state *s = sf_session_state_new(NF, neutral, NZ);
    assert_non_null(s);
    sf_view front = view_named("front"), left = view_named("left");
    sf_stroke st[3];
    double uv[2 * 16];
    make_strokes(2, 1.0, st, uv);
    assert_int_equal(sf_session_state_add_strokes(s, &front, 2, st, NULL, NULL), 0);
    for (int j = 0; j < F3; j++)
        s->fps[j] = 0.5 * j - 1.0 / 3.0;
    /* Strokes in another view: what the front strokes placed is fixed. */
    sf_placed_fp placed[2] = {{.feature = 1}, {.feature = 3}};
    sf_stroke_labels labels[2] = {{.n_placed = 1, .placed = &placed[0]},
                                  {.n_placed = 1, .placed = &placed[1]}};
    sf_pose_result res = {.n_strokes = 2, .labels = labels};
    make_strokes(3, -2.0, st, uv);
    const sf_reading forced[3] = {{.group = -1}, {.group = 2, .first = 1, .last = 3}, {.group = -1}};
    assert_int_equal(sf_session_state_add_strokes(s, &left, 3, st, forced, &res), 0);
    s->component = 2;
    s->pinned[2] = 1;
    for (int i = 0; i < NZ; i++) {
        s->base_coeffs[i] = 0.125 * i;
        s->coeffs[i] = -0.5 * i + 1.0 / 7.0;
    }
    for (int j = 0; j < F3; j++)
        s->origin[j] = 0.25 * j + 1.0 / 9.0;
    int64_t id;
    assert_int_equal(sf_session_state_add_keyframe(s, 1.5, -1, &id), 0);
    s->fps[0] = -7.25;
    assert_int_equal(sf_session_state_add_keyframe(s, 0.25, -1, &id), 0);
    assert_int_equal(sf_session_state_time_keyframe(s, id, (sf_key_timing){SF_INTERP_HOLD, SF_EASE_OUT}), 0);
    assert_int_equal(sf_session_state_time_keyframe(s, 99, (sf_key_timing){0}), -1);
    assert_int_equal(sf_session_state_time_keyframe(s, id, (sf_key_timing){7, 0}), -1);
    s->pins[3] = 1;
    s->dragged_mask[0] = 1;
    s->dragged_uv[0] = 0.5, s->dragged_uv[1] = -1.0 / 3.0;
    assert_int_equal(sf_session_state_save_pose(s, "smile", "ann", 1234.5), 0);
    return s;
}

static void test_new_state(void **state)
{
    (void)state;
    sf_session_state *s = sf_session_state_new(NF, neutral, NZ);
    assert_non_null(s);
    assert_int_equal(s->n_fp3, F3);
    assert_memory_equal(s->fps, neutral, sizeof neutral);
    sf_view front = view_named("front");
    assert_memory_equal(s->view.right, front.right, sizeof front.right);
    assert_memory_equal(s->view.up, front.up, sizeof front.up);
    assert_int_equal(s->n_strokes, 0);
    assert_int_equal(s->n_points, 0);
    for (int f = 0; f < NF; f++)
        assert_int_equal(s->fixed_mask[f], 0);
    assert_int_equal(s->component, -1);
    assert_int_equal(s->n_keys, 0);
    assert_int_equal(s->next_key_id, 1);
    /* Nothing to pose from: the request is neutral. */
    sf_stroke st[SF_MAX_STROKES];
    sf_fixed_fp fx[NF];
    sf_dragged_fp dr[NF];
    sf_pose_request req;
    sf_session_state_request(s, SF_METHOD_DEFAULT, st, fx, dr, &req);
    assert_int_equal(req.n_strokes + req.n_fixed, 0);
    sf_session_state_free(s);
    sf_session_state_free(NULL);
}

static void test_strokes_accumulate_in_one_view(void **state)
{
    (void)state;
    sf_session_state *s = sf_session_state_new(NF, neutral, NZ);
    sf_view front = view_named("front");
    sf_stroke st[3];
    double uv[2 * 16];
    int n1 = make_strokes(2, 1.0, st, uv);
    assert_int_equal(sf_session_state_add_strokes(s, &front, 2, st, NULL, NULL), 0);
    double first[2 * 16];
    memcpy(first, uv, sizeof first);
    int n2 = make_strokes(3, 4.0, st, uv);
    assert_int_equal(sf_session_state_add_strokes(s, &front, 3, st, NULL, NULL), 0);
    assert_int_equal(s->n_strokes, 5);
    assert_int_equal(s->n_points, n1 + n2);
    assert_memory_equal(s->points, first, sizeof(double) * 2 * (size_t)n1);
    assert_memory_equal(s->points + 2 * n1, uv, sizeof(double) * 2 * (size_t)n2);
    /* The request hands the strokes back as they came, pointing into s. */
    sf_stroke req_st[SF_MAX_STROKES];
    sf_fixed_fp fx[NF];
    sf_dragged_fp dr[NF];
    sf_pose_request req;
    sf_session_state_request(s, SF_METHOD_PAPER, req_st, fx, dr, &req);
    assert_int_equal(req.method, SF_METHOD_PAPER);
    assert_int_equal(req.n_strokes, 5);
    assert_int_equal(req.n_fixed, 0);
    const int want_n[5] = {2, 3, 2, 3, 4};
    int at = 0;
    for (int k = 0; k < 5; k++) {
        assert_int_equal(req.strokes[k].n, want_n[k]);
        assert_ptr_equal(req.strokes[k].uv, s->points + 2 * at);
        at += want_n[k];
    }
    assert_memory_equal(req.view.right, front.right, sizeof front.right);
    sf_session_state_free(s);
}

static void test_another_view_fixes_what_was_placed(void **state)
{
    (void)state;
    sf_session_state *s = sf_session_state_new(NF, neutral, NZ);
    sf_view front = view_named("front"), left = view_named("left"), top = view_named("top");
    sf_stroke st[3];
    double uv[2 * 16];
    make_strokes(2, 1.0, st, uv);
    assert_int_equal(sf_session_state_add_strokes(s, &front, 2, st, NULL, NULL), 0);
    for (int j = 0; j < F3; j++)
        s->fps[j] = 100.0 + j;
    sf_placed_fp placed[3] = {{.feature = 1}, {.feature = 3}, {.feature = 1}};
    sf_stroke_labels labels[2] = {{.n_placed = 2, .placed = placed},
                                  {.n_placed = 1, .placed = placed + 2}};
    sf_pose_result res = {.n_strokes = 2, .labels = labels};
    int n = make_strokes(1, 3.0, st, uv);
    assert_int_equal(sf_session_state_add_strokes(s, &left, 1, st, NULL, &res), 0);
    /* The old view's strokes are gone, the new one's kept. */
    assert_int_equal(s->n_strokes, 1);
    assert_int_equal(s->n_points, n);
    assert_memory_equal(s->view.right, left.right, sizeof left.right);
    const unsigned char want_mask[NF] = {0, 1, 0, 1};
    assert_memory_equal(s->fixed_mask, want_mask, NF);
    assert_memory_equal(s->fixed + 3, s->fps + 3, 3 * sizeof(double));
    assert_memory_equal(s->fixed + 9, s->fps + 9, 3 * sizeof(double));
    sf_stroke req_st[SF_MAX_STROKES];
    sf_fixed_fp fx[NF];
    sf_dragged_fp dr[NF];
    sf_pose_request req;
    sf_session_state_request(s, SF_METHOD_DEFAULT, req_st, fx, dr, &req);
    assert_int_equal(req.n_strokes, 1);
    assert_int_equal(req.n_fixed, 2);
    assert_int_equal(req.fixed[0].feature, 1);
    assert_int_equal(req.fixed[1].feature, 3);
    assert_float_equal(req.fixed[1].xyz[2], 111.0, 0);
    /* A view change without a result fixes nothing more. */
    make_strokes(1, 0.0, st, uv);
    assert_int_equal(sf_session_state_add_strokes(s, &top, 1, st, NULL, NULL), 0);
    assert_int_equal(s->n_strokes, 1);
    assert_memory_equal(s->fixed_mask, want_mask, NF);
    sf_session_state_free(s);
}

static void test_stroke_limit(void **state)
{
    (void)state;
    sf_session_state *s = sf_session_state_new(NF, neutral, NZ);
    sf_view front = view_named("front");
    double uv[4] = {0, 0, 1, 1};
    sf_stroke one = {2, uv};
    sf_stroke many[SF_MAX_STROKES + 1];
    for (int k = 0; k <= SF_MAX_STROKES; k++)
        many[k] = one;
    /* Too many at once, then up to the limit one by one. */
    assert_int_equal(sf_session_state_add_strokes(s, &front, SF_MAX_STROKES + 1, many, NULL, NULL), -1);
    for (int k = 0; k < SF_MAX_STROKES; k++)
        assert_int_equal(sf_session_state_add_strokes(s, &front, 1, &one, NULL, NULL), 0);
    assert_int_equal(sf_session_state_add_strokes(s, &front, 1, &one, NULL, NULL), -1);
    assert_int_equal(s->n_strokes, SF_MAX_STROKES);
    sfp_buf b = round_trip(s);
    sfp_buf_free(&b);
    sf_session_state_free(s);
}

static void test_keyframes(void **state)
{
    (void)state;
    sf_session_state *s = sf_session_state_new(NF, neutral, NZ);
    int64_t a, b, c, d;
    assert_int_equal(sf_session_state_add_keyframe(s, 1.0, -1, &a), 0);
    s->fps[0] = 42;
    assert_int_equal(sf_session_state_add_keyframe(s, 0.5, -1, &b), 0);
    assert_int_equal(sf_session_state_add_keyframe(s, 2.0, -1, &c), 0);
    assert_int_equal(a, 1);
    assert_int_equal(b, 2);
    assert_int_equal(c, 3);
    /* Sorted by time; each holds the FPs of its moment. */
    assert_int_equal(s->n_keys, 3);
    const int64_t order[3] = {2, 1, 3};
    for (int k = 0; k < 3; k++)
        assert_int_equal(s->keys[k].id, order[k]);
    assert_float_equal(s->keys[0].fps[0], 42, 0);
    assert_float_equal(s->keys[1].fps[0], 0, 0);
    s->fps[0] = -1;
    assert_float_equal(s->keys[0].fps[0], 42, 0);
    /* One keyframe per moment (within a microsecond). */
    assert_int_equal(sf_session_state_add_keyframe(s, 1.0, -1, &d), -1);
    assert_int_equal(sf_session_state_add_keyframe(s, 1.0 + 1e-7, -1, &d), -1);
    assert_int_equal(sf_session_state_move_keyframe(s, a, 0.5), -1);
    assert_int_equal(sf_session_state_move_keyframe(s, a, 2.0 - 1e-7), -1);
    /* A key may move onto its own time; moving re-sorts. */
    assert_int_equal(sf_session_state_move_keyframe(s, a, 1.0), 0);
    assert_int_equal(sf_session_state_move_keyframe(s, a, 3.0), 0);
    assert_int_equal(s->keys[2].id, a);
    assert_int_equal(s->keys[1].id, c);
    assert_int_equal(sf_session_state_move_keyframe(s, 99, 4.0), -1);
    /* Deleting frees the time; ids are never reused. */
    assert_int_equal(sf_session_state_delete_keyframe(s, c), 0);
    assert_int_equal(sf_session_state_delete_keyframe(s, c), -1);
    assert_int_equal(sf_session_state_delete_keyframe(s, 0), -1);
    assert_int_equal(s->n_keys, 2);
    assert_int_equal(sf_session_state_add_keyframe(s, 2.0, -1, &d), 0);
    assert_int_equal(d, 4);
    assert_int_equal(s->next_key_id, 5);
    sfp_buf blob = round_trip(s);
    sfp_buf_free(&blob);
    sf_session_state_free(s);
}

static void test_keyframe_limit(void **state)
{
    (void)state;
    sf_session_state *s = sf_session_state_new(NF, neutral, NZ);
    int64_t id;
    for (int k = 0; k < SF_SESSION_MAX_KEYFRAMES; k++)
        assert_int_equal(sf_session_state_add_keyframe(s, 0.1 * k, -1, &id), 0);
    assert_int_equal(sf_session_state_add_keyframe(s, 1000.0, -1, &id), -1);
    assert_int_equal(s->n_keys, SF_SESSION_MAX_KEYFRAMES);
    for (int k = 1; k < s->n_keys; k++)
        assert_true(s->keys[k - 1].time < s->keys[k].time);
    sfp_buf blob = round_trip(s);
    sfp_buf_free(&blob);
    sf_session_state_free(s);
}

static void test_round_trips(void **state)
{
    (void)state;
    sf_session_state *s = sf_session_state_new(NF, neutral, NZ);
    sfp_buf b = round_trip(s);
    /* The empty state's size: header, view, counts, mask and two FP arrays;
     * version 2's rest, coefficient count, pins, origin and two sets of
     * coefficients. */
    assert_int_equal(b.len, 4 + 4 + 48 + 4 + NF + 8 * F3 * 2 + 4 + 4 + 8 +
                                4 + 4 + NF + 8 * F3 + 2 * 8 * NZ + 2 * NF + 4 + 4);
    sfp_buf_free(&b);
    sf_session_state_free(s);
    s = full_state();
    b = round_trip(s);
    sfp_buf_free(&b);
    /* An arbitrary view (axes given, not named). */
    const double right[3] = {0.6, 0, -0.8}, up[3] = {0, 1, 0};
    assert_int_equal(sf_view_from_axes(right, up, &s->view, NULL), SF_OK);
    s->component = -1;
    b = round_trip(s);
    sfp_buf_free(&b);
    sf_session_state_free(s);
}

/* Undo steps: each edit copies the state; every step's blob decodes to that
 * step, whatever came after, and copies share nothing. */
static void test_undo_steps(void **state)
{
    (void)state;
    sf_session_state *steps[4];
    sfp_buf blobs[4];
    steps[0] = sf_session_state_new(NF, neutral, NZ);
    sf_view front = view_named("front");
    sf_stroke st[3];
    double uv[2 * 16];
    make_strokes(2, 1.0, st, uv);
    steps[1] = sf_session_state_copy(steps[0]);
    assert_int_equal(sf_session_state_add_strokes(steps[1], &front, 2, st, NULL, NULL), 0);
    steps[1]->fps[4] = 9.5;
    steps[2] = sf_session_state_copy(steps[1]);
    int64_t id;
    assert_int_equal(sf_session_state_add_keyframe(steps[2], 0.75, -1, &id), 0);
    steps[3] = sf_session_state_copy(steps[2]);
    make_strokes(1, 7.0, st, uv);
    assert_int_equal(sf_session_state_add_strokes(steps[3], &front, 1, st, NULL, NULL), 0);
    steps[3]->keys[0].fps[0] = -3;
    for (int i = 0; i < 4; i++)
        blobs[i] = round_trip(steps[i]);
    /* Later steps did not change earlier ones. */
    assert_int_equal(steps[0]->n_strokes, 0);
    assert_int_equal(steps[1]->n_strokes, 2);
    assert_int_equal(steps[1]->n_keys, 0);
    assert_int_equal(steps[2]->n_strokes, 2);
    assert_float_equal(steps[2]->keys[0].fps[0], 0, 0);
    assert_int_equal(steps[3]->n_strokes, 3);
    for (int i = 0; i + 1 < 4; i++)
        assert_false(blobs[i].len == blobs[i + 1].len &&
                     memcmp(blobs[i].data, blobs[i + 1].data, blobs[i].len) == 0);
    /* Freeing a step leaves the others whole (ASan sees any sharing). */
    sf_session_state_free(steps[1]);
    sf_session_state_free(steps[2]);
    const int want_strokes[4] = {0, 2, 2, 3}, want_keys[4] = {0, 0, 1, 1};
    for (int i = 0; i < 4; i++) {
        sf_session_state *d = sf_session_state_decode(blobs[i].data, blobs[i].len, F3, NZ);
        assert_non_null(d);
        if (i == 0 || i == 3)
            assert_states_equal(d, steps[i]);
        assert_int_equal(d->n_strokes, want_strokes[i]);
        assert_int_equal(d->n_keys, want_keys[i]);
        sf_session_state_free(d);
    }
    /* A copy of a copy of the full state. */
    sf_session_state *f = full_state(), *g = sf_session_state_copy(f), *h = sf_session_state_copy(g);
    sf_session_state_free(g);
    assert_states_equal(f, h);
    sf_session_state_free(f);
    sf_session_state_free(h);
    sf_session_state_free(steps[0]);
    sf_session_state_free(steps[3]);
    for (int i = 0; i < 4; i++)
        sfp_buf_free(&blobs[i]);
}

/* Decode len bytes from an exactly sized copy (ASan sees any over-read). */
static sf_session_state *decode_copy(const void *data, size_t len, int n_fp3)
{
    unsigned char *copy = calloc(len ? len : 1, 1);
    if (len)
        memcpy(copy, data, len);
    sf_session_state *s = sf_session_state_decode(copy, len, n_fp3, NZ);
    free(copy);
    return s;
}

static void put_u32_at(sfp_buf *b, size_t at, uint32_t v)
{
    for (int i = 0; i < 4; i++)
        b->data[at + i] = (unsigned char)(v >> 8 * i);
}

static void put_f64_at(sfp_buf *b, size_t at, double v)
{
    uint64_t u;
    memcpy(&u, &v, 8);
    for (int i = 0; i < 8; i++)
        b->data[at + i] = (unsigned char)(u >> 8 * i);
}

/* full_state()'s blob with one edit made by edit(b), which must be refused. */
static void expect_refused_after(void (*edit)(sfp_buf *b, const sf_session_state *s),
                                 const char *what)
{
    sf_session_state *s = full_state();
    sfp_buf b = {0};
    sf_session_state_encode(s, &b);
    edit(&b, s);
    sf_session_state *d = decode_copy(b.data, b.len, F3);
    if (d)
        fail_msg("a blob with %s was decoded", what);
    sf_session_state_free(s);
    sfp_buf_free(&b);
}

/* Offsets in full_state()'s blob. */
#define AT_VIEW 8
#define AT_NS 56
static size_t at_points(const sf_session_state *s) { return AT_NS + 4 + 4 * (size_t)s->n_strokes; }
static size_t at_mask(const sf_session_state *s) { return at_points(s) + 16 * (size_t)s->n_points; }
static size_t at_fixed(const sf_session_state *s) { return at_mask(s) + NF; }
static size_t at_fps(const sf_session_state *s) { return at_fixed(s) + 8 * F3; }
static size_t at_nk(const sf_session_state *s) { return at_fps(s) + 8 * F3 + 4; }
static size_t at_key_time(const sf_session_state *s, int k)
{
    return at_nk(s) + 4 + (size_t)k * 8 * (F3 + 2) + 8;
}

static void bad_version(sfp_buf *b, const sf_session_state *s) { (void)s, put_u32_at(b, 0, 3); }
static void zero_version(sfp_buf *b, const sf_session_state *s) { (void)s, put_u32_at(b, 0, 0); }
static void other_size(sfp_buf *b, const sf_session_state *s) { (void)s, put_u32_at(b, 4, F3 + 3); }
static void nan_view(sfp_buf *b, const sf_session_state *s) { (void)s, put_f64_at(b, AT_VIEW, NAN); }
static void inf_view(sfp_buf *b, const sf_session_state *s)
{
    (void)s, put_f64_at(b, AT_VIEW + 24, INFINITY);
}
static void parallel_axes(sfp_buf *b, const sf_session_state *s)
{
    for (int j = 0; j < 3; j++)
        put_f64_at(b, AT_VIEW + 24 + 8 * (size_t)j, s->view.right[j]);
}
static void long_axis(sfp_buf *b, const sf_session_state *s)
{
    for (int j = 0; j < 3; j++)
        put_f64_at(b, AT_VIEW + 8 * (size_t)j, 2 * s->view.right[j]);
}
static void too_many_strokes(sfp_buf *b, const sf_session_state *s)
{
    (void)s, put_u32_at(b, AT_NS, SF_MAX_STROKES + 1);
}
static void huge_stroke_count(sfp_buf *b, const sf_session_state *s)
{
    (void)s, put_u32_at(b, AT_NS, 0xffffffffu);
}
static void negative_points(sfp_buf *b, const sf_session_state *s)
{
    (void)s, put_u32_at(b, AT_NS + 4, 0xffffffffu);
}
static void too_many_points(sfp_buf *b, const sf_session_state *s)
{
    (void)s, put_u32_at(b, AT_NS + 4, SF_STROKE_MAX_POINTS + 1);
}
static void more_points_than_bytes(sfp_buf *b, const sf_session_state *s)
{
    (void)s, put_u32_at(b, AT_NS + 4, SF_STROKE_MAX_POINTS);
}
static void one_point_more(sfp_buf *b, const sf_session_state *s)
{
    (void)s, put_u32_at(b, AT_NS + 4, (uint32_t)s->stroke_n[0] + 1);
}
static void nan_point(sfp_buf *b, const sf_session_state *s) { put_f64_at(b, at_points(s) + 8, NAN); }
static void inf_fixed(sfp_buf *b, const sf_session_state *s) { put_f64_at(b, at_fixed(s), -INFINITY); }
static void nan_fp(sfp_buf *b, const sf_session_state *s) { put_f64_at(b, at_fps(s) + 8 * 11, NAN); }
static void too_many_keys(sfp_buf *b, const sf_session_state *s)
{
    put_u32_at(b, at_nk(s), SF_SESSION_MAX_KEYFRAMES + 1);
}
static void more_keys_than_bytes(sfp_buf *b, const sf_session_state *s)
{
    put_u32_at(b, at_nk(s), SF_SESSION_MAX_KEYFRAMES);
}
static void nan_key_time(sfp_buf *b, const sf_session_state *s)
{
    put_f64_at(b, at_key_time(s, 1), NAN);
}
static void nan_key_fp(sfp_buf *b, const sf_session_state *s)
{
    put_f64_at(b, at_key_time(s, 0) + 8 * 5, NAN);
}
static void nan_key_id(sfp_buf *b, const sf_session_state *s)
{
    put_f64_at(b, at_key_time(s, 0) - 8, NAN);
}
static void huge_key_id(sfp_buf *b, const sf_session_state *s)
{
    put_f64_at(b, at_key_time(s, 1) - 8, 0x1p65);
}
static size_t at_v2(const sf_session_state *s);
static void nan_next_id(sfp_buf *b, const sf_session_state *s)
{
    put_f64_at(b, at_v2(s) - 8, NAN);
}
static void huge_next_id(sfp_buf *b, const sf_session_state *s)
{
    put_f64_at(b, at_v2(s) - 8, -1e300);
}
static void trailing_byte(sfp_buf *b, const sf_session_state *s) { (void)s, sfp_put_u8(b, 0); }
/* Version 2's section: after the keyframes and the next id. */
static size_t at_v2(const sf_session_state *s)
{
    return at_nk(s) + 4 + (size_t)s->n_keys * 8 * (F3 + 2) + 8;
}
static size_t at_coeffs(const sf_session_state *s)
{
    return at_v2(s) + 8 + NF + 12 * (size_t)s->n_strokes;
}
static void bad_rest(sfp_buf *b, const sf_session_state *s) { put_u32_at(b, at_v2(s), 7); }
static void bad_pin(sfp_buf *b, const sf_session_state *s) { b->data[at_v2(s) + 8 + 1] = 2; }
static void nan_coeff(sfp_buf *b, const sf_session_state *s)
{
    put_f64_at(b, at_coeffs(s) + 8 * (NZ + F3 + 1), NAN);
}
static void nan_origin(sfp_buf *b, const sf_session_state *s)
{
    put_f64_at(b, at_coeffs(s) + 8 * (NZ + 2), NAN);
}
static void huge_coeff_count(sfp_buf *b, const sf_session_state *s)
{
    put_u32_at(b, at_v2(s) + 4, 0xffffffffu);
}

/* A version-1 blob (written before region coefficients: the same bytes up
 * to the next keyframe id) is an infer state whose FPs are its origin. */
static void test_version_1_blob(void **state)
{
    (void)state;
    sf_session_state *s = full_state();
    sfp_buf b = {0};
    sf_session_state_encode(s, &b);
    put_u32_at(&b, 0, 1);
    sf_session_state *d = decode_copy(b.data, at_v2(s), F3);
    assert_non_null(d);
    assert_int_equal(d->rest, SF_REST_INFER);
    assert_int_equal(d->n_strokes, s->n_strokes);
    assert_memory_equal(d->points, s->points, sizeof(double) * 2 * (size_t)s->n_points);
    assert_memory_equal(d->fps, s->fps, sizeof(double) * F3);
    assert_memory_equal(d->origin, s->fps, sizeof(double) * F3);
    for (int i = 0; i < NZ; i++)
        assert_true(d->coeffs[i] == 0 && d->base_coeffs[i] == 0);
    for (int k = 0; k < d->n_keys; k++)
        assert_memory_equal(d->keys[k].origin, d->keys[k].fps, sizeof(double) * F3);
    for (int k = 0; k < d->n_strokes; k++)
        assert_int_equal(d->labels[k].group, -1);
    sf_session_state_free(d);
    /* Version 1 with version 2's section after it is refused. */
    assert_null(decode_copy(b.data, b.len, F3));
    sfp_buf_free(&b);
    sf_session_state_free(s);
}

/* A blob of another coefficient count (the character's regions changed):
 * its FPs become its origin; a keep edit that can't be replayed is dropped,
 * an infer input kept. */
static void test_other_coefficient_count(void **state)
{
    (void)state;
    for (int rest = SF_REST_INFER; rest <= SF_REST_KEEP; rest++) {
        sf_session_state *s = full_state();
        s->rest = (sf_rest)rest;
        sfp_buf b = {0};
        sf_session_state_encode(s, &b);
        unsigned char *copy = malloc(b.len);
        memcpy(copy, b.data, b.len);
        sf_session_state *d = sf_session_state_decode(copy, b.len, F3, NZ + 2);
        free(copy);
        assert_non_null(d);
        assert_int_equal(d->n_coeffs, NZ + 2);
        assert_memory_equal(d->origin, s->fps, sizeof(double) * F3);
        for (int i = 0; i < NZ + 2; i++)
            assert_true(d->coeffs[i] == 0 && d->base_coeffs[i] == 0);
        for (int k = 0; k < d->n_keys; k++) {
            assert_memory_equal(d->keys[k].origin, d->keys[k].fps, sizeof(double) * F3);
            for (int i = 0; i < NZ + 2; i++)
                assert_true(d->keys[k].coeffs[i] == 0);
        }
        assert_int_equal(d->n_strokes, rest == SF_REST_KEEP ? 0 : s->n_strokes);
        assert_int_equal(d->pinned[2], 0);
        sf_session_state_free(d);
        sfp_buf_free(&b);
        sf_session_state_free(s);
    }
}

/* The pose library: names unique and sane, a saved pose applied as the base
 * of an edit with no input, keyframed, deleted; a stroke deleted from the
 * input with its reading. */
static void test_pose_library_and_delete_stroke(void **state)
{
    (void)state;
    sf_session_state *s = full_state();
    assert_int_equal(sf_session_state_save_pose(s, "smile", "bob", 1), -1); /* taken */
    assert_int_equal(sf_session_state_save_pose(s, "", "bob", 1), -1);
    assert_int_equal(sf_session_state_save_pose(s, "a\nb", "bob", 1), -1);
    char long_name[SF_SESSION_NAME_LEN + 1];
    memset(long_name, 'x', sizeof long_name - 1);
    long_name[sizeof long_name - 1] = 0;
    assert_int_equal(sf_session_state_save_pose(s, long_name, "bob", 1), -1);
    int k = sf_session_state_find_pose(s, "smile");
    assert_int_equal(k, 0);
    double saved[F3];
    memcpy(saved, s->fps, sizeof saved);
    s->fps[1] = 99;
    sf_session_state_apply_pose(s, k);
    assert_memory_equal(s->fps, saved, sizeof saved);
    assert_memory_equal(s->origin, s->poses[k].origin, sizeof(double) * F3);
    assert_memory_equal(s->base_coeffs, s->poses[k].coeffs, sizeof(double) * NZ);
    assert_int_equal(s->n_strokes, 0);
    assert_int_equal(s->rest, SF_REST_KEEP);
    assert_int_equal(s->pinned[3], 1); /* the session's pins hold for the edit */
    int64_t id;
    s->fps[1] = -5;
    assert_int_equal(sf_session_state_add_keyframe(s, 9.0, k, &id), 0);
    assert_memory_equal(s->keys[s->n_keys - 1].fps, saved, sizeof saved);
    assert_int_equal(sf_session_state_add_keyframe(s, 10.0, 7, &id), -1);
    assert_int_equal(sf_session_state_delete_pose(s, "smile"), 0);
    assert_int_equal(sf_session_state_delete_pose(s, "smile"), -1);
    assert_int_equal(s->n_poses, 0);
    sfp_buf b = round_trip(s);
    sfp_buf_free(&b);
    sf_session_state_free(s);
    /* Deleting strokes: the others keep their points and readings. */
    s = full_state();
    int n = s->n_strokes, second = s->stroke_n[1];
    double last[2];
    memcpy(last, s->points + 2 * (s->n_points - 1), sizeof last);
    assert_int_equal(sf_session_state_delete_stroke(s, n), -1);
    assert_int_equal(sf_session_state_delete_stroke(s, -1), -1);
    assert_int_equal(sf_session_state_delete_stroke(s, 0), 0);
    assert_int_equal(s->n_strokes, n - 1);
    assert_int_equal(s->stroke_n[0], second);
    assert_int_equal(s->labels[0].group, 2);
    assert_memory_equal(s->points + 2 * (s->n_points - 1), last, sizeof last);
    b = round_trip(s);
    sfp_buf_free(&b);
    sf_session_state_free(s);
}

/* The strokes of earlier keep edits, kept to be shown: with their view and
 * group, the oldest dropped past SF_MAX_STROKES, copied, cleared; blobs with
 * them round-trip and every truncation is refused. */
static void test_drawn_strokes(void **state)
{
    (void)state;
    sf_session_state *s = full_state();
    int n = s->n_strokes;
    int groups[8] = {3, -1, 5};
    assert_int_equal(sf_session_state_keep_drawn(s, groups), 0);
    assert_int_equal(s->n_drawn, n);
    assert_int_equal(s->drawn[0].group, 3);
    assert_int_equal(s->drawn[2].n, s->stroke_n[2]);
    assert_memory_equal(s->drawn[0].right, s->view.right, sizeof s->view.right);
    sfp_buf b = round_trip(s);
    for (size_t len = 0; len < b.len; len++)
        assert_null(decode_copy(b.data, len, F3));
    sfp_buf_free(&b);
    for (int k = 0; k < 30; k++) /* 3 strokes each time: the oldest go past 64 */
        assert_int_equal(sf_session_state_keep_drawn(s, NULL), 0);
    assert_int_equal(s->n_drawn, SF_MAX_STROKES);
    assert_int_equal(s->drawn[SF_MAX_STROKES - 1].group, -1);
    sf_session_state *c = sf_session_state_new(NF, neutral, NZ);
    assert_int_equal(sf_session_state_copy_drawn(c, s), 0);
    assert_int_equal(c->n_drawn, SF_MAX_STROKES);
    sf_session_state_clear(c, neutral);
    assert_int_equal(c->n_drawn, 0);
    b = round_trip(s);
    sfp_buf_free(&b);
    sf_session_state_free(c);
    sf_session_state_free(s);
}

/* Undo by scope: the keyframes or the pose taken from an earlier state,
 * the rest (and the pins and library) left as they are. */
static void test_take_keys_and_pose(void **state)
{
    (void)state;
    sf_session_state *old = full_state(), *cur = sf_session_state_copy(old);
    int64_t id;
    assert_int_equal(sf_session_state_add_keyframe(cur, 7.0, -1, &id), 0);
    cur->fps[0] = 123;
    cur->pins[0] = 1;
    assert_false(sf_session_state_same_keys(cur, old));
    assert_false(sf_session_state_same_pose(cur, old));
    sf_session_state *k = sf_session_state_copy(cur);
    assert_int_equal(sf_session_state_take_keys(k, old), 0);
    assert_true(sf_session_state_same_keys(k, old));
    assert_true(sf_session_state_same_pose(k, cur));
    assert_int_equal(k->next_key_id, cur->next_key_id); /* ids are never reused */
    sf_session_state *p = sf_session_state_copy(cur);
    assert_int_equal(sf_session_state_take_pose(p, old), 0);
    assert_true(sf_session_state_same_pose(p, old));
    assert_true(sf_session_state_same_keys(p, cur));
    assert_int_equal(p->pins[0], 1);
    assert_int_equal(p->n_poses, cur->n_poses);
    sfp_buf b = round_trip(k);
    sfp_buf_free(&b);
    b = round_trip(p);
    sfp_buf_free(&b);
    sf_session_state_free(k);
    sf_session_state_free(p);
    sf_session_state_free(cur);
    sf_session_state_free(old);
}

/* The next step: keep starts an edit of the result (its coefficients the
 * base, no input, no pins); infer goes on from the input; clear is the
 * neutral; the request carries the mode, the base and the pins. */
static void test_begin_and_clear(void **state)
{
    (void)state;
    sf_session_state *s = full_state();
    int n = s->n_strokes;
    sf_session_state_begin(s, SF_REST_INFER);
    assert_int_equal(s->rest, SF_REST_INFER);
    assert_int_equal(s->n_strokes, n);
    assert_int_equal(s->pinned[2], 0);
    sf_stroke st[SF_MAX_STROKES];
    sf_fixed_fp fx[NF];
    sf_dragged_fp dr[NF];
    sf_pose_request req;
    sf_session_state_request(s, SF_METHOD_DEFAULT, st, fx, dr, &req);
    assert_int_equal(req.rest, SF_REST_INFER);
    assert_null(req.base);
    assert_null(req.base_coeffs);
    assert_null(req.pinned);
    assert_ptr_equal(req.labels, s->labels);
    sf_session_state_begin(s, SF_REST_KEEP);
    assert_int_equal(s->n_strokes, 0);
    for (int f = 0; f < NF; f++)
        assert_int_equal(s->fixed_mask[f], 0);
    assert_memory_equal(s->base_coeffs, s->coeffs, sizeof(double) * NZ);
    s->pinned[1] = 1;
    sf_session_state_request(s, SF_METHOD_DEFAULT, st, fx, dr, &req);
    assert_int_equal(req.rest, SF_REST_KEEP);
    assert_int_equal(req.n_strokes + req.n_fixed, 0);
    assert_ptr_equal(req.base, s->origin);
    assert_ptr_equal(req.base_coeffs, s->base_coeffs);
    assert_ptr_equal(req.pinned, s->pinned);
    assert_null(req.labels);
    int keys = s->n_keys;
    sf_session_state_clear(s, neutral);
    assert_memory_equal(s->origin, neutral, sizeof neutral);
    assert_memory_equal(s->fps, neutral, sizeof neutral);
    for (int i = 0; i < NZ; i++)
        assert_true(s->coeffs[i] == 0 && s->base_coeffs[i] == 0);
    assert_int_equal(s->pinned[1], 0);
    assert_int_equal(s->component, -1);
    assert_int_equal(s->n_keys, keys);
    sfp_buf b = round_trip(s);
    sfp_buf_free(&b);
    sf_session_state_free(s);
}

static void test_bad_blobs_refused(void **state)
{
    (void)state;
    /* The offsets above are right: an unchanged field decodes. */
    sf_session_state *s = full_state();
    sfp_buf b = {0};
    sf_session_state_encode(s, &b);
    assert_int_equal(b.len, at_v2(s) + 8 + NF + 12 * 3 + 8 * (F3 + 2 * NZ) + 2 * 8 * (F3 + NZ) +
                                2 * NF + 16 + 4 + (4 + 5 + 4 + 3 + 8 + 8 * (2 * F3 + NZ)) + 2 * 2 + 4);
    assert_true(s->keys[1].time == 1.5);
    sf_session_state_free(s);
    sfp_buf_free(&b);
    expect_refused_after(bad_version, "version 3");
    expect_refused_after(zero_version, "version 0");
    expect_refused_after(other_size, "another character's FP count");
    expect_refused_after(nan_view, "a NaN view axis");
    expect_refused_after(inf_view, "an infinite view axis");
    expect_refused_after(parallel_axes, "parallel view axes");
    expect_refused_after(long_axis, "a view axis not of unit length");
    expect_refused_after(too_many_strokes, "more than SF_MAX_STROKES strokes");
    expect_refused_after(huge_stroke_count, "2^32 - 1 strokes");
    expect_refused_after(negative_points, "a stroke of -1 points");
    expect_refused_after(too_many_points, "a stroke over SF_STROKE_MAX_POINTS");
    expect_refused_after(more_points_than_bytes, "more points than bytes");
    expect_refused_after(one_point_more, "one point more than written");
    expect_refused_after(nan_point, "a NaN stroke point");
    expect_refused_after(inf_fixed, "an infinite fixed FP");
    expect_refused_after(nan_fp, "a NaN FP");
    expect_refused_after(too_many_keys, "more than SF_SESSION_MAX_KEYFRAMES keyframes");
    expect_refused_after(more_keys_than_bytes, "more keyframes than bytes");
    expect_refused_after(nan_key_time, "a NaN keyframe time");
    expect_refused_after(nan_key_fp, "a NaN keyframe FP");
    expect_refused_after(trailing_byte, "a trailing byte");
    expect_refused_after(bad_rest, "a rest mode of 7");
    expect_refused_after(bad_pin, "a pin flag of 2");
    expect_refused_after(nan_coeff, "a NaN region coefficient");
    expect_refused_after(nan_origin, "a NaN origin FP");
    expect_refused_after(huge_coeff_count, "2^32 - 1 coefficients");
}

/* Keyframe ids (and the next id) are stored as doubles: one that is not a
 * finite integer in int64_t's range must be refused (before any
 * conversion, which for NaN or 2^65 would be undefined). */
static void test_out_of_range_ids_refused(void **state)
{
    (void)state;
    expect_refused_after(nan_key_id, "a NaN keyframe id");
    expect_refused_after(huge_key_id, "a keyframe id of 2^65");
    expect_refused_after(nan_next_id, "a NaN next keyframe id");
    expect_refused_after(huge_next_id, "a next keyframe id of -1e300");
}

static void test_truncated_blobs_refused(void **state)
{
    (void)state;
    sf_session_state *states[2] = {sf_session_state_new(NF, neutral, NZ), full_state()};
    for (int i = 0; i < 2; i++) {
        sfp_buf b = {0};
        sf_session_state_encode(states[i], &b);
        for (size_t len = 0; len < b.len; len++) {
            sf_session_state *d = decode_copy(b.data, len, F3);
            if (d)
                fail_msg("state %d: the first %zu of %zu bytes were decoded", i, len, b.len);
        }
        /* And the whole blob, but for another character. */
        assert_null(decode_copy(b.data, b.len, F3 + 3));
        assert_null(decode_copy(b.data, b.len, F3 - 3));
        assert_null(decode_copy(b.data, b.len, 0));
        sfp_buf_free(&b);
        sf_session_state_free(states[i]);
    }
}

/* An FP count beyond what decode takes (3·256 coordinates) is refused, not
 * overflowed. */
static void test_oversized_character_refused(void **state)
{
    (void)state;
    enum { BIG = 257 };
    double *zero = calloc(3 * BIG, sizeof *zero);
    sf_session_state *s = sf_session_state_new(BIG, zero, NZ);
    assert_non_null(s);
    sfp_buf b = {0};
    sf_session_state_encode(s, &b);
    assert_null(decode_copy(b.data, b.len, 3 * BIG));
    sfp_buf_free(&b);
    sf_session_state_free(s);
    free(zero);
}

static uint32_t lcg(uint32_t *x) { return *x = *x * 1664525u + 1013904223u; }

/* Random bytes (of every length to 600), and random bytes behind a valid
 * header, are refused. */
static void test_garbage_refused(void **state)
{
    (void)state;
    uint32_t x = 12345;
    unsigned char buf[600] = {0};
    for (size_t len = 0; len <= sizeof buf; len++) {
        for (size_t i = 0; i < len; i++)
            buf[i] = (unsigned char)(lcg(&x) >> 24);
        assert_null(decode_copy(buf, len, F3));
        for (unsigned char version = 1; len >= 8 && version <= 2; version++) {
            buf[0] = version, buf[1] = buf[2] = buf[3] = 0;
            buf[4] = F3, buf[5] = buf[6] = buf[7] = 0;
            assert_null(decode_copy(buf, len, F3));
        }
    }
    /* All ones, all zeros. */
    memset(buf, 0xff, sizeof buf);
    assert_null(decode_copy(buf, sizeof buf, F3));
    memset(buf, 0, sizeof buf);
    assert_null(decode_copy(buf, sizeof buf, F3));
}

/* Every bit of a valid blob flipped in turn: refused, or decoded to a state
 * that encodes back to the same bytes but near the flip (a keyframe id is
 * a double read back as an integer) - never a crash, a leak or an
 * over-read. */
static void test_flipped_bits(void **state)
{
    (void)state;
    sf_session_state *s = full_state();
    sfp_buf b = {0};
    sf_session_state_encode(s, &b);
    int decoded = 0;
    for (size_t i = 0; i < b.len; i++) {
        for (int bit = 0; bit < 8; bit++) {
            b.data[i] ^= (unsigned char)(1u << bit);
            sf_session_state *d = decode_copy(b.data, b.len, F3);
            if (d) {
                decoded++;
                sfp_buf again = {0};
                sf_session_state_encode(d, &again);
                if (again.len != b.len)
                    fail_msg("byte %zu bit %d: decoded, but encodes to another length", i, bit);
                for (size_t j = 0; j < b.len; j++)
                    if (again.data[j] != b.data[j] && (j + 8 <= i || j >= i + 8))
                        fail_msg("byte %zu bit %d: decoded, but encodes byte %zu otherwise", i,
                                 bit, j);
                sfp_buf_free(&again);
                sf_session_state_free(d);
            }
            b.data[i] ^= (unsigned char)(1u << bit);
        }
    }
    /* Most flips land in coordinates and decode. */
    assert_true(decoded > 0);
    sfp_buf_free(&b);
    sf_session_state_free(s);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_new_state),
        cmocka_unit_test(test_strokes_accumulate_in_one_view),
        cmocka_unit_test(test_another_view_fixes_what_was_placed),
        cmocka_unit_test(test_stroke_limit),
        cmocka_unit_test(test_keyframes),
        cmocka_unit_test(test_keyframe_limit),
        cmocka_unit_test(test_round_trips),
        cmocka_unit_test(test_undo_steps),
        cmocka_unit_test(test_bad_blobs_refused),
        cmocka_unit_test(test_out_of_range_ids_refused),
        cmocka_unit_test(test_truncated_blobs_refused),
        cmocka_unit_test(test_oversized_character_refused),
        cmocka_unit_test(test_garbage_refused),
        cmocka_unit_test(test_flipped_bits),
        cmocka_unit_test(test_version_1_blob),
        cmocka_unit_test(test_other_coefficient_count),
        cmocka_unit_test(test_begin_and_clear),
        cmocka_unit_test(test_pose_library_and_delete_stroke),
        cmocka_unit_test(test_take_keys_and_pose),
        cmocka_unit_test(test_drawn_strokes),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
