/* The binary protocol codec: byte-exact framing, a round trip of every
 * message, and every way a hostile or broken payload must be refused
 * (truncation, trailing bytes, non-finite floats, unknown enums, huge counts,
 * random mutations) without reading out of bounds or allocating. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "sketchface_proto.h"

/* ---- Counting (and failing) the codec's allocations ----
 * Built with -Wl,--wrap=malloc,--wrap=realloc, the codec's calls land here. */
#ifdef COUNT_ALLOCATIONS
void *__real_malloc(size_t n);
void *__real_realloc(void *p, size_t n);
void *__wrap_malloc(size_t n);
void *__wrap_realloc(void *p, size_t n);

static size_t malloc_calls;
static int fail_reallocs; /* next reallocs to fail */

void *__wrap_malloc(size_t n)
{
    malloc_calls++;
    return __real_malloc(n);
}

void *__wrap_realloc(void *p, size_t n)
{
    if (fail_reallocs > 0) {
        fail_reallocs--;
        return NULL;
    }
    return __real_realloc(p, n);
}
#define CAN_COUNT_ALLOCATIONS 1
#else
static size_t malloc_calls;
static int fail_reallocs;
#define CAN_COUNT_ALLOCATIONS 0
#endif

/* ---- Sample messages: small, but with every field in use ---- */

static sfp_str str_of(const char *s)
{
    sfp_str r = {s, (uint16_t)strlen(s)};
    return r;
}

static int str_is(sfp_str s, const char *want)
{
    return s.len == strlen(want) && memcmp(s.s, want, s.len) == 0;
}

static const float stroke0_uv[] = {0.5f, -1.25f, 1.5f, -1.0f, 2.75f, -0.5f};
static const float stroke1_uv[] = {-3.0f, 4.0f};

static sfp_pose_request sample_pose_request(uint8_t view_kind)
{
    static sfp_stroke strokes[2] = {{3, stroke0_uv}, {1, stroke1_uv}};
    static sfp_fixed_fp fixed[2] = {{14, {0.0f, -2.5f, 11.75f}}, {45, {1e-30f, -1e30f, 3.0f}}};
    sfp_pose_request r = {0};
    r.character = str_of("ict-generic");
    r.view_kind = view_kind;
    if (view_kind == SFP_VIEW_NAMED) {
        r.view_name = str_of("front");
    } else {
        float right[3] = {0.6f, 0.0f, -0.8f}, up[3] = {0.0f, 1.0f, 0.0f};
        memcpy(r.right, right, sizeof right);
        memcpy(r.up, up, sizeof up);
    }
    r.method = 1;
    r.mesh_format = SFP_MESH_DRACO;
    r.n_strokes = 2;
    r.strokes = strokes;
    r.n_fixed = 2;
    r.fixed = fixed;
    return r;
}

/* The axes sample with every version-2 field in use: a base of every FP
 * (three here), pins by index and by region. */
static sfp_pose_request sample_pose_request_v2(uint8_t base_kind)
{
    static float base[3 * 3] = {0.5f, 1.5f, -2.5f, 3.0f, 4.0f, 5.0f, -0.0f, 1e-20f, 7.25f};
    static uint16_t pins[2] = {2, 45};
    static sfp_str regions[2];
    regions[0] = str_of("brow_r");
    regions[1] = str_of("mouth");
    sfp_pose_request r = sample_pose_request(SFP_VIEW_AXES);
    r.rest = SFP_REST_KEEP;
    r.base_kind = base_kind;
    if (base_kind == SFP_BASE_POSE) {
        r.base_pose = str_of("smile");
    } else {
        r.n_base = 3;
        r.base_fps = base;
    }
    r.n_pins = 2;
    r.pins = pins;
    r.n_pin_regions = 2;
    r.pin_regions = regions;
    return r;
}

static const unsigned char raw_mesh[24] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12,
                                           13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24};

static sfp_pose_reply sample_pose_reply(void)
{
    static float fps[4 * 3] = {1, 2, 3, 4, 5, 6, -7, -8, -9, 0.125f, 0.25f, 0.5f};
    static int16_t labels0[5] = {-1, 0, 0, 3, -1};
    static int16_t labels1[1] = {2};
    static sfp_placed placed0[2] = {{0, {0.5f, 0.25f}}, {3, {-0.5f, 1.5f}}};
    static sfp_placed placed1[1] = {{2, {9.0f, -9.0f}}};
    static sfp_stroke_labels strokes[3] = {{5, labels0, 2, placed0},
                                           {1, labels1, 1, placed1},
                                           {0, NULL, 0, NULL}};
    sfp_pose_reply r = {0};
    r.component = 3;
    r.n_features = 4;
    r.fps = fps;
    float stage_ms[4] = {1.5f, 12.25f, 3.0f, 0.75f};
    memcpy(r.stage_ms, stage_ms, sizeof stage_ms);
    r.n_strokes = 3;
    r.strokes = strokes;
    r.mesh_format = SFP_MESH_RAW;
    r.mesh_size = sizeof raw_mesh;
    r.mesh = raw_mesh;
    return r;
}

/* Version 2: the rig's weights after the mesh, asked for by the request's
 * header flag; a version-1 decoder calls those bytes trailing, and every
 * shorter payload is truncated. */
static void test_pose_reply_v2_rig_weights(void **state)
{
    (void)state;
    static float w[3] = {0.0f, 1.0f, 0.25f};
    sfp_pose_reply r = sample_pose_reply();
    r.n_rig = 3;
    r.rig_weights = w;
    r.rig_residual_cm = 0.0625f;
    sfp_buf b = {0};
    sfp_encode_pose_reply(&b, 9, &r);
    sfp_header h;
    assert_int_equal(sfp_header_decode(b.data, b.len, 1 << 20, &h), SFP_OK);
    assert_int_equal(h.version, SFP_VERSION_2);
    const unsigned char *payload = b.data + SFP_HEADER_SIZE;
    sfp_pose_reply m;
    assert_int_equal(sfp_decode_pose_reply_version(payload, h.length, 2, &m), SFP_OK);
    assert_int_equal(m.n_rig, 3);
    assert_memory_equal(m.rig_weights, w, sizeof w);
    assert_true(m.rig_residual_cm == 0.0625f);
    assert_int_equal(m.mesh_size, sizeof raw_mesh);
    sfp_pose_reply_free(&m);
    assert_int_equal(sfp_decode_pose_reply(payload, h.length, &m), SFP_TRAILING);
    for (size_t cut = h.length - 18; cut < h.length; cut++)
        assert_int_equal(sfp_decode_pose_reply_version(payload, cut, 2, &m), SFP_TRUNCATED);
    assert_int_equal(sfp_decode_pose_reply_version(payload, h.length, 3, &m), SFP_BAD_VERSION);
    /* Without weights: version 1, as before. */
    r.n_rig = 0;
    sfp_buf v1 = {0};
    sfp_encode_pose_reply(&v1, 9, &r);
    assert_int_equal(v1.data[4], SFP_VERSION);
    assert_int_equal(v1.len, b.len - 2 - 3 * 4 - 4);
    /* The request's flag, set on an encoded frame. */
    sfp_frame_set_flags(&v1, 0, SFP_FLAG_RIG_WEIGHTS);
    assert_int_equal(sfp_header_decode(v1.data, v1.len, 1 << 20, &h), SFP_OK);
    assert_int_equal(h.flags, SFP_FLAG_RIG_WEIGHTS);
    sfp_buf_free(&b);
    sfp_buf_free(&v1);
}

static sfp_mesh_request sample_mesh_request(void)
{
    sfp_mesh_request r = {str_of("ict-identity-b"), str_of("smile"), SFP_MESH_RAW};
    return r;
}

static sfp_mesh_reply sample_mesh_reply(void)
{
    static const unsigned char draco[5] = {'D', 'R', 'A', 'C', 'O'};
    sfp_mesh_reply r = {SFP_MESH_DRACO, 9409, sizeof draco, draco};
    return r;
}

static sfp_characters sample_characters(void)
{
    static sfp_feature features[3];
    static sfp_str poses[3];
    static sfp_character chars[2];
    features[0] = (sfp_feature){str_of("8.4"), str_of("lip_corner_r"), str_of("lips_outer"),
                                SFP_FP_SKETCHABLE | SFP_FP_BOUNDARY};
    features[1] = (sfp_feature){str_of("9.3"), str_of("nose_tip"), str_of("nose"), 0};
    features[2] = (sfp_feature){str_of("4.4"), str_of(""), str_of("brow_r"), SFP_FP_SKETCHABLE};
    poses[0] = str_of("neutral");
    poses[1] = str_of("smile");
    poses[2] = str_of("neutral");
    chars[0] = (sfp_character){str_of("ict-generic"), 9409, 9230, 2, features, 2, poses};
    chars[1] = (sfp_character){str_of("empty"), 0, 0, 1, features + 2, 1, poses + 2};
    sfp_characters r = {2, chars, NULL};
    return r;
}

/* ---- Frames and payloads ---- */

/* The payload of the one frame in b, after checking its header. */
static const unsigned char *payload_of_version(const sfp_buf *b, uint8_t version, sfp_type type,
                                               uint32_t request_id, size_t *n)
{
    assert_false(b->failed);
    assert_true(b->len >= SFP_HEADER_SIZE);
    sfp_header h;
    assert_int_equal(sfp_header_decode(b->data, b->len, SFP_DEFAULT_MAX_PAYLOAD, &h), SFP_OK);
    assert_int_equal(h.version, version);
    assert_int_equal(h.type, type);
    assert_int_equal(h.flags, 0);
    assert_int_equal(h.request_id, request_id);
    assert_int_equal(h.length, b->len - SFP_HEADER_SIZE);
    *n = h.length;
    return b->data + SFP_HEADER_SIZE;
}

/* Likewise, of a version-1 frame (every frame but a POSE with local control). */
static const unsigned char *payload_of(const sfp_buf *b, sfp_type type, uint32_t request_id,
                                       size_t *n)
{
    return payload_of_version(b, SFP_VERSION, type, request_id, n);
}

/* A copy in a block of exactly n bytes, so that ASan sees any over-read. */
static unsigned char *exact_copy(const void *p, size_t n)
{
    unsigned char *c = malloc(n ? n : 1);
    assert_non_null(c);
    if (n)
        memcpy(c, p, n);
    return c;
}

