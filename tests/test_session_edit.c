/* The sessions' edit decoder (server/sessions/session_edit.c): every edit
 * type decoded from its message, and every refusal with the status, error
 * and detail a participant is sent. Pure: no server, no session. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <jansson.h>
#include <stdlib.h>
#include <string.h>

#include "registry.h"
#include "session_edit.h"
#include "sketchface_proto.h"

static sf_registry registry;
static const sf_entry *entry;

static int load(void **state)
{
    (void)state;
    sf_error err = {0};
    sf_draco_opts draco = SF_DRACO_DEFAULTS;
    if (sf_registry_load(&registry, CHARACTERS_DIR, NULL, &draco, NULL, &err) != SF_OK)
        return -1;
    entry = sf_registry_find(&registry, "ict-generic", strlen("ict-generic"));
    return entry ? 0 : -1;
}

static int unload(void **state)
{
    (void)state;
    sf_registry_free(&registry);
    return 0;
}

/* Decode text as a text message; returns the decoder's result. */
static int decode(const char *text, sf_edit *ed, sf_edit_error *why)
{
    return sf_edit_decode((const unsigned char *)text, strlen(text), 0, entry, 1 << 20, ed, why);
}

static void expect_refused(const char *text, int status, const char *error, const char *detail)
{
    sf_edit ed;
    sf_edit_error why;
    assert_int_equal(decode(text, &ed, &why), -1);
    assert_int_equal(why.status, status);
    assert_string_equal(why.error, error);
    if (detail)
        assert_non_null(strstr(why.detail, detail));
    assert_null(ed.logged); /* nothing left to free on a refusal */
    assert_null(ed.ref);
    sf_edit_error_free(&why);
}

static void test_kinds(void **state)
{
    (void)state;
    static const struct {
        const char *text;
        sf_edit_kind kind;
    } cases[] = {
        {"{\"type\": \"undo\"}", SF_EDIT_UNDO},
        {"{\"type\": \"redo\", \"ref\": 7}", SF_EDIT_REDO},
        {"{\"type\": \"clear\"}", SF_EDIT_CLEAR},
        {"{\"type\": \"keyframe_add\", \"time\": 1.5}", SF_EDIT_KEYFRAME_ADD},
        {"{\"type\": \"keyframe_move\", \"id\": 3, \"time\": 0}", SF_EDIT_KEYFRAME_MOVE},
        {"{\"type\": \"keyframe_delete\", \"id\": 3}", SF_EDIT_KEYFRAME_DELETE},
        {"{\"type\": \"set_fps\", \"feature_points\": {\"8.4\": [1, 2, 3]}}", SF_EDIT_INPUT},
        {"{\"type\": \"stroke\", \"ref\": \"a\", \"strokes\": [[[-2.4, -3.5], [-1, -3.2], [0, -3.1]]]}",
         SF_EDIT_INPUT},
    };
    for (size_t i = 0; i < sizeof cases / sizeof *cases; i++) {
        sf_edit ed;
        sf_edit_error why;
        assert_int_equal(decode(cases[i].text, &ed, &why), 0);
        assert_int_equal(ed.kind, cases[i].kind);
        /* The log keeps the message as understood: compact, every key of
         * the message with its value (an input edit adds its rest). */
        assert_null(strchr(ed.logged, ' '));
        json_t *sent = json_loads(cases[i].text, 0, NULL), *kept = json_loads(ed.logged, 0, NULL);
        assert_non_null(kept);
        const char *key;
        json_t *v;
        json_object_foreach(sent, key, v) assert_true(json_equal(v, json_object_get(kept, key)));
        assert_int_equal(json_object_size(kept),
                         json_object_size(sent) + (cases[i].kind == SF_EDIT_INPUT));
        json_decref(sent);
        json_decref(kept);
        sf_edit_free(&ed);
    }
    /* Padding the sender adds is not kept: an unknown key is refused, a ref
     * is a handle of at most 200 bytes. */
    expect_refused("{\"type\": \"undo\", \"pad\": \"xxxxxxxx\"}", 400, "bad edit", "unknown key");
    expect_refused("{\"type\": \"keyframe_add\", \"time\": 1, \"pad\": 1}", 400, "bad edit",
                   "unknown key");
    char big[400];
    snprintf(big, sizeof big, "{\"type\": \"clear\", \"ref\": \"%0250d\"}", 0);
    expect_refused(big, 400, "bad message", "at most 200");
}

