/* Writes the seed corpus of every fuzz target (tests/fuzz/corpus/<target>/):
 * `fuzz_seeds OUT_DIR`. Seeds are valid and nearly valid inputs for the
 * tiny character (the 6×6 test sheet: brow_r FPs 4.6, 4.4, 4.2 at
 * vertices 30-32, around (0..2, 5); eye_r around (1..2, 2..3)). Re-run it
 * and commit the result when an input format changes. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "binary_session.h"
#include "fuzz_common.h"
#include "model_file.h"
#include "test_util.h"

static const char *out_dir;

static void put(const char *target, const char *name, const void *data, size_t len)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", out_dir, target);
    mkdir(path, 0755);
    snprintf(path, sizeof path, "%s/%s/%s", out_dir, target, name);
    FILE *f = fopen(path, "wb");
    if (!f || fwrite(data, 1, len, f) != len || fclose(f) != 0) {
        perror(path);
        exit(1);
    }
}

static void put_s(const char *target, const char *name, const char *text)
{
    put(target, name, text, strlen(text));
}

static const char *const pose_jsons[][2] = {
    {"strokes", "{\"view\": \"front\", \"strokes\": [[[0, 5], [0.5, 5.1], [1, 5.1], [1.5, 5.05], [2, 5]]]}"},
    {"two_strokes", "{\"view\": \"front\", \"method\": \"default\", \"strokes\": [[[0, 5], [1, 5.1], [2, 5]], "
                    "[[1, 2], [1.2, 3], [2, 3], [2, 2], [1, 2]]]}"},
    {"paper", "{\"view\": \"front\", \"method\": \"paper\", \"strokes\": [[[2, 5], [1, 5.1], [0, 5]]]}"},
    {"fps", "{\"feature_points\": {\"4.6\": [0, 5.2, 0.1], \"9.3\": [2, 0.2, 0.3]}}"},
    {"axes", "{\"view\": {\"right\": [0, 0, -1], \"up\": [0, 1, 0]}, \"strokes\": [[[0, 5], [0.1, 5.1]]], "
             "\"feature_points\": {\"3.8\": [1, 2, 0]}}"},
    {"bad_point", "{\"strokes\": [[[0, 5]]]}"},
    {"keyframes", "{\"tension\": 0.2, \"keyframes\": [{\"time\": 0, \"pose\": \"pose_0\"}, "
                  "{\"time\": 0.5, \"pose\": \"pose_2\", \"name\": \"two\"}, {\"time\": 1.0, \"pose\": \"pose_3\"}]}"},
    {"keyframes_fps", "{\"keyframes\": [{\"time\": 0, \"pose\": \"pose_0\"}, {\"time\": 0.25, \"feature_points\": "
                      "{\"4.6\": [0,5,0], \"4.4\": [1,5,0], \"4.2\": [2,5,0], \"3.8\": [1,2,0], \"3.2\": [1,3,0], "
                      "\"3.12\": [2,3,0], \"3.4\": [2,2,0], \"9.3\": [2,0,0], \"9.15\": [3,0,0]}}]}"},
};

static void proto_seeds(void)
{
    sfp_buf b = {0};
    size_t at = sfp_frame_begin(&b, SFP_LIST_CHARACTERS, 1);
    sfp_frame_end(&b, at);
    put("proto", "list", b.data, b.len);
    float uv[] = {0, 5, 0.5f, 5.1f, 1, 5.1f, 2, 5};
    sfp_stroke st = {.n = 4, .uv = uv};
    sfp_fixed_fp fx = {.feature = 7, .xyz = {2, 0.2f, 0.1f}};
    sfp_pose_request pr = {.character = {"tiny", 4}, .view_kind = SFP_VIEW_NAMED,
                           .view_name = {"front", 5}, .mesh_format = SFP_MESH_DRACO,
                           .n_strokes = 1, .strokes = &st, .n_fixed = 1, .fixed = &fx};
    sfp_buf pose = {0};
    sfp_encode_pose_request(&pose, 2, &pr);
    put("proto", "pose_draco", pose.data, pose.len);
    sfp_buf raw = {0};
    pr.mesh_format = SFP_MESH_RAW;
    pr.view_kind = SFP_VIEW_AXES;
    memcpy(pr.right, (float[3]){1, 0, 0}, sizeof pr.right);
    memcpy(pr.up, (float[3]){0, 1, 0}, sizeof pr.up);
    pr.method = 1;
    sfp_encode_pose_request(&raw, 3, &pr);
    put("proto", "pose_raw_axes", raw.data, raw.len);
    /* Version 2: local control (a base by name, pins by FP and region). */
    sfp_buf keep = {0};
    uint16_t pins[] = {3, 9};
    sfp_str regions[] = {{"mouth", 5}};
    pr.rest = SFP_REST_KEEP;
    pr.base_kind = SFP_BASE_POSE;
    pr.base_pose = (sfp_str){"pose_1", 6};
    pr.n_pins = 2, pr.pins = pins;
    pr.n_pin_regions = 1, pr.pin_regions = regions;
    sfp_encode_pose_request(&keep, 4, &pr);
    put("proto", "pose_keep_v2", keep.data, keep.len);
    sfp_buf_free(&keep);
    /* Version 3: a dragged FP. */
    sfp_buf drag = {0};
    sfp_dragged_fp dragged = {.feature = 2, .uv = {0.5f, -1.25f}};
    pr.n_dragged = 1, pr.dragged = &dragged;
    sfp_encode_pose_request(&drag, 5, &pr);
    put("proto", "pose_drag_v3", drag.data, drag.len);
    sfp_buf_free(&drag);
    pr.n_dragged = 0;
    pr.rest = SFP_REST_DEFAULT;
    pr.base_kind = SFP_BASE_NONE;
    pr.n_pins = pr.n_pin_regions = 0;
    sfp_buf mesh = {0};
    sfp_mesh_request mr = {.character = {"tiny", 4}, .pose = {"pose_1", 6}, .mesh_format = SFP_MESH_RAW};
    sfp_encode_mesh_request(&mesh, 4, &mr);
    put("proto", "mesh_raw", mesh.data, mesh.len);
    sfp_buf e = {0};
    sfp_encode_error(&e, 0x12345678u, 404, "no", "!");
    put("proto", "error", e.data, e.len);
    /* Pipelined: list, pose, mesh in one stream. */
    sfp_buf all = {0};
    sfp_put_bytes(&all, b.data, b.len);
    sfp_put_bytes(&all, pose.data, pose.len);
    sfp_put_bytes(&all, mesh.data, mesh.len);
    put("proto", "pipelined", all.data, all.len);
    /* The server's replies, for the reply decoders. */
    sf_conn *c = sf_conn_new_detached(fuzz_server(), &fuzz_binary_service);
    sfp_buf replies = {0};
    sf_conn_pump(c, all.data, all.len, &replies);
    sf_conn_free(c);
    sfp_header h;
    int k = 0;
    for (size_t off = 0; off + SFP_HEADER_SIZE <= replies.len; off += SFP_HEADER_SIZE + h.length) {
        if (sfp_header_decode(replies.data + off, replies.len - off, 1u << 24, &h) != SFP_OK)
            break;
        char name[32];
        snprintf(name, sizeof name, "reply_%d", k++);
        put("proto", name, replies.data + off, SFP_HEADER_SIZE + h.length);
    }
    sfp_buf_free(&replies);
    sfp_buf_free(&all);
    sfp_buf_free(&e);
    sfp_buf_free(&mesh);
    sfp_buf_free(&raw);
    sfp_buf_free(&b);
    /* Kept for the WebSocket and HTTP seeds. */
    put("http", "pose_binary_body.tmp", pose.data, pose.len);
    sfp_buf_free(&pose);
}