/* ---- Every decoder behind one signature ----
 * On success each reads every decoded array and checks every string and mesh
 * lies inside the payload, so ASan and these checks see a wrong pointer. */

static volatile double sink;

static void check_inside(const void *payload, size_t n, const void *p, size_t len)
{
    if (len == 0)
        return;
    const unsigned char *b = payload, *q = p;
    assert_true(q >= b && q + len <= b + n);
}

static void check_str(const void *payload, size_t n, sfp_str s)
{
    check_inside(payload, n, s.s, s.len);
}

static sfp_status run_error(const void *p, size_t n)
{
    sfp_error_msg m;
    sfp_status s = sfp_decode_error(p, n, &m);
    if (s == SFP_OK) {
        check_str(p, n, m.error);
        check_str(p, n, m.detail);
    }
    return s;
}

static sfp_status run_pose_request_of(const void *p, size_t n, uint8_t version)
{
    sfp_pose_request m;
    sfp_status s = version == SFP_VERSION ? sfp_decode_pose_request(p, n, &m)
                                          : sfp_decode_pose_request_version(p, n, version, &m);
    if (s == SFP_OK) {
        check_str(p, n, m.character);
        check_str(p, n, m.view_name);
        check_str(p, n, m.base_pose);
        if (version == SFP_VERSION)
            assert_true(!m.rest && !m.base_kind && !m.n_base && !m.n_pins && !m.n_pin_regions &&
                        !m.base_fps && !m.pins && !m.pin_regions && !m.base_pose.len);
        for (uint16_t i = 0; i < m.n_pin_regions; i++)
            check_str(p, n, m.pin_regions[i]);
        double ext = 0;
        for (size_t i = 0; i < 3 * (size_t)m.n_base; i++)
            ext += m.base_fps[i];
        for (uint16_t i = 0; i < m.n_pins; i++)
            ext += m.pins[i];
        assert_true(m.rest <= SFP_REST_KEEP && m.base_kind <= SFP_BASE_FPS);
        assert_true(isfinite(ext));
        double sum = 0;
        for (uint16_t i = 0; i < m.n_strokes; i++)
            for (uint32_t k = 0; k < 2 * m.strokes[i].n; k++)
                sum += m.strokes[i].uv[k];
        for (uint16_t i = 0; i < m.n_fixed; i++)
            sum += m.fixed[i].feature + m.fixed[i].xyz[0] + m.fixed[i].xyz[2];
        for (int k = 0; k < 3; k++)
            assert_true(isfinite(m.right[k]) && isfinite(m.up[k]));
        sink = sum;
    } else {
        assert_null(m.storage_);
    }
    sfp_pose_request_free(&m);
    return s;
}

static sfp_status run_pose_request(const void *p, size_t n)
{
    return run_pose_request_of(p, n, SFP_VERSION);
}

static sfp_status run_pose_request_v2(const void *p, size_t n)
{
    return run_pose_request_of(p, n, SFP_VERSION_2);
}

static sfp_status run_pose_reply(const void *p, size_t n)
{
    sfp_pose_reply m;
    sfp_status s = sfp_decode_pose_reply(p, n, &m);
    if (s == SFP_OK) {
        double sum = 0;
        for (size_t i = 0; i < 3 * (size_t)m.n_features; i++)
            sum += m.fps[i];
        for (uint16_t i = 0; i < m.n_strokes; i++) {
            const sfp_stroke_labels *l = &m.strokes[i];
            for (uint32_t k = 0; k < l->n_points; k++) {
                assert_true(l->point_feature[k] >= -1 && l->point_feature[k] < m.n_features);
                sum += l->point_feature[k];
            }
            for (uint16_t k = 0; k < l->n_placed; k++)
                sum += l->placed[k].feature + l->placed[k].uv[1];
        }
        check_inside(p, n, m.mesh, m.mesh_size);
        sink = sum;
    } else {
        assert_null(m.storage_);
    }
    sfp_pose_reply_free(&m);
    return s;
}

static sfp_status run_mesh_request(const void *p, size_t n)
{
    sfp_mesh_request m;
    sfp_status s = sfp_decode_mesh_request(p, n, &m);
    if (s == SFP_OK) {
        check_str(p, n, m.character);
        check_str(p, n, m.pose);
    }
    return s;
}

static sfp_status run_mesh_reply(const void *p, size_t n)
{
    sfp_mesh_reply m;
    sfp_status s = sfp_decode_mesh_reply(p, n, &m);
    if (s == SFP_OK)
        check_inside(p, n, m.mesh, m.mesh_size);
    return s;
}

static sfp_status run_characters(const void *p, size_t n)
{
    sfp_characters m;
    sfp_status s = sfp_decode_characters(p, n, &m);
    if (s == SFP_OK) {
        for (uint16_t c = 0; c < m.n; c++) {
            const sfp_character *ch = &m.characters[c];
            check_str(p, n, ch->id);
            for (uint16_t i = 0; i < ch->n_features; i++) {
                check_str(p, n, ch->features[i].id);
                check_str(p, n, ch->features[i].name);
                check_str(p, n, ch->features[i].group);
            }
            for (uint16_t i = 0; i < ch->n_poses; i++)
                check_str(p, n, ch->poses[i]);
        }
    } else {
        assert_null(m.storage_);
    }
    sfp_characters_free(&m);
    return s;
}

typedef sfp_status (*decode_fn)(const void *p, size_t n);

static const decode_fn decoders[] = {run_error,        run_pose_request, run_pose_reply,
                                     run_mesh_request, run_mesh_reply,   run_characters,
                                     run_pose_request_v2};
#define N_DECODERS (sizeof decoders / sizeof *decoders)

/* Decode an exact-size copy of p[0..n), counting the codec's allocations. */
static sfp_status decode_copy(decode_fn decode, const void *p, size_t n, size_t *mallocs)
{
    unsigned char *c = exact_copy(p, n);
    size_t before = malloc_calls;
    sfp_status s = decode(c, n);
    if (mallocs)
        *mallocs = malloc_calls - before;
    free(c);
    return s;
}

/* One valid encoded sample of each message type, and its decoder. */
typedef struct sample {
    const char *name;
    decode_fn decode;
    sfp_buf frame;
    const unsigned char *payload;
    size_t n;
} sample;

#define N_SAMPLES 9

static void make_samples(sample s[N_SAMPLES])
{
    memset(s, 0, N_SAMPLES * sizeof *s);
    sfp_pose_request named = sample_pose_request(SFP_VIEW_NAMED);
    sfp_pose_request axes = sample_pose_request(SFP_VIEW_AXES);
    sfp_pose_reply reply = sample_pose_reply();
    sfp_mesh_request mreq = sample_mesh_request();
    sfp_mesh_reply mrep = sample_mesh_reply();
    sfp_characters chars = sample_characters();
    s[0].name = "error";
    s[0].decode = run_error;
    sfp_encode_error(&s[0].frame, 1, 404, "unknown character", "no character 'bob'");
    s[0].payload = payload_of(&s[0].frame, SFP_ERROR, 1, &s[0].n);
    s[1].name = "pose (named view)";
    s[1].decode = run_pose_request;
    sfp_encode_pose_request(&s[1].frame, 2, &named);
    s[1].payload = payload_of(&s[1].frame, SFP_POSE, 2, &s[1].n);
    s[2].name = "pose (axes)";
    s[2].decode = run_pose_request;
    sfp_encode_pose_request(&s[2].frame, 3, &axes);
    s[2].payload = payload_of(&s[2].frame, SFP_POSE, 3, &s[2].n);
    s[3].name = "pose reply";
    s[3].decode = run_pose_reply;
    sfp_encode_pose_reply(&s[3].frame, 4, &reply);
    s[3].payload = payload_of(&s[3].frame, SFP_POSE_REPLY, 4, &s[3].n);
    s[4].name = "mesh";
    s[4].decode = run_mesh_request;
    sfp_encode_mesh_request(&s[4].frame, 5, &mreq);
    s[4].payload = payload_of(&s[4].frame, SFP_MESH, 5, &s[4].n);
    s[5].name = "mesh reply";
    s[5].decode = run_mesh_reply;
    sfp_encode_mesh_reply(&s[5].frame, 6, &mrep);
    s[5].payload = payload_of(&s[5].frame, SFP_MESH_REPLY, 6, &s[5].n);
    s[6].name = "characters";
    s[6].decode = run_characters;
    sfp_encode_characters(&s[6].frame, 7, &chars);
    s[6].payload = payload_of(&s[6].frame, SFP_CHARACTERS, 7, &s[6].n);
    for (int k = 0; k < 2; k++) {
        sfp_pose_request v2 = sample_pose_request_v2(k ? SFP_BASE_POSE : SFP_BASE_FPS);
        sample *t = &s[7 + k];
        t->name = k ? "pose v2 (base pose)" : "pose v2 (base FPs)";
        t->decode = run_pose_request_v2;
        sfp_encode_pose_request(&t->frame, 8 + (uint32_t)k, &v2);
        t->payload = payload_of_version(&t->frame, SFP_VERSION_2, SFP_POSE, 8 + (uint32_t)k, &t->n);
    }
}

static void free_samples(sample s[N_SAMPLES])
{
    for (int i = 0; i < N_SAMPLES; i++)
        sfp_buf_free(&s[i].frame);
}

/* ---- Framing ---- */

static void test_list_characters_frame_bytes(void **state)
{
    (void)state;
    /* The example in PROTOCOL.md. */
    static const unsigned char want[16] = {0x53, 0x4b, 0x46, 0x50, 0x01, 0x01, 0x00, 0x00,
                                           0x07, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00};
    sfp_buf b = {0};
    size_t f = sfp_frame_begin(&b, SFP_LIST_CHARACTERS, 7);
    sfp_frame_end(&b, f);
    assert_int_equal(f, 0);
    assert_int_equal(b.len, 16);
    assert_memory_equal(b.data, want, 16);
    sfp_buf_free(&b);
    assert_null(b.data);
}