static void test_fields(void **state)
{
    (void)state;
    sf_edit ed;
    sf_edit_error why;
    assert_int_equal(decode("{\"type\": \"keyframe_move\", \"id\": 12, \"time\": 2.25, \"ref\": [1]}",
                            &ed, &why), 0);
    assert_int_equal(ed.key, 12);
    assert_true(ed.time == 2.25);
    assert_string_equal(ed.type, "keyframe_move");
    assert_true(json_is_array(ed.ref)); /* echoed as sent */
    sf_edit_free(&ed);

    assert_int_equal(decode("{\"type\": \"stroke\", \"strokes\": [[[-2.4, -3.5], [-1, -3.2]]], "
                            "\"feature_points\": {\"8.4\": [1, 2, 3]}}", &ed, &why), 0);
    assert_int_equal(ed.input->n_strokes, 1);
    assert_int_equal(ed.input->strokes[0].n, 2);
    assert_int_equal(ed.input->n_fixed, 1);
    assert_true(ed.input->fixed[0].xyz[2] == 3);
    sf_edit_free(&ed);
}

static void test_refusals(void **state)
{
    (void)state;
    expect_refused("not json", 400, "bad message", "not valid JSON");
    expect_refused("{\"ref\": 1}", 400, "bad message", "needs a \"type\"");
    expect_refused("{\"type\": 5}", 400, "bad message", "needs a \"type\"");
    expect_refused("{\"type\": \"frobnicate\"}", 400, "edit refused", "unknown edit type");
    expect_refused("{\"type\": \"keyframe_spin\", \"time\": 1}", 400, "edit refused",
                   "unknown keyframe edit");
    expect_refused("{\"type\": \"keyframe_spin\"}", 400, "edit refused", "\"time\" must be");
    expect_refused("{\"type\": \"keyframe_add\"}", 400, "edit refused", "\"time\" must be");
    expect_refused("{\"type\": \"keyframe_add\", \"time\": 3601}", 400, "edit refused",
                   "\"time\" must be");
    expect_refused("{\"type\": \"keyframe_move\", \"id\": 1, \"time\": -1}", 400, "edit refused",
                   "\"time\" must be");
    /* The pose request's own rules, with its messages. */
    expect_refused("{\"type\": \"stroke\"}", 400, "bad edit", "needs \"strokes\", \"feature_points\" or");
    expect_refused("{\"type\": \"stroke\", \"strokes\": [[[0, 0]]], \"extra\": 1}", 400, "bad edit",
                   "unknown key \"extra\"");
    expect_refused("{\"type\": \"set_fps\", \"feature_points\": {\"99.9\": [0, 0, 0]}}", 400,
                   "bad edit", NULL);
    /* A session edits its own pose: no base; the local-control fields
     * with their own rules. */
    expect_refused("{\"type\": \"set_fps\", \"base\": \"smile\", "
                   "\"feature_points\": {\"8.4\": [1, 2, 3]}}",
                   400, "bad edit", "\"base\" is for POST .../pose");
    expect_refused("{\"type\": \"stroke\", \"strokes\": [[[-2.4, -3.5], [0, -3.1]]], "
                   "\"rest\": \"infer\", \"pins\": [\"8.4\"]}", 400, "bad edit", "pins");
    expect_refused("{\"type\": \"stroke\", \"strokes\": [[[-2.4, -3.5], [0, -3.1]]], "
                   "\"pins\": [\"nose\"]}", 400, "bad edit", "brow_r");
    expect_refused("{\"type\": \"stroke\", \"strokes\": [[[-2.4, -3.5], [0, -3.1]]], "
                   "\"rest\": \"all\"}", 400, "bad edit", "rest");
    /* A drag keeps the rest, whatever edit carries it. */
    expect_refused("{\"type\": \"stroke\", \"strokes\": [[[-2.4, -3.5], [0, -3.1]]], "
                   "\"drag\": {\"8.3\": [1, 2]}, \"rest\": \"infer\"}", 400, "bad edit",
                   "a drag keeps the rest");
}