/* A masked client frame (RFC 6455 §5.2) with opcode op and payload. */
static void ws_frame(sfp_buf *b, int fin, int op, const char *payload, size_t n)
{
    const unsigned char mask[4] = {0x37, 0xfa, 0x21, 0x3d};
    sfp_put_u8(b, (uint8_t)((fin ? 0x80 : 0) | op));
    if (n < 126) {
        sfp_put_u8(b, (uint8_t)(0x80 | n));
    } else {
        sfp_put_u8(b, 0x80 | 126);
        sfp_put_u8(b, (uint8_t)(n >> 8));
        sfp_put_u8(b, (uint8_t)n);
    }
    sfp_put_bytes(b, mask, 4);
    for (size_t i = 0; i < n; i++)
        sfp_put_u8(b, (uint8_t)payload[i] ^ mask[i % 4]);
}

static void http_seeds(void)
{
    static const char *const gets[][2] = {
        {"characters", "GET /v1/characters HTTP/1.1\r\nHost: f\r\n\r\n"},
        {"character", "GET /v1/characters/tiny HTTP/1.1\r\nHost: f\r\nConnection: close\r\n\r\n"},
        {"mesh_obj", "GET /v1/characters/tiny/mesh?pose=pose_2 HTTP/1.1\r\nHost: f\r\nAccept: model/obj\r\n\r\n"},
        {"mesh_glb", "GET /v1/characters/tiny/mesh HTTP/1.1\r\nHost: f\r\nAccept: model/gltf-binary;q=0.9, */*;q=0.1\r\n\r\n"},
        {"mesh_head", "HEAD /v1/characters/tin%79/mesh HTTP/1.1\r\nHost: f\r\nAccept: application/octet-stream\r\n\r\n"},
        {"healthz", "GET /healthz HTTP/1.0\r\n\r\n"},
        {"metrics", "GET /metrics HTTP/1.1\r\nHost: f\r\n\r\nGET /healthz HTTP/1.1\r\nHost: f\r\n\r\n"},
        {"no_host", "GET /healthz HTTP/1.1\r\n\r\n"},
        {"static", "GET /index.html HTTP/1.1\r\nHost: f\r\n\r\nGET /../etc/passwd HTTP/1.1\r\nHost: f\r\n\r\n"},
        {"traversal", "GET /%2e%2e/%2e%2e/etc/passwd HTTP/1.1\r\nHost: f\r\n\r\n"},
        {"sessions", "POST /v1/sessions HTTP/1.1\r\nHost: f\r\nContent-Type: application/json\r\nContent-Length: 20\r\n\r\n"
                     "{\"character\":\"tiny\"}GET /v1/sessions HTTP/1.1\r\nHost: f\r\n\r\n"},
        {"options", "OPTIONS /v1/characters/tiny/pose HTTP/1.1\r\nHost: f\r\nOrigin: http://studio.example\r\n"
                    "Access-Control-Request-Method: POST\r\n\r\n"},
        {"origin_same", "GET /v1/characters HTTP/1.1\r\nHost: f:80\r\nOrigin: https://f:80\r\n\r\n"
                        "GET /healthz HTTP/1.1\r\nHost: f\r\nOrigin: http://evil.example\r\n\r\n"},
        {"upgrade_unknown", "GET /v1/sessions/00/ws HTTP/1.1\r\nHost: f\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                            "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n"},
        {"expect", "POST /v1/characters/tiny/pose HTTP/1.1\r\nHost: f\r\nExpect: 100-continue\r\nContent-Type: application/json\r\n"
                   "Transfer-Encoding: chunked\r\n\r\n10\r\n{\"feature_points\r\n1a\r\n\": {\"4.6\": [0, 5.2, 0.1]}}\r\n0\r\n\r\n"},
        {"no_length", "POST /v1/characters/tiny/pose HTTP/1.1\r\nHost: f\r\nContent-Type: application/json\r\n\r\n"},
    };
    for (size_t i = 0; i < sizeof gets / sizeof *gets; i++)
        put_s("http", gets[i][0], gets[i][1]);
    for (size_t i = 0; i < sizeof pose_jsons / sizeof *pose_jsons; i++) {
        const char *body = pose_jsons[i][1];
        int animate = strncmp(pose_jsons[i][0], "keyframes", 9) == 0;
        char req[2048], name[64];
        snprintf(req, sizeof req,
                 "POST /v1/characters/tiny/%s HTTP/1.1\r\nHost: f\r\nContent-Type: application/json\r\n"
                 "Accept: %s\r\nContent-Length: %zu\r\n\r\n%s",
                 animate ? "animate?fps=12" : "pose", i % 2 ? "application/json" : "*/*",
                 strlen(body), body);
        snprintf(name, sizeof name, "post_%s", pose_jsons[i][0]);
        put_s("http", name, req);
    }
    /* A binary frame as the body. */
    char path[4096];
    snprintf(path, sizeof path, "%s/http/pose_binary_body.tmp", out_dir);
    FILE *f = fopen(path, "rb");
    unsigned char frame[512];
    size_t n = f ? fread(frame, 1, sizeof frame, f) : 0;
    if (f)
        fclose(f);
    remove(path);
    sfp_buf req = {0};
    char head[256];
    int hl = snprintf(head, sizeof head,
                      "POST /v1/characters/tiny/pose HTTP/1.1\r\nHost: f\r\nContent-Type: application/x-sketchface\r\n"
                      "Content-Length: %zu\r\n\r\n", n);
    sfp_put_bytes(&req, head, (size_t)hl);
    sfp_put_bytes(&req, frame, n);
    put("http", "post_binary", req.data, req.len);
    sfp_buf_free(&req);
    /* The same frame inside a masked WebSocket binary message. */
    sfp_buf ws = {0};
    ws_frame(&ws, 1, 2, (const char *)frame, n);
    put("websocket", "binary_pose", ws.data, ws.len);
    sfp_buf_free(&ws);
}

static void ws_text(const char *name, const char *const *messages, int n)
{
    sfp_buf b = {0};
    for (int i = 0; i < n; i++)
        ws_frame(&b, 1, 1, messages[i], strlen(messages[i]));
    put("websocket", name, b.data, b.len);
    sfp_buf_free(&b);
}

static void websocket_seeds(void)
{
    const char *stroke = "{\"type\": \"stroke\", \"ref\": 1, \"view\": \"front\", "
                         "\"strokes\": [[[0, 5], [1, 5.1], [2, 5]]]}";
    const char *fps = "{\"type\": \"set_fps\", \"ref\": \"b\", \"feature_points\": {\"3.8\": [1, 2.1, 0]}}";
    const char *edits[] = {stroke, fps, "{\"type\": \"undo\", \"ref\": 3}", "{\"type\": \"redo\"}",
                           "{\"type\": \"clear\", \"ref\": 5}"};
    ws_text("edits", edits, 5);
    const char *keys[] = {stroke, "{\"type\": \"keyframe_add\", \"time\": 0.5, \"ref\": 1}",
                          "{\"type\": \"keyframe_add\", \"time\": 1.5}",
                          "{\"type\": \"keyframe_move\", \"id\": 1, \"time\": 2}",
                          "{\"type\": \"keyframe_delete\", \"id\": 2}"};
    ws_text("keyframes", keys, 5);
    const char *bad[] = {"{\"type\": \"stroke\", \"strokes\": [[[0, 5]]]}", "not json", "{\"type\": 7}",
                         "{\"type\": \"undo\"}"};
    ws_text("refused", bad, 4);
    /* A fragmented text message, a ping, and a close. */
    sfp_buf b = {0};
    ws_frame(&b, 0, 1, "{\"type\": ", 9);
    ws_frame(&b, 1, 9, "hi", 2); /* a ping between fragments */
    ws_frame(&b, 1, 0, "\"clear\"}", 8);
    ws_frame(&b, 1, 8, "\x03\xe8" "bye", 5);
    put("websocket", "fragmented_close", b.data, b.len);
    sfp_buf_free(&b);
    /* Unmasked: a protocol error (1002). */
    put("websocket", "unmasked", "\x81\x05hello", 7);
}

static void pose_json_seeds(void)
{
    for (size_t i = 0; i < sizeof pose_jsons / sizeof *pose_jsons; i++)
        put_s("pose_json", pose_jsons[i][0], pose_jsons[i][1]);
}

/* Contours for the tiny character: brow_r along the sheet's top row, eye_r
 * round its square. */
static const char tiny_contours[] = "group\tclosed\tvertices\n"
                                    "brow_r\t0\t30 31 25 32\n"
                                    "eye_r\t1\t13 19 20 21 15 14\n";

/* A character folder packed in fuzz_character's "--- name" format, with a
 * contours.tsv when contours is not NULL. */
static void pack_character(const char *name, int n_poses, unsigned seed, const char *contours)
{
    char *dir = tu_make_character(n_poses, seed);
    sfp_buf b = {0};
    const char *files[9] = {"poses.tsv", "features.tsv"};
    char obj_names[6][32];
    int n = 2;
    if (contours) {
        tu_write_file(dir, "contours.tsv", contours);
        files[n++] = "contours.tsv";
    }
    for (int p = 0; p < n_poses && p < 6; p++) {
        snprintf(obj_names[p], sizeof obj_names[p], "poses/%02d.obj", p);
        files[n++] = obj_names[p];
    }
    for (int i = 0; i < n; i++) {
        size_t len;
        char *text = tu_read_file(dir, files[i], &len);
        char line[64];
        int hl = snprintf(line, sizeof line, "--- %s\n", files[i]);
        sfp_put_bytes(&b, line, (size_t)hl);
        sfp_put_bytes(&b, text, len);
        free(text);
    }
    put("character", name, b.data, b.len);
    sfp_buf_free(&b);
    tu_remove_dir(dir);
}

static void model_seeds(void)
{
    unsigned char *data;
    size_t size;
    sf_error err = {0};
    if (sf_model_encode(fuzz_model(), &data, &size, &err) != SF_OK) {
        fprintf(stderr, "%s\n", err.message);
        exit(1);
    }
    put("model_file", "tiny", data, size);
    put("model_file", "truncated", data, size / 2);
    free(data);
    /* The same character with contours: a model that stores them. */
    char *dir = tu_make_character(8, 11);
    tu_write_file(dir, "contours.tsv", tiny_contours);
    sf_character c;
    sf_model m;
    sf_train_opts o;
    sf_train_opts_default(&o);
    int loaded = sf_character_load(dir, &c, &err) == SF_OK;
    if (loaded)
        snprintf(c.name, sizeof c.name, "tiny"); /* not the temporary folder's name */
    if (!loaded || sf_model_train(&c, &o, &m, &err) != SF_OK ||
        sf_model_encode(&m, &data, &size, &err) != SF_OK) {
        fprintf(stderr, "%s\n", err.message);
        exit(1);
    }
    put("model_file", "contours", data, size);
    free(data);
    sf_model_free(&m);
    sf_character_free(&c);
    tu_remove_dir(dir);
}

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    (void)argc;
    (void)argv;
    fuzz_init();
    return 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    (void)data;
    (void)size;
    return 0;
}

int main(int argc, char **argv)
{
    if (argc != 2) {
        fprintf(stderr, "usage: fuzz_seeds OUT_DIR\n");
        return 2;
    }
    out_dir = argv[1];
    proto_seeds();
    http_seeds();
    websocket_seeds();
    pose_json_seeds();
    pack_character("three_poses", 3, 4, NULL);
    pack_character("two_poses", 2, 9, NULL);
    pack_character("contours", 3, 4, tiny_contours);
    model_seeds();
    return 0;
}