static void test_error_frame_bytes(void **state)
{
    (void)state;
    /* The second example in PROTOCOL.md. */
    static const unsigned char want[] = {'S', 'K', 'F', 'P', 1, 0xff, 0, 0, 0x78, 0x56, 0x34, 0x12,
                                         9, 0, 0, 0, 0x94, 0x01, 2, 0, 'n', 'o', 1, 0, '!'};
    sfp_buf b = {0};
    sfp_encode_error(&b, 0x12345678, 404, "no", "!");
    assert_int_equal(b.len, sizeof want);
    assert_memory_equal(b.data, want, sizeof want);
    sfp_buf_free(&b);
}

static void test_stream_mesh_request_bytes(void **state)
{
    (void)state;
    /* The third example in PROTOCOL.md: a pose stream frame of a training
     * pose (mesh_format 3), and the request decoding back. */
    static const unsigned char want[] = {'S', 'K', 'F', 'P', 1, 0x03, 0, 0, 3, 0, 0, 0,
                                         6, 0, 0, 0, 1, 0, 'a', 0, 0, 3};
    sfp_buf b = {0};
    sfp_mesh_request m = {str_of("a"), str_of(""), SFP_MESH_DRACO_POINTS};
    sfp_encode_mesh_request(&b, 3, &m);
    assert_int_equal(b.len, sizeof want);
    assert_memory_equal(b.data, want, sizeof want);
    sfp_mesh_request back;
    assert_int_equal(sfp_decode_mesh_request(b.data + 16, b.len - 16, &back), SFP_OK);
    assert_int_equal(back.mesh_format, SFP_MESH_DRACO_POINTS);
    sfp_buf_free(&b);
    /* A stream frame's bytes are opaque, like Draco's: any size goes. */
    sfp_mesh_reply mr = {SFP_MESH_DRACO_POINTS, 3, 5, (const unsigned char *)"DRACO"}, mb;
    sfp_encode_mesh_reply(&b, 1, &mr);
    assert_int_equal(sfp_decode_mesh_reply(b.data + 16, b.len - 16, &mb), SFP_OK);
    assert_int_equal(mb.mesh_format, SFP_MESH_DRACO_POINTS);
    assert_int_equal(mb.mesh_size, 5);
    sfp_buf_free(&b);
}

static void test_header_decode(void **state)
{
    (void)state;
    sfp_buf b = {0};
    size_t f = sfp_frame_begin(&b, SFP_MESH, 0xdeadbeef);
    sfp_put_bytes(&b, "0123456789", 10);
    sfp_frame_end(&b, f);
    sfp_header h;
    for (size_t n = 0; n < SFP_HEADER_SIZE; n++)
        assert_int_equal(sfp_header_decode(b.data, n, 1000, &h), SFP_NEED_MORE);
    assert_int_equal(sfp_header_decode(b.data, 16, 10, &h), SFP_OK);
    assert_int_equal(h.type, SFP_MESH);
    assert_int_equal(h.request_id, 0xdeadbeef);
    assert_int_equal(h.length, 10);
    assert_int_equal(sfp_header_decode(b.data, 16, 9, &h), SFP_TOO_LARGE);
    assert_int_equal(h.request_id, 0xdeadbeef); /* still there to answer with */
    /* The type is not the header's business. */
    b.data[5] = 0x42;
    assert_int_equal(sfp_header_decode(b.data, 16, 10, &h), SFP_OK);
    assert_int_equal(h.type, 0x42);

    /* Versions 2 and 3 (local control, dragged FPs in POSE) are read; 4 is
     * not a version yet. */
    b.data[4] = 2;
    assert_int_equal(sfp_header_decode(b.data, 16, 10, &h), SFP_OK);
    assert_int_equal(h.version, 2);
    b.data[4] = 3;
    assert_int_equal(sfp_header_decode(b.data, 16, 10, &h), SFP_OK);
    b.data[4] = 4;
    assert_int_equal(sfp_header_decode(b.data, 16, 10, &h), SFP_BAD_VERSION);
    assert_int_equal(h.version, 4);
    assert_int_equal(h.request_id, 0xdeadbeef);
    b.data[4] = 0xff;
    assert_int_equal(sfp_header_decode(b.data, 16, 10, &h), SFP_BAD_VERSION);
    b.data[4] = 0;
    assert_int_equal(sfp_header_decode(b.data, 16, 10, &h), SFP_BAD_VERSION);
    b.data[4] = 1;
    for (int i = 0; i < 4; i++) {
        b.data[i] ^= 0x20; /* "sKFP", ... */
        assert_int_equal(sfp_header_decode(b.data, 16, 10, &h), SFP_BAD_MAGIC);
        b.data[i] ^= 0x20;
    }
    /* A length over any 32-bit limit. */
    b.data[12] = b.data[13] = b.data[14] = b.data[15] = 0xff;
    assert_int_equal(sfp_header_decode(b.data, 16, SFP_DEFAULT_MAX_PAYLOAD, &h), SFP_TOO_LARGE);
    assert_int_equal(h.length, UINT32_MAX);
    sfp_buf_free(&b);
}

/* Pipelined frames back to back in one buffer each get their own length. */
static void test_frames_back_to_back(void **state)
{
    (void)state;
    sfp_buf b = {0};
    sfp_mesh_request mreq = sample_mesh_request();
    sfp_encode_mesh_request(&b, 1, &mreq);
    size_t second = b.len;
    size_t f = sfp_frame_begin(&b, SFP_LIST_CHARACTERS, 2);
    sfp_frame_end(&b, f);
    assert_int_equal(f, second);
    sfp_encode_error(&b, 3, 500, "internal", "");
    size_t at = 0;
    uint32_t want_ids[3] = {1, 2, 3};
    uint8_t want_types[3] = {SFP_MESH, SFP_LIST_CHARACTERS, SFP_ERROR};
    for (int i = 0; i < 3; i++) {
        sfp_header h;
        assert_int_equal(sfp_header_decode(b.data + at, b.len - at, 1 << 20, &h), SFP_OK);
        assert_int_equal(h.request_id, want_ids[i]);
        assert_int_equal(h.type, want_types[i]);
        at += SFP_HEADER_SIZE + h.length;
    }
    assert_int_equal(at, b.len);
    sfp_buf_free(&b);
}

static void test_put_primitives(void **state)
{
    (void)state;
    sfp_buf b = {0};
    sfp_put_u8(&b, 0xab);
    sfp_put_u16(&b, 0x1234);
    sfp_put_u32(&b, 0x89abcdef);
    sfp_put_f32(&b, 1.0f);
    sfp_put_str(&b, "hi", 2);
    sfp_put_str(&b, NULL, 5);
    static const unsigned char want[] = {0xab, 0x34, 0x12, 0xef, 0xcd, 0xab, 0x89, 0x00, 0x00,
                                         0x80, 0x3f, 2,    0,    'h',  'i',  0,    0};
    assert_int_equal(b.len, sizeof want);
    assert_memory_equal(b.data, want, sizeof want);
    /* Strings are clipped to what a u16 length can say. */
    size_t big = 70000;
    char *s = malloc(big);
    memset(s, 'x', big);
    b.len = 0;
    sfp_put_str(&b, s, big);
    assert_int_equal(b.len, 2 + SFP_MAX_STRING);
    assert_int_equal(b.data[0], 0xff);
    assert_int_equal(b.data[1], 0xff);
    free(s);
    sfp_buf_free(&b);
}

static void test_buf_allocation_failure(void **state)
{
    (void)state;
    if (!CAN_COUNT_ALLOCATIONS)
        skip();
    sfp_buf b = {0};
    sfp_put_u32(&b, 1);
    assert_false(b.failed);
    size_t len = b.len;
    fail_reallocs = 1;
    unsigned char *big = calloc(1, 4096);
    sfp_put_bytes(&b, big, 4096);
    assert_true(b.failed);
    assert_int_equal(b.len, len);
    assert_int_equal(fail_reallocs, 0);
    /* Once failed, every put is a no-op, even one that would fit. */
    sfp_put_u8(&b, 1);
    sfp_encode_error(&b, 9, 500, "x", "y");
    assert_int_equal(b.len, len);
    assert_true(b.failed);
    free(big);
    sfp_buf_free(&b);
    assert_false(b.failed);
}

static void test_status_messages(void **state)
{
    (void)state;
    for (int s = SFP_OK; s <= SFP_NOMEM; s++) {
        const char *m = sfp_status_message((sfp_status)s);
        assert_non_null(m);
        assert_true(strlen(m) > 1);
        for (int t = SFP_OK; t < s; t++)
            assert_string_not_equal(m, sfp_status_message((sfp_status)t));
    }
    assert_string_equal(sfp_status_message(SFP_TRAILING), "bytes left after the last field");
    assert_non_null(sfp_status_message((sfp_status)999));
}

/* ---- Round trips ---- */

static void test_error_round_trip(void **state)
{
    (void)state;
    sfp_buf b = {0};
    sfp_encode_error(&b, 11, 429, "busy", "too many requests in flight");
    size_t n;
    const unsigned char *p = payload_of(&b, SFP_ERROR, 11, &n);
    sfp_error_msg m;
    assert_int_equal(sfp_decode_error(p, n, &m), SFP_OK);
    assert_int_equal(m.status, 429);
    assert_true(str_is(m.error, "busy"));
    assert_true(str_is(m.detail, "too many requests in flight"));
    sfp_buf_free(&b);
    /* NULL strings are empty ones. */
    sfp_encode_error(&b, 12, 500, NULL, NULL);
    p = payload_of(&b, SFP_ERROR, 12, &n);
    assert_int_equal(n, 6);
    assert_int_equal(sfp_decode_error(p, n, &m), SFP_OK);
    assert_int_equal(m.error.len, 0);
    assert_int_equal(m.detail.len, 0);
    sfp_buf_free(&b);
}