/* "rest", "pins" and "labels" are taken as in POST .../pose. */
static void test_local_control_fields(void **state)
{
    (void)state;
    sf_edit ed;
    sf_edit_error why;
    assert_int_equal(decode("{\"type\": \"stroke\", \"strokes\": [[[-2.4, -3.5], [0, -3.1]]], "
                            "\"rest\": \"infer\", \"labels\": [null]}", &ed, &why), 0);
    assert_int_equal(ed.input->rest, SF_REST_INFER);
    assert_non_null(ed.input->labels);
    assert_int_equal(ed.input->labels[0].group, -1);
    sf_edit_free(&ed);
    assert_int_equal(decode("{\"type\": \"set_fps\", \"feature_points\": {\"8.4\": [1, 2, 3]}, "
                            "\"pins\": [\"brow_l\", \"8.3\"]}", &ed, &why), 0);
    assert_int_equal(ed.input->rest, SF_REST_KEEP); /* the session's default */
    assert_non_null(ed.input->pinned);
    assert_int_equal(ed.input->pinned[sf_model_feature_index(&entry->model, "8.3")], 1);
    assert_int_equal(ed.input->pinned[sf_model_feature_index(&entry->model, "8.4")], 0);
    sf_edit_free(&ed);
}

/* One rule for every JSON document: a key given twice is refused, as in
 * POST .../pose. */
static void test_duplicate_keys(void **state)
{
    (void)state;
    expect_refused("{\"type\": \"undo\", \"type\": \"redo\"}", 400, "bad message", "not valid JSON");
    expect_refused("{\"type\": \"keyframe_add\", \"time\": 1, \"time\": 2}", 400, "bad message",
                   "not valid JSON");
}

/* The ref of a refused message comes back with the refusal. */
static void test_ref_echoed(void **state)
{
    (void)state;
    sf_edit ed;
    sf_edit_error why;
    assert_int_equal(decode("{\"type\": \"nope\", \"ref\": \"r1\"}", &ed, &why), -1);
    assert_string_equal(json_string_value(why.ref), "r1");
    sf_edit_error_free(&why);
    assert_null(why.ref);
}

static void test_frames(void **state)
{
    (void)state;
    sfp_buf b = {0};
    sfp_fixed_fp fp = {.feature = 10, .xyz = {1, 2, 3}};
    sfp_pose_request m = {.view_kind = SFP_VIEW_NAMED, .view_name = {"front", 5}, .n_fixed = 1,
                          .fixed = &fp};
    sfp_encode_pose_request(&b, 9, &m);
    assert_false(b.failed);
    sf_edit ed;
    sf_edit_error why;
    assert_int_equal(sf_edit_decode(b.data, b.len, 1, entry, 1 << 20, &ed, &why), 0);
    assert_int_equal(ed.kind, SF_EDIT_INPUT);
    assert_string_equal(ed.type, "set_fps");
    assert_int_equal(ed.input->n_fixed, 1);
    assert_string_equal(ed.logged, "{\"frame\": \"POSE\", \"strokes\": 0, \"fixed\": 1}");
    sf_edit_free(&ed);

    /* Every strict prefix is a malformed frame; so is a frame over the limit. */
    for (size_t n = 0; n < b.len; n++) {
        assert_int_equal(sf_edit_decode(b.data, n, 1, entry, 1 << 20, &ed, &why), -1);
        assert_int_equal(why.status, 400);
        assert_string_equal(why.error, "malformed frame");
        sf_edit_error_free(&why);
    }
    assert_int_equal(sf_edit_decode(b.data, b.len, 1, entry, 8, &ed, &why), -1);
    assert_string_equal(why.error, "malformed frame");
    sf_edit_error_free(&why);

    /* A frame whose FP the character lacks. */
    b.len = 0;
    sfp_fixed_fp bad = {.feature = 999, .xyz = {0, 0, 0}};
    m.fixed = &bad;
    sfp_encode_pose_request(&b, 9, &m);
    assert_int_equal(sf_edit_decode(b.data, b.len, 1, entry, 1 << 20, &ed, &why), -1);
    assert_string_equal(why.error, "bad pose request");
    sf_edit_error_free(&why);
    sfp_buf_free(&b);
}