static void check_pose_request_equal(const sfp_pose_request *a, const sfp_pose_request *m)
{
    assert_true(str_is(m->character, "ict-generic"));
    assert_int_equal(m->view_kind, a->view_kind);
    if (a->view_kind == SFP_VIEW_NAMED) {
        assert_true(str_is(m->view_name, "front"));
    } else {
        assert_int_equal(m->view_name.len, 0);
        assert_memory_equal(m->right, a->right, sizeof a->right);
        assert_memory_equal(m->up, a->up, sizeof a->up);
    }
    assert_int_equal(m->method, a->method);
    assert_int_equal(m->mesh_format, a->mesh_format);
    assert_int_equal(m->n_strokes, a->n_strokes);
    for (uint16_t i = 0; i < a->n_strokes; i++) {
        assert_int_equal(m->strokes[i].n, a->strokes[i].n);
        assert_memory_equal(m->strokes[i].uv, a->strokes[i].uv, 2 * sizeof(float) * a->strokes[i].n);
        /* Copied out of the payload into aligned floats. */
        assert_int_equal((uintptr_t)m->strokes[i].uv % _Alignof(float), 0);
    }
    assert_int_equal(m->n_fixed, a->n_fixed);
    for (uint16_t i = 0; i < a->n_fixed; i++) {
        assert_int_equal(m->fixed[i].feature, a->fixed[i].feature);
        assert_memory_equal(m->fixed[i].xyz, a->fixed[i].xyz, sizeof a->fixed[i].xyz);
    }
}

static void test_pose_request_round_trip(void **state)
{
    (void)state;
    for (uint8_t kind = 0; kind < 2; kind++) {
        sfp_pose_request a = sample_pose_request(kind);
        sfp_buf b = {0};
        sfp_encode_pose_request(&b, 100 + kind, &a);
        size_t n;
        const unsigned char *p = payload_of(&b, SFP_POSE, 100 + kind, &n);
        /* An odd offset: decoding must not rely on the payload's alignment. */
        unsigned char *odd = malloc(n + 1);
        memcpy(odd + 1, p, n);
        sfp_pose_request m;
        size_t before = malloc_calls;
        assert_int_equal(sfp_decode_pose_request(odd + 1, n, &m), SFP_OK);
        if (CAN_COUNT_ALLOCATIONS)
            assert_int_equal(malloc_calls - before, 1); /* one block */
        check_pose_request_equal(&a, &m);
        sfp_pose_request_free(&m);
        assert_null(m.storage_);
        free(odd);
        sfp_buf_free(&b);
    }
}

static void test_pose_request_empty(void **state)
{
    (void)state;
    /* No strokes, no FPs: valid for the codec (the poser decides), nothing allocated. */
    sfp_pose_request a = {0};
    a.view_kind = SFP_VIEW_NAMED;
    sfp_buf b = {0};
    sfp_encode_pose_request(&b, 1, &a);
    size_t n;
    const unsigned char *p = payload_of(&b, SFP_POSE, 1, &n);
    assert_int_equal(n, 2 + 1 + 2 + 1 + 1 + 2 + 2);
    sfp_pose_request m;
    assert_int_equal(sfp_decode_pose_request(p, n, &m), SFP_OK);
    assert_int_equal(m.character.len, 0);
    assert_int_equal(m.n_strokes, 0);
    assert_null(m.strokes);
    assert_null(m.fixed);
    assert_null(m.storage_);
    sfp_pose_request_free(&m);
    sfp_buf_free(&b);
}

static void test_pose_reply_round_trip(void **state)
{
    (void)state;
    sfp_pose_reply a = sample_pose_reply();
    sfp_buf b = {0};
    sfp_encode_pose_reply(&b, 77, &a);
    size_t n;
    const unsigned char *p = payload_of(&b, SFP_POSE_REPLY, 77, &n);
    sfp_pose_reply m;
    size_t before = malloc_calls;
    assert_int_equal(sfp_decode_pose_reply(p, n, &m), SFP_OK);
    if (CAN_COUNT_ALLOCATIONS)
        assert_int_equal(malloc_calls - before, 1);
    assert_int_equal(m.component, 3);
    assert_int_equal(m.n_features, 4);
    assert_memory_equal(m.fps, a.fps, 12 * sizeof(float));
    assert_memory_equal(m.stage_ms, a.stage_ms, sizeof a.stage_ms);
    assert_int_equal(m.n_strokes, 3);
    for (int s = 0; s < 3; s++) {
        assert_int_equal(m.strokes[s].n_points, a.strokes[s].n_points);
        assert_int_equal(m.strokes[s].n_placed, a.strokes[s].n_placed);
        for (uint32_t i = 0; i < a.strokes[s].n_points; i++)
            assert_int_equal(m.strokes[s].point_feature[i], a.strokes[s].point_feature[i]);
        for (uint16_t i = 0; i < a.strokes[s].n_placed; i++) {
            assert_int_equal(m.strokes[s].placed[i].feature, a.strokes[s].placed[i].feature);
            assert_memory_equal(m.strokes[s].placed[i].uv, a.strokes[s].placed[i].uv, 8);
        }
    }
    assert_null(m.strokes[2].point_feature);
    assert_null(m.strokes[2].placed);
    assert_int_equal(m.mesh_format, SFP_MESH_RAW);
    assert_int_equal(m.mesh_size, sizeof raw_mesh);
    assert_ptr_equal(m.mesh, p + n - sizeof raw_mesh); /* zero copy */
    assert_memory_equal(m.mesh, raw_mesh, sizeof raw_mesh);
    sfp_pose_reply_free(&m);
    sfp_buf_free(&b);
}

static void test_mesh_round_trips(void **state)
{
    (void)state;
    sfp_mesh_request a = sample_mesh_request();
    sfp_buf b = {0};
    sfp_encode_mesh_request(&b, 5, &a);
    size_t n;
    const unsigned char *p = payload_of(&b, SFP_MESH, 5, &n);
    sfp_mesh_request m;
    assert_int_equal(sfp_decode_mesh_request(p, n, &m), SFP_OK);
    assert_true(str_is(m.character, "ict-identity-b"));
    assert_true(str_is(m.pose, "smile"));
    assert_int_equal(m.mesh_format, SFP_MESH_RAW);
    sfp_buf_free(&b);

    sfp_mesh_reply ra = sample_mesh_reply();
    sfp_encode_mesh_reply(&b, 6, &ra);
    p = payload_of(&b, SFP_MESH_REPLY, 6, &n);
    sfp_mesh_reply mr;
    assert_int_equal(sfp_decode_mesh_reply(p, n, &mr), SFP_OK);
    assert_int_equal(mr.mesh_format, SFP_MESH_DRACO);
    assert_int_equal(mr.n_vertices, 9409);
    assert_int_equal(mr.mesh_size, 5);
    assert_ptr_equal(mr.mesh, p + 9);
    assert_memory_equal(mr.mesh, "DRACO", 5);
    sfp_buf_free(&b);

    /* A raw mesh says exactly n_vertices × 12 bytes. */
    sfp_mesh_reply raw = {SFP_MESH_RAW, 2, sizeof raw_mesh, raw_mesh};
    sfp_encode_mesh_reply(&b, 8, &raw);
    p = payload_of(&b, SFP_MESH_REPLY, 8, &n);
    assert_int_equal(sfp_decode_mesh_reply(p, n, &mr), SFP_OK);
    assert_int_equal(mr.n_vertices, 2);
    assert_memory_equal(mr.mesh, raw_mesh, sizeof raw_mesh);
    sfp_buf_free(&b);
}

static void test_characters_round_trip(void **state)
{
    (void)state;
    sfp_characters a = sample_characters();
    sfp_buf b = {0};
    sfp_encode_characters(&b, 3, &a);
    size_t n;
    const unsigned char *p = payload_of(&b, SFP_CHARACTERS, 3, &n);
    sfp_characters m;
    size_t before = malloc_calls;
    assert_int_equal(sfp_decode_characters(p, n, &m), SFP_OK);
    if (CAN_COUNT_ALLOCATIONS)
        assert_int_equal(malloc_calls - before, 1);
    assert_int_equal(m.n, 2);
    for (int c = 0; c < 2; c++) {
        const sfp_character *x = &a.characters[c], *y = &m.characters[c];
        assert_int_equal(y->id.len, x->id.len);
        assert_memory_equal(y->id.s, x->id.s, x->id.len);
        assert_int_equal(y->n_vertices, x->n_vertices);
        assert_int_equal(y->n_faces, x->n_faces);
        assert_int_equal(y->n_features, x->n_features);
        for (uint16_t i = 0; i < x->n_features; i++) {
            assert_int_equal(y->features[i].flags, x->features[i].flags);
            assert_int_equal(y->features[i].id.len, x->features[i].id.len);
            assert_memory_equal(y->features[i].id.s, x->features[i].id.s, x->features[i].id.len);
            assert_int_equal(y->features[i].name.len, x->features[i].name.len);
            assert_memory_equal(y->features[i].group.s, x->features[i].group.s,
                                x->features[i].group.len);
        }
        assert_int_equal(y->n_poses, x->n_poses);
        for (uint16_t i = 0; i < x->n_poses; i++) {
            assert_int_equal(y->poses[i].len, x->poses[i].len);
            assert_memory_equal(y->poses[i].s, x->poses[i].s, x->poses[i].len);
        }
    }
    assert_true(str_is(m.characters[0].features[0].name, "lip_corner_r"));
    assert_true(str_is(m.characters[1].poses[0], "neutral"));
    sfp_characters_free(&m);
    sfp_buf_free(&b);

    /* No characters at all. */
    sfp_characters none = {0};
    sfp_encode_characters(&b, 4, &none);
    p = payload_of(&b, SFP_CHARACTERS, 4, &n);
    assert_int_equal(n, 2);
    assert_int_equal(sfp_decode_characters(p, n, &m), SFP_OK);
    assert_int_equal(m.n, 0);
    assert_null(m.characters);
    sfp_characters_free(&m);
    sfp_buf_free(&b);
}

/* Elements of the smallest encoded size are not mistaken for truncation:
 * the count checks must not ask more bytes per element than the layout does. */
static void test_minimal_elements(void **state)
{
    (void)state;
    sfp_buf b = {0};
    size_t n;
    const unsigned char *p;
    sfp_stroke empty_strokes[5] = {{0, NULL}};
    sfp_pose_request r = {0};
    r.n_strokes = 5;
    r.strokes = empty_strokes;
    sfp_encode_pose_request(&b, 1, &r);
    p = payload_of(&b, SFP_POSE, 1, &n);
    sfp_pose_request mr;
    assert_int_equal(sfp_decode_pose_request(p, n, &mr), SFP_OK);
    assert_int_equal(mr.n_strokes, 5);
    assert_int_equal(mr.strokes[4].n, 0);
    assert_null(mr.strokes[4].uv);
    sfp_pose_request_free(&mr);
    sfp_buf_free(&b);

    sfp_stroke_labels empty_labels[5] = {{0, NULL, 0, NULL}};
    sfp_pose_reply q = {0};
    q.n_strokes = 5;
    q.strokes = empty_labels;
    sfp_encode_pose_reply(&b, 2, &q);
    p = payload_of(&b, SFP_POSE_REPLY, 2, &n);
    sfp_pose_reply mq;
    assert_int_equal(sfp_decode_pose_reply(p, n, &mq), SFP_OK);
    assert_int_equal(mq.n_strokes, 5);
    assert_null(mq.fps);
    assert_null(mq.mesh);
    sfp_pose_reply_free(&mq);
    sfp_buf_free(&b);

    sfp_feature features[3] = {{{0}, {0}, {0}, 0}};
    sfp_str poses[3] = {{0}};
    sfp_character chars[5] = {{{0}, 0, 0, 0, NULL, 0, NULL}};
    chars[4] = (sfp_character){{0}, 0, 0, 3, features, 3, poses};
    sfp_characters c = {5, chars, NULL};
    sfp_encode_characters(&b, 3, &c);
    p = payload_of(&b, SFP_CHARACTERS, 3, &n);
    assert_int_equal(n, 2 + 4 * 14 + 14 + 3 * 7 + 3 * 2);
    sfp_characters mc;
    assert_int_equal(sfp_decode_characters(p, n, &mc), SFP_OK);
    assert_int_equal(mc.n, 5);
    assert_int_equal(mc.characters[4].n_features, 3);
    assert_int_equal(mc.characters[4].n_poses, 3);
    assert_int_equal(mc.characters[4].poses[2].len, 0);
    sfp_characters_free(&mc);
    sfp_buf_free(&b);
}

/* ---- Refusals ---- */

static void test_strict_prefixes_truncated(void **state)
{
    (void)state;
    sample s[N_SAMPLES];
    make_samples(s);
    for (int i = 0; i < N_SAMPLES; i++) {
        size_t mallocs;
        assert_int_equal(decode_copy(s[i].decode, s[i].payload, s[i].n, NULL), SFP_OK);
        for (size_t k = 0; k < s[i].n; k++) {
            sfp_status st = decode_copy(s[i].decode, s[i].payload, k, &mallocs);
            if (st != SFP_TRUNCATED)
                fail_msg("%s: prefix of %zu of %zu bytes: %s", s[i].name, k, s[i].n,
                         sfp_status_message(st));
            assert_int_equal(mallocs, 0);
        }
        /* No payload at all, not even a buffer. */
        assert_int_equal(s[i].decode(NULL, 0), SFP_TRUNCATED);
    }
    free_samples(s);
}

static void test_trailing_byte(void **state)
{
    (void)state;
    sample s[N_SAMPLES];
    make_samples(s);
    for (int i = 0; i < N_SAMPLES; i++) {
        unsigned char *longer = malloc(s[i].n + 1);
        memcpy(longer, s[i].payload, s[i].n);
        longer[s[i].n] = 0;
        size_t mallocs;
        sfp_status st = decode_copy(s[i].decode, longer, s[i].n + 1, &mallocs);
        if (st != SFP_TRAILING)
            fail_msg("%s + 1 byte: %s", s[i].name, sfp_status_message(st));
        assert_int_equal(mallocs, 0);
        free(longer);
    }
    free_samples(s);
}

/* Replace the one float32 with value `from` in p (it must occur once). */
static void replace_float(unsigned char *p, size_t n, float from, float to)
{
    unsigned char a[4], b[4];
    memcpy(a, &from, 4); /* the wire is little-endian, as is every host we build on */
    memcpy(b, &to, 4);
    size_t found = 0, at = 0;
    for (size_t i = 0; i + 4 <= n; i++)
        if (memcmp(p + i, a, 4) == 0)
            found++, at = i;
    assert_int_equal(found, 1);
    memcpy(p + at, b, 4);
}

/* Decode the payload of frame b with the float `marker` replaced by each
 * non-finite value: every one must be SFP_BAD_VALUE. */
static void expect_non_finite_refused(const sfp_buf *b, decode_fn decode, float marker,
                                      const char *where)
{
    const float bad[] = {NAN, -NAN, INFINITY, -INFINITY};
    const unsigned char *p = b->data + SFP_HEADER_SIZE;
    size_t n = b->len - SFP_HEADER_SIZE;
    assert_int_equal(decode_copy(decode, p, n, NULL), SFP_OK);
    for (int i = 0; i < 4; i++) {
        unsigned char *c = exact_copy(p, n);
        replace_float(c, n, marker, bad[i]);
        size_t mallocs;
        sfp_status st = decode_copy(decode, c, n, &mallocs);
        if (st != SFP_BAD_VALUE)
            fail_msg("%s = %g: %s", where, (double)bad[i], sfp_status_message(st));
        assert_int_equal(mallocs, 0);
        free(c);
    }
}

static void test_non_finite_floats(void **state)
{
    (void)state;
    const float marker = 12345.678f;
    sfp_buf b = {0};
    /* Pose request: a stroke point, an axis, a fixed FP. */
    float uv[4] = {1, 2, 3, marker};
    sfp_stroke stroke = {2, uv};
    sfp_fixed_fp fixed = {3, {0, 0, 0}};
    sfp_pose_request r = {0};
    r.view_kind = SFP_VIEW_AXES;
    r.right[0] = 1;
    r.up[1] = 1;
    r.n_strokes = 1;
    r.strokes = &stroke;
    r.n_fixed = 1;
    r.fixed = &fixed;
    sfp_encode_pose_request(&b, 1, &r);
    expect_non_finite_refused(&b, run_pose_request, marker, "stroke v");
    sfp_buf_free(&b);
    uv[3] = 0;
    r.up[2] = marker;
    sfp_encode_pose_request(&b, 1, &r);
    expect_non_finite_refused(&b, run_pose_request, marker, "up z");
    sfp_buf_free(&b);
    r.up[2] = 0;
    fixed.xyz[1] = marker;
    sfp_encode_pose_request(&b, 1, &r);
    expect_non_finite_refused(&b, run_pose_request, marker, "fixed y");
    sfp_buf_free(&b);

    /* Pose reply: an FP, a stage time, a placed FP. */
    float fps[3] = {marker, 0, 0};
    sfp_placed placed = {0, {0, 0}};
    int16_t label = 0;
    sfp_stroke_labels labels = {1, &label, 1, &placed};
    sfp_pose_reply p = {0};
    p.n_features = 1;
    p.fps = fps;
    p.n_strokes = 1;
    p.strokes = &labels;
    sfp_encode_pose_reply(&b, 1, &p);
    expect_non_finite_refused(&b, run_pose_reply, marker, "fps[0]");
    sfp_buf_free(&b);
    fps[0] = 0;
    p.stage_ms[3] = marker;
    sfp_encode_pose_reply(&b, 1, &p);
    expect_non_finite_refused(&b, run_pose_reply, marker, "stage_ms[3]");
    sfp_buf_free(&b);
    p.stage_ms[3] = 0;
    placed.uv[0] = marker;
    sfp_encode_pose_reply(&b, 1, &p);
    expect_non_finite_refused(&b, run_pose_reply, marker, "placed u");
    sfp_buf_free(&b);
}

/* Encode with `encode` (the encoders write what they are given) and expect
 * the decoder to refuse it as SFP_BAD_VALUE. */
static void expect_bad_value(const sfp_buf *b, decode_fn decode, const char *what)
{
    size_t mallocs;
    sfp_status st = decode_copy(decode, b->data + SFP_HEADER_SIZE, b->len - SFP_HEADER_SIZE,
                                &mallocs);
    if (st != SFP_BAD_VALUE)
        fail_msg("%s: %s", what, sfp_status_message(st));
    assert_int_equal(mallocs, 0);
}

static void test_pose_request_bad_values(void **state)
{
    (void)state;
    sfp_buf b = {0};
    sfp_pose_request r = sample_pose_request(SFP_VIEW_NAMED);
    r.view_kind = 2;
    sfp_encode_pose_request(&b, 1, &r);
    expect_bad_value(&b, run_pose_request, "view_kind 2");
    sfp_buf_free(&b);
    r = sample_pose_request(SFP_VIEW_AXES);
    r.method = 2;
    sfp_encode_pose_request(&b, 1, &r);
    expect_bad_value(&b, run_pose_request, "method 2");
    sfp_buf_free(&b);
    r = sample_pose_request(SFP_VIEW_NAMED);
    r.mesh_format = 5; /* past SFP_MESH_WEIGHTS */
    sfp_encode_pose_request(&b, 1, &r);
    expect_bad_value(&b, run_pose_request, "mesh_format 5");
    sfp_buf_free(&b);
    /* No mesh wanted is fine in a pose request. */
    r.mesh_format = SFP_MESH_NONE;
    sfp_encode_pose_request(&b, 1, &r);
    assert_int_equal(run_pose_request(b.data + 16, b.len - 16), SFP_OK);
    sfp_buf_free(&b);
}