/* A POSE frame with local control (protocol version 2) is an edit with
 * its rest and pins, as a JSON edit; a base is refused with the JSON
 * edit's message. */
static void test_frames_local_control(void **state)
{
    (void)state;
    sf_edit ed;
    sf_edit_error why;
    assert_int_equal(decode("{\"type\": \"set_fps\", \"base\": \"smile\", "
                            "\"feature_points\": {\"8.4\": [1, 2, 3]}}", &ed, &why), -1);
    char json_detail[sizeof why.detail];
    snprintf(json_detail, sizeof json_detail, "%s", why.detail);
    assert_string_equal(why.error, "bad edit");
    sf_edit_error_free(&why);
    sfp_fixed_fp fp = {.feature = 10, .xyz = {1, 2, 3}};
    uint16_t pin = 3;
    sfp_str region = {"mouth", 5};
    for (int field = 0; field < 4; field++) {
        sfp_pose_request m = {.view_kind = SFP_VIEW_NAMED, .n_fixed = 1, .fixed = &fp};
        if (field == 0)
            m.rest = SFP_REST_KEEP;
        if (field == 1)
            m.rest = SFP_REST_INFER;
        if (field == 2)
            m.rest = SFP_REST_KEEP, m.n_pins = 1, m.pins = &pin;
        if (field == 3)
            m.n_pin_regions = 1, m.pin_regions = &region; /* keep by default */
        sfp_buf b = {0};
        sfp_encode_pose_request(&b, 9, &m);
        assert_int_equal(b.data[4], SFP_VERSION_2);
        assert_int_equal(sf_edit_decode(b.data, b.len, 1, entry, 1 << 20, &ed, &why), 0);
        assert_int_equal(ed.input->rest, field == 1 ? SF_REST_INFER : SF_REST_KEEP);
        assert_true((ed.input->pinned != NULL) == (field >= 2));
        if (field == 2)
            assert_int_equal(ed.input->pinned[3], 1);
        sf_edit_free(&ed);
        sfp_buf_free(&b);
    }
    sfp_pose_request m = {.view_kind = SFP_VIEW_NAMED, .n_fixed = 1, .fixed = &fp,
                          .base_kind = SFP_BASE_POSE, .base_pose = {"smile", 5}};
    sfp_buf based = {0};
    sfp_encode_pose_request(&based, 9, &m);
    assert_int_equal(sf_edit_decode(based.data, based.len, 1, entry, 1 << 20, &ed, &why), -1);
    assert_int_equal(why.status, 400);
    assert_string_equal(why.error, "bad edit");
    assert_string_equal(why.detail, json_detail);
    sf_edit_error_free(&why);
    sfp_buf_free(&based);
    /* Version 2 with every field at its default: the same edit as version 1. */
    m = (sfp_pose_request){.view_kind = SFP_VIEW_NAMED, .n_fixed = 1, .fixed = &fp};
    sfp_buf b = {0};
    sfp_encode_pose_request(&b, 9, &m);
    unsigned char v2[64];
    assert_true(b.len + 6 <= sizeof v2);
    memcpy(v2, b.data, b.len);
    memset(v2 + b.len, 0, 6);
    v2[4] = SFP_VERSION_2;
    v2[12] = (unsigned char)(b.len + 6 - SFP_HEADER_SIZE);
    assert_int_equal(sf_edit_decode(v2, b.len + 6, 1, entry, 1 << 20, &ed, &why), 0);
    assert_string_equal(ed.type, "set_fps");
    assert_int_equal(ed.input->n_fixed, 1);
    sf_edit_free(&ed);
    sfp_buf_free(&b);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_kinds),         cmocka_unit_test(test_fields),
        cmocka_unit_test(test_refusals),      cmocka_unit_test(test_duplicate_keys),
        cmocka_unit_test(test_ref_echoed),    cmocka_unit_test(test_frames),
        cmocka_unit_test(test_frames_local_control), cmocka_unit_test(test_local_control_fields),
    };
    return cmocka_run_group_tests(tests, load, unload);
}