static void test_other_bad_values(void **state)
{
    (void)state;
    sfp_buf b = {0};
    /* Mesh request: a mesh must be asked for in a known format. */
    sfp_mesh_request mq = sample_mesh_request();
    const uint8_t bad_formats[] = {SFP_MESH_NONE, 5, 255};
    for (int i = 0; i < 3; i++) {
        mq.mesh_format = bad_formats[i];
        sfp_encode_mesh_request(&b, 1, &mq);
        expect_bad_value(&b, run_mesh_request, "mesh request format");
        sfp_buf_free(&b);
    }
    /* Mesh reply: format, and the size a format implies. */
    sfp_mesh_reply mr = {5, 0, 0, NULL};
    sfp_encode_mesh_reply(&b, 1, &mr);
    expect_bad_value(&b, run_mesh_reply, "mesh reply format 5");
    sfp_buf_free(&b);
    mr = (sfp_mesh_reply){SFP_MESH_NONE, 0, 5, (const unsigned char *)"DRACO"};
    sfp_encode_mesh_reply(&b, 1, &mr);
    expect_bad_value(&b, run_mesh_reply, "no mesh with bytes");
    sfp_buf_free(&b);
    mr = (sfp_mesh_reply){SFP_MESH_RAW, 3, sizeof raw_mesh, raw_mesh};
    sfp_encode_mesh_reply(&b, 1, &mr);
    expect_bad_value(&b, run_mesh_reply, "raw mesh of 24 bytes for 3 vertices");
    sfp_buf_free(&b);
    mr = (sfp_mesh_reply){SFP_MESH_RAW, 1, 10, raw_mesh};
    sfp_encode_mesh_reply(&b, 1, &mr);
    expect_bad_value(&b, run_mesh_reply, "raw mesh of 10 bytes");
    sfp_buf_free(&b);

    /* Pose reply: labels and placed FPs must name FPs of the table. */
    sfp_pose_reply p = sample_pose_reply();
    int16_t *labels0 = p.strokes[0].point_feature;
    const int16_t bad_labels[] = {-2, 4, INT16_MIN};
    for (int i = 0; i < 3; i++) {
        int16_t keep = labels0[1];
        labels0[1] = bad_labels[i];
        sfp_encode_pose_reply(&b, 1, &p);
        expect_bad_value(&b, run_pose_reply, "point label");
        sfp_buf_free(&b);
        labels0[1] = keep;
    }
    sfp_placed *placed1 = p.strokes[1].placed;
    placed1[0].feature = 4;
    sfp_encode_pose_reply(&b, 1, &p);
    expect_bad_value(&b, run_pose_reply, "placed feature");
    sfp_buf_free(&b);
    placed1[0].feature = 2;
    p.mesh_format = 5;
    sfp_encode_pose_reply(&b, 1, &p);
    expect_bad_value(&b, run_pose_reply, "pose reply format 5");
    sfp_buf_free(&b);
    p.mesh_format = SFP_MESH_RAW;
    p.mesh_size = 23;
    sfp_encode_pose_reply(&b, 1, &p);
    expect_bad_value(&b, run_pose_reply, "raw mesh of 23 bytes");
    sfp_buf_free(&b);
    p.mesh_format = SFP_MESH_NONE;
    p.mesh_size = 24;
    sfp_encode_pose_reply(&b, 1, &p);
    expect_bad_value(&b, run_pose_reply, "no mesh with bytes");
    sfp_buf_free(&b);

    /* Characters: only the defined FP flags. */
    sfp_characters c = sample_characters();
    c.characters[0].features[1].flags = 4;
    sfp_encode_characters(&b, 1, &c);
    expect_bad_value(&b, run_characters, "FP flags 4");
    sfp_buf_free(&b);

    /* Error: an HTTP error status. */
    const uint16_t statuses[] = {0, 200, 399, 600, 65535};
    for (int i = 0; i < 5; i++) {
        sfp_encode_error(&b, 1, statuses[i], "e", "d");
        expect_bad_value(&b, run_error, "error status");
        sfp_buf_free(&b);
    }
}

/* A payload built field by field. */
static void expect_truncated_without_allocating(const sfp_buf *b, decode_fn decode,
                                                const char *what)
{
    size_t mallocs;
    sfp_status st = decode_copy(decode, b->data, b->len, &mallocs);
    if (st != SFP_TRUNCATED)
        fail_msg("%s: %s", what, sfp_status_message(st));
    assert_int_equal(mallocs, 0);
}

static void test_huge_counts(void **state)
{
    (void)state;
    sfp_buf b = {0};
    /* A pose request whose stroke claims 2^32 - 1 points (and one that would
     * overflow a 32-bit n × 8). */
    const uint32_t claims[] = {UINT32_MAX, 0x20000000u, 3};
    for (int i = 0; i < 3; i++) {
        sfp_put_str(&b, "c", 1);
        sfp_put_u8(&b, SFP_VIEW_NAMED);
        sfp_put_str(&b, "front", 5);
        sfp_put_u8(&b, 0);
        sfp_put_u8(&b, 0);
        sfp_put_u16(&b, 1);
        sfp_put_u32(&b, claims[i]);
        for (int k = 0; k < 5; k++) /* 2.5 points */
            sfp_put_f32(&b, 1.0f);
        sfp_put_u16(&b, 0);
        expect_truncated_without_allocating(&b, run_pose_request, "stroke points");
        b.len = 0;
    }
    /* 65535 strokes with nothing behind them. */
    sfp_put_str(&b, "c", 1);
    sfp_put_u8(&b, SFP_VIEW_NAMED);
    sfp_put_str(&b, "", 0);
    sfp_put_u8(&b, 0);
    sfp_put_u8(&b, 0);
    sfp_put_u16(&b, 65535);
    expect_truncated_without_allocating(&b, run_pose_request, "65535 strokes");
    b.len = 0;

    /* A pose reply: 65535 FPs, then a stroke of 2^32 - 1 labels, then
     * 65535 placed FPs, then a 4 GiB mesh. */
    sfp_put_u16(&b, 0);
    sfp_put_u16(&b, 65535);
    sfp_put_f32(&b, 1.0f);
    expect_truncated_without_allocating(&b, run_pose_reply, "65535 FPs");
    b.len = 0;
    for (int stage = 0; stage < 3; stage++) {
        sfp_put_u16(&b, 0);
        sfp_put_u16(&b, 1);
        for (int k = 0; k < 3 + 4; k++)
            sfp_put_f32(&b, 0.0f);
        sfp_put_u16(&b, 1);
        sfp_put_u32(&b, stage == 0 ? UINT32_MAX : 1);
        sfp_put_u16(&b, 0); /* a label, or (stage 0) what is left of 2^32 - 1 */
        if (stage == 1) {
            sfp_put_u16(&b, 65535);
            sfp_put_u16(&b, 0);
            sfp_put_f32(&b, 0.0f);
            sfp_put_f32(&b, 0.0f);
        }
        if (stage == 2) {
            sfp_put_u16(&b, 0);
            sfp_put_u8(&b, SFP_MESH_DRACO);
            sfp_put_u32(&b, UINT32_MAX);
            sfp_put_bytes(&b, "DRACO", 5);
        }
        expect_truncated_without_allocating(&b, run_pose_reply, "pose reply counts");
        b.len = 0;
    }

    /* A mesh reply claiming 4 GiB. */
    sfp_put_u8(&b, SFP_MESH_DRACO);
    sfp_put_u32(&b, 1);
    sfp_put_u32(&b, UINT32_MAX);
    sfp_put_bytes(&b, "DRACO", 5);
    expect_truncated_without_allocating(&b, run_mesh_reply, "mesh of 4 GiB");
    b.len = 0;

    /* Characters: 65535 of them, then one with 65535 features, then 65535 poses. */
    sfp_put_u16(&b, 65535);
    sfp_put_str(&b, "a", 1);
    expect_truncated_without_allocating(&b, run_characters, "65535 characters");
    b.len = 0;
    for (int stage = 0; stage < 2; stage++) {
        sfp_put_u16(&b, 1);
        sfp_put_str(&b, "a", 1);
        sfp_put_u32(&b, 1);
        sfp_put_u32(&b, 1);
        sfp_put_u16(&b, stage == 0 ? 65535 : 0);
        if (stage == 1)
            sfp_put_u16(&b, 65535);
        sfp_put_str(&b, "x", 1);
        expect_truncated_without_allocating(&b, run_characters, "character counts");
        b.len = 0;
    }

    /* A string claiming 65535 bytes. */
    sfp_put_u16(&b, 404);
    sfp_put_u16(&b, 65535);
    sfp_put_bytes(&b, "abc", 3);
    expect_truncated_without_allocating(&b, run_error, "long string");
    sfp_buf_free(&b);
}

/* ---- Version 2: local control in POSE ---- */

/* The version-2 example in PROTOCOL.md, and the version-1 frame it extends. */
static const unsigned char v2_example[] = {
    0x53, 0x4b, 0x46, 0x50, 0x02, 0x02, 0x00, 0x00, 0x05, 0x00, 0x00, 0x00, 0x31, 0x00, 0x00, 0x00,
    0x01, 0x00, 0x61, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x01, 0x00, 0x03, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x80, 0x3f, 0x00, 0x00,
    0x00, 0x00,
    0x02, 0x01, 0x05, 0x00, 0x73, 0x6d, 0x69, 0x6c, 0x65,
    0x01, 0x00, 0x05, 0x00, 0x01, 0x00, 0x06, 0x00, 0x62, 0x72, 0x6f, 0x77, 0x5f, 0x72};
#define V1_PAYLOAD_OF_EXAMPLE 26 /* the example's payload without its last 23 bytes */

static void test_pose_request_v2_frame_bytes(void **state)
{
    (void)state;
    static sfp_fixed_fp fixed = {3, {0.0f, 1.0f, 0.0f}};
    static uint16_t pin = 5;
    static sfp_str region;
    region = str_of("brow_r");
    sfp_pose_request r = {0};
    r.character = str_of("a");
    r.n_fixed = 1;
    r.fixed = &fixed;
    /* Without local control: the version-1 frame, byte for byte. */
    assert_int_equal(sfp_pose_request_version(&r), SFP_VERSION);
    sfp_buf b = {0};
    sfp_encode_pose_request(&b, 5, &r);
    assert_int_equal(b.len, SFP_HEADER_SIZE + V1_PAYLOAD_OF_EXAMPLE);
    static const unsigned char v1_header[16] = {0x53, 0x4b, 0x46, 0x50, 0x01, 0x02, 0, 0,
                                                5, 0, 0, 0, 0x1a, 0, 0, 0};
    assert_memory_equal(b.data, v1_header, 16);
    assert_memory_equal(b.data + 16, v2_example + 16, V1_PAYLOAD_OF_EXAMPLE);
    sfp_buf_free(&b);

    r.rest = SFP_REST_KEEP;
    r.base_kind = SFP_BASE_POSE;
    r.base_pose = str_of("smile");
    r.n_pins = 1;
    r.pins = &pin;
    r.n_pin_regions = 1;
    r.pin_regions = &region;
    assert_int_equal(sfp_pose_request_version(&r), SFP_VERSION_2);
    sfp_encode_pose_request(&b, 5, &r);
    assert_int_equal(b.len, sizeof v2_example);
    assert_memory_equal(b.data, v2_example, sizeof v2_example);
    size_t n;
    const unsigned char *p = payload_of_version(&b, SFP_VERSION_2, SFP_POSE, 5, &n);
    assert_int_equal(n, 49);
    sfp_pose_request m;
    assert_int_equal(sfp_decode_pose_request_version(p, n, SFP_VERSION_2, &m), SFP_OK);
    assert_true(str_is(m.character, "a"));
    assert_int_equal(m.n_fixed, 1);
    assert_int_equal(m.fixed[0].feature, 3);
    assert_true(m.fixed[0].xyz[1] == 1.0f);
    assert_int_equal(m.rest, SFP_REST_KEEP);
    assert_int_equal(m.base_kind, SFP_BASE_POSE);
    assert_true(str_is(m.base_pose, "smile"));
    assert_int_equal(m.n_base, 0);
    assert_null(m.base_fps);
    assert_int_equal(m.n_pins, 1);
    assert_int_equal(m.pins[0], 5);
    assert_int_equal(m.n_pin_regions, 1);
    assert_true(str_is(m.pin_regions[0], "brow_r"));
    sfp_pose_request_free(&m);
    sfp_buf_free(&b);
}

/* Version 3: dragged FPs after version 2's fields, written only when there
 * are some; a version-2 reader refuses the extra bytes; every truncation of
 * the version-3 payload is refused. */
static void test_pose_request_v3_dragged(void **state)
{
    (void)state;
    sfp_dragged_fp d[2] = {{.feature = 22, .uv = {2.5f, -4.25f}}, {.feature = 0, .uv = {-1, 1}}};
    sfp_pose_request r = {.view_kind = SFP_VIEW_NAMED, .view_name = str_of("front"),
                          .n_dragged = 2, .dragged = d, .rest = SFP_REST_KEEP};
    assert_int_equal(sfp_pose_request_version(&r), SFP_VERSION_3);
    sfp_buf b = {0};
    sfp_encode_pose_request(&b, 9, &r);
    assert_int_equal(b.data[4], SFP_VERSION_3);
    size_t n;
    const unsigned char *p = payload_of_version(&b, SFP_VERSION_3, SFP_POSE, 9, &n);
    sfp_pose_request m;
    assert_int_equal(sfp_decode_pose_request_version(p, n, SFP_VERSION_3, &m), SFP_OK);
    assert_int_equal(m.n_dragged, 2);
    assert_int_equal(m.dragged[0].feature, 22);
    assert_true(m.dragged[0].uv[1] == -4.25f);
    assert_int_equal(m.dragged[1].feature, 0);
    assert_int_equal(m.rest, SFP_REST_KEEP);
    sfp_pose_request_free(&m);
    assert_int_equal(sfp_decode_pose_request_version(p, n, SFP_VERSION_2, &m), SFP_TRAILING);
    for (size_t k = 0; k < n; k++) {
        unsigned char *cut = malloc(k ? k : 1);
        memcpy(cut, p, k);
        assert_int_not_equal(sfp_decode_pose_request_version(cut, k, SFP_VERSION_3, &m), SFP_OK);
        free(cut);
    }
    sfp_buf_free(&b);
    /* Without drags, the lower version as before. */
    r.n_dragged = 0;
    assert_int_equal(sfp_pose_request_version(&r), SFP_VERSION_2);
    r.rest = 0;
    assert_int_equal(sfp_pose_request_version(&r), SFP_VERSION);
    assert_int_equal(sfp_decode_pose_request_version(NULL, 0, SFP_VERSION_MAX + 1, &m),
                     SFP_BAD_VERSION);
}

static void test_pose_request_v2_round_trip(void **state)
{
    (void)state;
    for (uint8_t kind = SFP_BASE_POSE; kind <= SFP_BASE_FPS; kind++) {
        sfp_pose_request a = sample_pose_request_v2(kind);
        sfp_buf b = {0};
        sfp_encode_pose_request(&b, 200 + kind, &a);
        size_t n;
        const unsigned char *p = payload_of_version(&b, SFP_VERSION_2, SFP_POSE, 200 + kind, &n);
        unsigned char *odd = malloc(n + 1);
        memcpy(odd + 1, p, n);
        sfp_pose_request m;
        size_t before = malloc_calls;
        assert_int_equal(sfp_decode_pose_request_version(odd + 1, n, SFP_VERSION_2, &m), SFP_OK);
        if (CAN_COUNT_ALLOCATIONS)
            assert_int_equal(malloc_calls - before, 1); /* still one block */
        check_pose_request_equal(&a, &m);
        assert_int_equal(m.rest, SFP_REST_KEEP);
        assert_int_equal(m.base_kind, kind);
        if (kind == SFP_BASE_POSE) {
            assert_true(str_is(m.base_pose, "smile"));
            assert_int_equal(m.n_base, 0);
        } else {
            assert_int_equal(m.base_pose.len, 0);
            assert_int_equal(m.n_base, 3);
            assert_memory_equal(m.base_fps, a.base_fps, 9 * sizeof(float));
            assert_int_equal((uintptr_t)m.base_fps % _Alignof(float), 0);
        }
        assert_int_equal(m.n_pins, 2);
        assert_int_equal(m.pins[0], 2);
        assert_int_equal(m.pins[1], 45);
        assert_int_equal((uintptr_t)m.pins % _Alignof(uint16_t), 0);
        assert_int_equal(m.n_pin_regions, 2);
        assert_true(str_is(m.pin_regions[0], "brow_r"));
        assert_true(str_is(m.pin_regions[1], "mouth"));
        /* Encoded again: the same frame. */
        sfp_buf again = {0};
        sfp_encode_pose_request(&again, 200 + kind, &m);
        assert_int_equal(again.len, b.len);
        assert_memory_equal(again.data, b.data, b.len);
        sfp_buf_free(&again);
        sfp_pose_request_free(&m);
        assert_null(m.storage_);
        /* Read as the other version: a version-2 payload has bytes after a
         * version-1 one and lacks a version-3 one's; no version but 1 to 3
         * is a layout. */
        size_t mallocs;
        assert_int_equal(decode_copy(run_pose_request, odd + 1, n, &mallocs), SFP_TRAILING);
        assert_int_equal(mallocs, 0);
        assert_int_not_equal(sfp_decode_pose_request_version(odd + 1, n, SFP_VERSION_3, &m), SFP_OK);
        assert_null(m.storage_);
        const uint8_t versions[] = {0, 4, 255};
        for (int i = 0; i < 3; i++) {
            assert_int_equal(sfp_decode_pose_request_version(odd + 1, n, versions[i], &m),
                             SFP_BAD_VERSION);
            assert_null(m.storage_);
        }
        free(odd);
        sfp_buf_free(&b);
    }
    /* Each field alone makes a version-2 frame. */
    for (int field = 0; field < 4; field++) {
        sfp_pose_request a = {0};
        uint16_t pin = 1;
        sfp_str region = str_of("mouth");
        a.rest = field == 0 ? SFP_REST_INFER : 0;
        a.base_kind = field == 1 ? SFP_BASE_POSE : 0;
        if (field == 2)
            a.n_pins = 1, a.pins = &pin;
        if (field == 3)
            a.n_pin_regions = 1, a.pin_regions = &region;
        assert_int_equal(sfp_pose_request_version(&a), SFP_VERSION_2);
        sfp_buf b = {0};
        sfp_encode_pose_request(&b, 1, &a);
        size_t n;
        const unsigned char *p = payload_of_version(&b, SFP_VERSION_2, SFP_POSE, 1, &n);
        assert_int_equal(run_pose_request_v2(p, n), SFP_OK);
        sfp_buf_free(&b);
    }
}

/* Old clients' frames: decoded as before, whichever way the server calls the
 * decoder, and a version-2 frame with every local-control field at its
 * default says the same. */
static void test_pose_request_old_frames(void **state)
{
    (void)state;
    for (uint8_t kind = 0; kind < 2; kind++) {
        sfp_pose_request a = sample_pose_request(kind);
        sfp_buf b = {0};
        sfp_encode_pose_request(&b, 1, &a);
        size_t n;
        const unsigned char *p = payload_of(&b, SFP_POSE, 1, &n);
        sfp_pose_request m1, mv, m2;
        assert_int_equal(sfp_decode_pose_request(p, n, &m1), SFP_OK);
        assert_int_equal(sfp_decode_pose_request_version(p, n, SFP_VERSION, &mv), SFP_OK);
        check_pose_request_equal(&a, &m1);
        check_pose_request_equal(&a, &mv);
        /* The same payload with the defaults written out as version 2. */
        unsigned char *ext = malloc(n + 6);
        memcpy(ext, p, n);
        memset(ext + n, 0, 6); /* rest 0, base none, no pins, no regions */
        assert_int_equal(sfp_decode_pose_request_version(ext, n + 6, SFP_VERSION_2, &m2), SFP_OK);
        check_pose_request_equal(&a, &m2);
        const sfp_pose_request *all[3] = {&m1, &mv, &m2};
        for (int i = 0; i < 3; i++) {
            assert_int_equal(all[i]->rest, 0);
            assert_int_equal(all[i]->base_kind, 0);
            assert_int_equal(all[i]->n_base + all[i]->n_pins + all[i]->n_pin_regions, 0);
            assert_null(all[i]->base_fps);
            assert_null(all[i]->pins);
            assert_null(all[i]->pin_regions);
            assert_int_equal(sfp_pose_request_version(all[i]), SFP_VERSION);
        }
        /* A version-1 payload read as version 2 lacks the fields. */
        assert_int_equal(run_pose_request_v2(p, n), SFP_TRUNCATED);
        /* ... and a version-1 frame with them is refused as before. */
        assert_int_equal(run_pose_request(ext, n + 6), SFP_TRAILING);
        /* Re-encoded: the version-1 frame again. */
        sfp_buf again = {0};
        sfp_encode_pose_request(&again, 1, &m2);
        assert_int_equal(again.len, b.len);
        assert_memory_equal(again.data, b.data, b.len);
        sfp_buf_free(&again);
        free(ext);
        sfp_pose_request_free(&m1);
        sfp_pose_request_free(&mv);
        sfp_pose_request_free(&m2);
        sfp_buf_free(&b);
    }
}

static void test_pose_request_v2_bad_values(void **state)
{
    (void)state;
    sfp_buf b = {0};
    sfp_pose_request r = sample_pose_request_v2(SFP_BASE_FPS);
    const uint8_t bad_rest[] = {3, 255};
    for (int i = 0; i < 2; i++) {
        r.rest = bad_rest[i];
        sfp_encode_pose_request(&b, 1, &r);
        expect_bad_value(&b, run_pose_request_v2, "rest");
        sfp_buf_free(&b);
    }
    r.rest = SFP_REST_INFER;
    const uint8_t bad_base[] = {3, 255};
    for (int i = 0; i < 2; i++) {
        r.base_kind = bad_base[i];
        sfp_encode_pose_request(&b, 1, &r);
        expect_bad_value(&b, run_pose_request_v2, "base_kind");
        sfp_buf_free(&b);
    }
    /* A non-finite base FP. */
    const float marker = 12345.678f;
    float base[6] = {0, 0, 0, 0, marker, 0};
    r = sample_pose_request_v2(SFP_BASE_FPS);
    r.n_base = 2;
    r.base_fps = base;
    sfp_encode_pose_request(&b, 1, &r);
    expect_non_finite_refused(&b, run_pose_request_v2, marker, "base y");
    sfp_buf_free(&b);
}

static void test_pose_request_v2_huge_counts(void **state)
{
    (void)state;
    sfp_buf b = {0};
    /* A version-2 payload up to its local control: no strokes, no FPs. */
    for (int stage = 0; stage < 3; stage++) {
        sfp_put_str(&b, "c", 1);
        sfp_put_u8(&b, SFP_VIEW_NAMED);
        sfp_put_str(&b, "", 0);
        sfp_put_u8(&b, 0);
        sfp_put_u8(&b, 0);
        sfp_put_u16(&b, 0);
        sfp_put_u16(&b, 0);
        sfp_put_u8(&b, SFP_REST_KEEP);
        sfp_put_u8(&b, stage == 0 ? SFP_BASE_FPS : SFP_BASE_NONE);
        if (stage == 0) {
            sfp_put_u16(&b, 65535); /* 65535 FPs, one there */
            for (int k = 0; k < 3; k++)
                sfp_put_f32(&b, 1.0f);
        }
        sfp_put_u16(&b, stage == 1 ? 65535 : 0); /* 65535 pins, two bytes there */
        if (stage == 2)
            sfp_put_u16(&b, 65535); /* 65535 regions, one empty name there */
        sfp_put_u16(&b, 0);
        expect_truncated_without_allocating(&b, run_pose_request_v2, "local control counts");
        b.len = 0;
    }
    sfp_buf_free(&b);
}

/* ---- Fuzzing ---- */

static uint32_t next_random(uint32_t *s)
{
    /* xorshift32: deterministic, so a failure reproduces. */
    *s ^= *s << 13;
    *s ^= *s >> 17;
    *s ^= *s << 5;
    return *s;
}

/* Mutate a copy of a valid payload: overwritten bytes, flipped bits, bytes
 * made 0 or 0xff (count fields), cut short or lengthened. */
static size_t mutate(uint32_t *rng, const unsigned char *p, size_t n, unsigned char *out,
                     size_t cap)
{
    memcpy(out, p, n);
    int edits = 1 + (int)(next_random(rng) % 4);
    for (int e = 0; e < edits; e++) {
        uint32_t what = next_random(rng) % 6;
        size_t at = n ? next_random(rng) % n : 0;
        if (what == 4) {
            n = n ? next_random(rng) % n : 0;
        } else if (what == 5) {
            size_t add = 1 + next_random(rng) % 8;
            for (size_t i = 0; i < add && n < cap; i++)
                out[n++] = (unsigned char)next_random(rng);
        } else if (n) {
            if (what == 0)
                out[at] = (unsigned char)next_random(rng);
            else if (what == 1)
                out[at] ^= (unsigned char)(1u << (next_random(rng) % 8));
            else if (what == 2)
                out[at] = 0xff;
            else
                out[at] = 0;
        }
    }
    return n;
}

static void test_fuzz_mutations(void **state)
{
    (void)state;
    sample s[N_SAMPLES];
    make_samples(s);
    uint32_t rng = 0x9e3779b9u;
    unsigned char buf[1024];
    size_t ok = 0, refused = 0;
    for (int iter = 0; iter < 20000; iter++) {
        const sample *from = &s[iter % N_SAMPLES];
        assert_true(from->n + 64 <= sizeof buf);
        size_t n = mutate(&rng, from->payload, from->n, buf, from->n + 64);
        for (size_t d = 0; d < N_DECODERS; d++) {
            size_t mallocs;
            sfp_status st = decode_copy(decoders[d], buf, n, &mallocs);
            assert_true(st == SFP_OK || st == SFP_TRUNCATED || st == SFP_TRAILING ||
                        st == SFP_BAD_VALUE);
            if (st == SFP_OK) {
                ok++;
                assert_true(mallocs <= 1);
            } else {
                refused++;
                assert_int_equal(mallocs, 0);
            }
        }
        /* And the frame header in front of it. */
        unsigned char frame[SFP_HEADER_SIZE];
        size_t hn = mutate(&rng, s[iter % N_SAMPLES].frame.data, SFP_HEADER_SIZE, frame,
                           SFP_HEADER_SIZE);
        sfp_header h;
        unsigned char *hc = exact_copy(frame, hn);
        sfp_status st = sfp_header_decode(hc, hn, SFP_DEFAULT_MAX_PAYLOAD, &h);
        assert_true(st <= SFP_TOO_LARGE);
        free(hc);
    }
    print_message("fuzz: %zu decoded, %zu refused\n", ok, refused);
    /* The mutations must exercise both sides. */
    assert_true(ok > 100);
    assert_true(refused > 10000);
    free_samples(s);
}

/* Fully random payloads: mostly refused at once, never a crash. */
static void test_fuzz_random_bytes(void **state)
{
    (void)state;
    uint32_t rng = 12345;
    unsigned char buf[256];
    for (int iter = 0; iter < 5000; iter++) {
        size_t n = next_random(&rng) % sizeof buf;
        for (size_t i = 0; i < n; i++)
            buf[i] = (unsigned char)(next_random(&rng) >> 24);
        for (size_t d = 0; d < N_DECODERS; d++)
            (void)decode_copy(decoders[d], buf, n, NULL);
    }
}

/* Mesh format 4: one run per block with a non-zero weight, decoded back to
 * the same weights; malformed runs refused. */
static void test_weights_runs(void **state)
{
    (void)state;
    float w[10] = {0, 0, 0, 1.5f, -2.0f, 0, 0, 0, 0.25f, 0}, back[16];
    const uint16_t first[4] = {0, 3, 6, 8}; /* blocks [0,3) [3,6) [6,8) [8,10) */
    sfp_buf b = {0};
    sfp_put_weights(&b, 0xdeadbeefu, 10, w, 4, first);
    assert_int_equal(b.len, 8 + (4 + 12) + (4 + 8)); /* two runs */
    uint32_t basis;
    uint16_t n;
    assert_int_equal(sfp_decode_weights(b.data, b.len, &basis, &n, back, 16), SFP_OK);
    assert_int_equal(basis, 0xdeadbeefu);
    assert_int_equal(n, 10);
    assert_memory_equal(back, w, sizeof w);
    assert_int_equal(sfp_decode_weights(b.data, b.len, &basis, &n, back, 9), SFP_BAD_VALUE);
    assert_int_equal(sfp_decode_weights(b.data, b.len - 1, &basis, &n, back, 16), SFP_TRUNCATED);
    unsigned char bad[64];
    memcpy(bad, b.data, b.len);
    bad[24] = 4; /* the second run starts inside the first ([3, 6)) */
    assert_int_equal(sfp_decode_weights(bad, b.len, &basis, &n, back, 16), SFP_BAD_VALUE);
    memcpy(bad, b.data, b.len);
    bad[8 + 2] = 9; /* the first run runs past n_targets */
    assert_int_equal(sfp_decode_weights(bad, b.len, &basis, &n, back, 16), SFP_BAD_VALUE);
    memcpy(bad, b.data, b.len);
    memset(bad + 12, 0xff, 4); /* a NaN */
    assert_int_equal(sfp_decode_weights(bad, b.len, &basis, &n, back, 16), SFP_BAD_VALUE);
    sfp_buf_free(&b);
    float zero[3] = {0, 0, 0};
    sfp_put_weights(&b, 1, 3, zero, 1, first);
    assert_int_equal(b.len, 8); /* the neutral: no run */
    sfp_buf_free(&b);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_list_characters_frame_bytes),
        cmocka_unit_test(test_error_frame_bytes),
        cmocka_unit_test(test_stream_mesh_request_bytes),
        cmocka_unit_test(test_header_decode),
        cmocka_unit_test(test_frames_back_to_back),
        cmocka_unit_test(test_put_primitives),
        cmocka_unit_test(test_buf_allocation_failure),
        cmocka_unit_test(test_status_messages),
        cmocka_unit_test(test_error_round_trip),
        cmocka_unit_test(test_pose_request_round_trip),
        cmocka_unit_test(test_pose_request_empty),
        cmocka_unit_test(test_pose_reply_round_trip),
        cmocka_unit_test(test_pose_reply_v2_rig_weights),
        cmocka_unit_test(test_mesh_round_trips),
        cmocka_unit_test(test_characters_round_trip),
        cmocka_unit_test(test_minimal_elements),
        cmocka_unit_test(test_strict_prefixes_truncated),
        cmocka_unit_test(test_trailing_byte),
        cmocka_unit_test(test_non_finite_floats),
        cmocka_unit_test(test_pose_request_bad_values),
        cmocka_unit_test(test_other_bad_values),
        cmocka_unit_test(test_huge_counts),
        cmocka_unit_test(test_weights_runs),
        cmocka_unit_test(test_pose_request_v2_frame_bytes),
        cmocka_unit_test(test_pose_request_v2_round_trip),
        cmocka_unit_test(test_pose_request_old_frames),
        cmocka_unit_test(test_pose_request_v2_bad_values),
        cmocka_unit_test(test_pose_request_v2_huge_counts),
        cmocka_unit_test(test_pose_request_v3_dragged),
        cmocka_unit_test(test_fuzz_mutations),
        cmocka_unit_test(test_fuzz_random_bytes),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
