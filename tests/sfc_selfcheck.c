/* sfc-selfcheck: a by-hand check of libsketchface-client against a scripted
 * fake server (a forked child on a loopback port) speaking canned bytes:
 * HTTP Content-Length, chunked and close-delimited bodies, responses split
 * into 1-byte writes, JSON and SFP_ERROR error bodies, keep-alive connections
 * the server closed, timeouts, binary frames with errors and wrong ids.
 *   sfc-selfcheck                       the canned checks
 *   sfc-selfcheck --live HTTP_PORT BINARY_PORT
 *                                       also check a running sketchfaced on
 *                                       127.0.0.1 (both transports agree, and
 *                                       a connection the server closed after
 *                                       --idle-timeout-ms is reopened)
 * Not part of the test suite; exits 0 when every check passes. */
#include <arpa/inet.h>
#include <netinet/in.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "sfc_internal.h"

static int failures, checks;

#define CHECK(cond)                                                                     \
    do {                                                                                \
        checks++;                                                                       \
        if (!(cond)) {                                                                  \
            failures++;                                                                 \
            fprintf(stderr, "%s:%d: check failed: %s\n", __FILE__, __LINE__, #cond);    \
        }                                                                               \
    } while (0)

static void sleep_ms(int ms)
{
    struct timespec ts = {ms / 1000, (long)(ms % 1000) * 1000000L};
    while (nanosleep(&ts, &ts) != 0)
        ;
}

static const char *find(const char *hay, size_t n, const char *needle)
{
    size_t k = strlen(needle);
    for (size_t i = 0; i + k <= n; i++)
        if (memcmp(hay + i, needle, k) == 0)
            return hay + i;
    return NULL;
}

/* ---- the fake server (runs in a child) ---- */

static int accept_one(int lfd)
{
    return accept(lfd, NULL, NULL);
}

/* Read one HTTP request (headers, then Content-Length bytes). 0 at EOF. */
static int read_http_request(int fd)
{
    char buf[65536];
    size_t n = 0;
    const char *end = NULL;
    while (!(end = find(buf, n, "\r\n\r\n"))) {
        ssize_t r = read(fd, buf + n, sizeof buf - n);
        if (r <= 0)
            return 0;
        n += (size_t)r;
    }
    size_t want = 0;
    const char *cl = find(buf, (size_t)(end - buf), "Content-Length: ");
    if (cl)
        want = strtoul(cl + 16, NULL, 10);
    size_t have = n - (size_t)(end + 4 - buf);
    while (have < want) {
        ssize_t r = read(fd, buf, sizeof buf);
        if (r <= 0)
            return 0;
        have += (size_t)r;
    }
    return 1;
}

/* Read one binary frame; returns its request id, or -1 at EOF. */
static long read_frame(int fd)
{
    unsigned char h[SFP_HEADER_SIZE];
    size_t n = 0;
    while (n < sizeof h) {
        ssize_t r = read(fd, h + n, sizeof h - n);
        if (r <= 0)
            return -1;
        n += (size_t)r;
    }
    sfp_header hd;
    if (sfp_header_decode(h, sizeof h, 1u << 24, &hd) != SFP_OK)
        return -1;
    unsigned char buf[4096];
    for (size_t left = hd.length; left;) {
        ssize_t r = read(fd, buf, left < sizeof buf ? left : sizeof buf);
        if (r <= 0)
            return -1;
        left -= (size_t)r;
    }
    return (long)hd.request_id;
}

static void write_slow(int fd, const void *data, size_t len, size_t chunk)
{
    const char *p = data;
    while (len) {
        size_t k = len < chunk ? len : chunk;
        if (write(fd, p, k) != (ssize_t)k)
            return;
        p += k;
        len -= k;
        if (chunk < 16)
            sleep_ms(1);
    }
}

static void write_str(int fd, const char *s)
{
    write_slow(fd, s, strlen(s), 1 << 20);
}

typedef void (*script_fn)(int lfd);

/* Fork a fake server running script; returns its pid and port. */
static pid_t spawn(script_fn script, int *port)
{
    int lfd = socket(AF_INET, SOCK_STREAM, 0);
    struct sockaddr_in a = {.sin_family = AF_INET, .sin_addr.s_addr = htonl(INADDR_LOOPBACK)};
    socklen_t len = sizeof a;
    if (lfd < 0 || bind(lfd, (struct sockaddr *)&a, sizeof a) != 0 || listen(lfd, 8) != 0 ||
        getsockname(lfd, (struct sockaddr *)&a, &len) != 0) {
        perror("fake server");
        exit(2);
    }
    *port = ntohs(a.sin_port);
    pid_t pid = fork();
    if (pid == 0) {
        alarm(10);
        script(lfd);
        _exit(0);
    }
    close(lfd);
    return pid;
}

static void reap(pid_t pid)
{
    kill(pid, SIGTERM);
    waitpid(pid, NULL, 0);
}

static const char chars_json[] =
    "{\"characters\":[{\"id\":\"face\",\"vertices\":3,\"faces\":1,\"feature_points\":["
    "{\"id\":\"8.3\",\"name\":\"lip_corner_l\",\"group\":\"outer_lip\",\"sketchable\":true,"
    "\"boundary\":true},{\"id\":\"8.4\",\"name\":\"lip_corner_r\",\"group\":\"outer_lip\","
    "\"sketchable\":true,\"boundary\":false}],\"poses\":[\"neutral\",\"smile\"]}]}";

static void check_chars(const sfc_characters *l)
{
    CHECK(l->n == 1);
    if (l->n != 1)
        return;
    const sfc_character *c = &l->characters[0];
    CHECK(strcmp(c->id, "face") == 0 && c->n_vertices == 3 && c->n_faces == 1);
    CHECK(c->n_features == 2 && c->n_poses == 2);
    CHECK(sfc_feature_index(c, "8.4") == 1 && sfc_feature_index(c, "9.9") == -1);
    CHECK(strcmp(c->features[0].name, "lip_corner_l") == 0 && c->features[0].boundary &&
          !c->features[1].boundary && c->features[1].sketchable);
    CHECK(strcmp(c->poses[1], "smile") == 0);
    CHECK(sfc_find_character(l, "face") == c && !sfc_find_character(l, "x"));
}

/* HTTP: Content-Length in 1-byte writes, then chunked, then close-delimited. */
static void script_http_bodies(int lfd)
{
    int fd = accept_one(lfd);
    char head[256];
    read_http_request(fd);
    snprintf(head, sizeof head,
             "HTTP/1.1 200 OK\r\nContent-Type: application/json; charset=utf-8\r\n"
             "Content-Length: %zu\r\n\r\n", strlen(chars_json));
    write_slow(fd, head, strlen(head), 1);
    write_slow(fd, chars_json, strlen(chars_json), 1);
    read_http_request(fd); /* same connection: keep-alive */
    write_str(fd, "HTTP/1.1 200 OK\r\nContent-Type: application/json\r\n"
                  "Transfer-Encoding: chunked\r\n\r\n");
    size_t n = strlen(chars_json), half = n / 2;
    char chunk[64];
    snprintf(chunk, sizeof chunk, "%zx\r\n", half);
    write_str(fd, chunk);
    write_slow(fd, chars_json, half, 7);
    snprintf(chunk, sizeof chunk, "\r\n%zx;ext=1\r\n", n - half);
    write_str(fd, chunk);
    write_slow(fd, chars_json + half, n - half, 1 << 20);
    write_str(fd, "\r\n0\r\n\r\n");
    read_http_request(fd);
    write_str(fd, "HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nConnection: close\r\n\r\n");
    write_str(fd, chars_json);
    close(fd);
    /* The client reconnects for the 4th request: a JSON 404. */
    fd = accept_one(lfd);
    read_http_request(fd);
    const char *e = "{\"error\":\"unknown character\",\"detail\":\"try \\\"face\\\"\"}";
    snprintf(head, sizeof head,
             "HTTP/1.1 404 Not Found\r\nContent-Type: application/json\r\nContent-Length: %zu\r\n\r\n%s",
             strlen(e), e);
    write_str(fd, head);
    /* 5th: a raw mesh with a bad length; 6th: a garbage response; 7th: good. */
    read_http_request(fd);
    write_str(fd, "HTTP/1.1 200 OK\r\nContent-Type: application/octet-stream\r\n"
                  "Content-Length: 13\r\n\r\n0123456789abc");
    close(fd); /* the client drops a connection after a malformed reply */
    fd = accept_one(lfd);
    read_http_request(fd);
    write_str(fd, "HTTQ/1.1 200 OK\r\n\r\n");
    close(fd);
    fd = accept_one(lfd);
    read_http_request(fd);
    write_str(fd, "HTTP/1.1 200 OK\r\nContent-Type: application/octet-stream\r\n"
                  "Content-Length: 24\r\n\r\n");
    float v[6] = {1, 2, 3, 4, 5, 6};
    write_slow(fd, v, sizeof v, 5);
    read_http_request(fd);
    close(fd);
}

static void test_http_bodies(void)
{
    int port;
    pid_t pid = spawn(script_http_bodies, &port);
    sfc_error err;
    sfc_client *c = sfc_connect("127.0.0.1", port, SFC_HTTP, 3000, &err);
    CHECK(c != NULL);
    if (!c) {
        reap(pid);
        return;
    }
    for (int i = 0; i < 3; i++) {
        sfc_characters l;
        sfc_code rc = sfc_list_characters(c, &l, &err);
        CHECK(rc == SFC_OK);
        if (rc != SFC_OK)
            fprintf(stderr, "  body %d: %s\n", i, err.message);
        else
            check_chars(&l);
        sfc_characters_free(&l);
    }
    sfc_mesh_result m;
    CHECK(sfc_mesh(c, "nobody", NULL, SFP_MESH_RAW, &m, &err) == SFC_ERR_SERVER);
    CHECK(err.status == 404 && strcmp(err.error, "unknown character") == 0 &&
          strcmp(err.detail, "try \"face\"") == 0);
    CHECK(sfc_mesh(c, "face", "smile", SFP_MESH_RAW, &m, &err) == SFC_ERR_PROTOCOL);
    CHECK(strstr(err.message, "whole number") != NULL);
    CHECK(sfc_mesh(c, "face", NULL, SFP_MESH_RAW, &m, &err) == SFC_ERR_PROTOCOL);
    CHECK(strstr(err.message, "malformed HTTP") != NULL);
    CHECK(sfc_mesh(c, "face", NULL, SFP_MESH_RAW, &m, &err) == SFC_OK);
    CHECK(m.size == 24 && m.n_vertices == 2 && m.format == SFP_MESH_RAW &&
          ((float *)m.data)[5] == 6);
    sfc_mesh_result_free(&m);
    sfc_close(c);
    reap(pid);
}

/* HTTP keep-alive: the server closes after each reply without saying so;
 * the client reopens and retries. Then a pose reply and an SFP_ERROR body. */
static void http_frame_reply(int fd, int status, const sfp_buf *frame)
{
    char head[256];
    snprintf(head, sizeof head,
             "HTTP/1.1 %d X\r\nContent-Type: application/x-sketchface\r\nContent-Length: %zu\r\n\r\n",
             status, frame->len);
    write_str(fd, head);
    write_slow(fd, frame->data, frame->len, status == 200 ? 3 : 1 << 20);
}

static float reply_fps[6] = {1, 2, 3, 4, 5, 6};
static int16_t reply_labels[3] = {0, -1, 1};
static sfp_placed reply_placed[1] = {{1, {0.5f, -0.5f}}};
static const unsigned char reply_mesh[5] = {'D', 'R', 'A', 'C', 'O'};

static void encode_reply(sfp_buf *b, uint32_t id)
{
    sfp_stroke_labels sl = {.n_points = 3, .point_feature = reply_labels, .n_placed = 1,
                            .placed = reply_placed};
    sfp_pose_reply r = {.component = 2, .n_features = 2, .fps = reply_fps,
                        .stage_ms = {1, 2, 3, 4}, .n_strokes = 1, .strokes = &sl,
                        .mesh_format = SFP_MESH_DRACO, .mesh_size = 5, .mesh = reply_mesh};
    sfp_encode_pose_reply(b, id, &r);
}

static void script_http_pose(int lfd)
{
    for (int i = 0; i < 3; i++) {
        int fd = accept_one(lfd);
        if (!read_http_request(fd))
            continue;
        sfp_buf b = {0};
        if (i < 2) {
            encode_reply(&b, 7);
            http_frame_reply(fd, 200, &b);
        } else {
            sfp_encode_error(&b, 7, 400, "bad pose request", "stroke 0: too short");
            http_frame_reply(fd, 400, &b);
        }
        sfp_buf_free(&b);
        sleep_ms(20); /* the client sees the close only when it next reads */
        close(fd);
    }
}

static void check_reply(const sfc_pose_result *r)
{
    const sfp_pose_reply *p = &r->reply;
    CHECK(p->component == 2 && p->n_features == 2 && p->fps[5] == 6);
    CHECK(p->n_strokes == 1 && p->strokes[0].n_points == 3 &&
          p->strokes[0].point_feature[1] == -1 && p->strokes[0].n_placed == 1 &&
          p->strokes[0].placed[0].feature == 1);
    CHECK(p->mesh_format == SFP_MESH_DRACO && p->mesh_size == 5 &&
          memcmp(p->mesh, "DRACO", 5) == 0);
    CHECK(p->stage_ms[3] == 4);
}

static const float stroke_uv[4] = {0, 0, 1, 1};

static void make_request(sfp_pose_request *req, sfp_stroke *st)
{
    memset(req, 0, sizeof *req);
    st->n = 2;
    st->uv = stroke_uv;
    sfc_request_set_view(req, "front");
    req->n_strokes = 1;
    req->strokes = st;
    req->mesh_format = SFP_MESH_DRACO;
}

static void test_http_pose(void)
{
    int port;
    pid_t pid = spawn(script_http_pose, &port);
    sfc_error err;
    sfc_client *c = sfc_connect("127.0.0.1", port, SFC_HTTP, 3000, &err);
    CHECK(c != NULL);
    sfp_pose_request req;
    sfp_stroke st;
    make_request(&req, &st);
    for (int i = 0; c && i < 3; i++) {
        if (i)
            sleep_ms(100); /* the server has closed by now */
        sfc_pose_result r;
        sfc_code rc = sfc_pose(c, "face", &req, &r, &err);
        if (i < 2) {
            CHECK(rc == SFC_OK);
            if (rc == SFC_OK)
                check_reply(&r);
            else
                fprintf(stderr, "  pose %d: %s\n", i, err.message);
        } else {
            CHECK(rc == SFC_ERR_SERVER && err.status == 400 &&
                  strcmp(err.error, "bad pose request") == 0 &&
                  strcmp(err.detail, "stroke 0: too short") == 0);
        }
        sfc_pose_result_free(&r);
    }
    sfc_close(c);
    reap(pid);
}

/* A server that never answers: the call times out near the timeout. */
static void script_silent(int lfd)
{
    int fd = accept_one(lfd);
    read_http_request(fd);
    sleep(5);
    close(fd);
}

static void test_timeout(void)
{
    int port;
    pid_t pid = spawn(script_silent, &port);
    sfc_error err;
    sfc_client *c = sfc_connect("127.0.0.1", port, SFC_HTTP, 300, &err);
    CHECK(c != NULL);
    int64_t t = sfc_now_ms();
    sfc_characters l;
    CHECK(c && sfc_list_characters(c, &l, &err) == SFC_ERR_TIMEOUT);
    t = sfc_now_ms() - t;
    CHECK(t >= 290 && t < 1000);
    sfc_close(c);
    reap(pid);
}

/* Binary: a characters frame, an error frame, a reply with the wrong id,
 * an error with id 0 then close, then a pose reply after reconnecting. */
static void script_binary(int lfd)
{
    int fd = accept_one(lfd);
    long id = read_frame(fd);
    sfp_feature fs[2] = {{{"8.3", 3}, {"lip_corner_l", 12}, {"outer_lip", 9}, 3},
                         {{"8.4", 3}, {"lip_corner_r", 12}, {"outer_lip", 9}, 1}};
    sfp_str poses[2] = {{"neutral", 7}, {"smile", 5}};
    sfp_character ch = {{"face", 4}, 3, 1, 2, fs, 2, poses};
    sfp_characters cs = {1, &ch, NULL};
    sfp_buf b = {0};
    sfp_encode_characters(&b, (uint32_t)id, &cs);
    write_slow(fd, b.data, b.len, 1);
    b.len = 0;
    id = read_frame(fd);
    sfp_encode_error(&b, (uint32_t)id, 404, "unknown pose", "smiley");
    write_slow(fd, b.data, b.len, 5);
    b.len = 0;
    id = read_frame(fd);
    unsigned char raw[12] = {0};
    sfp_mesh_reply mr = {SFP_MESH_RAW, 1, 12, raw};
    sfp_encode_mesh_reply(&b, (uint32_t)id + 1, &mr);
    write_slow(fd, b.data, b.len, 1 << 20);
    b.len = 0;
    close(fd); /* the client dropped it anyway */
    fd = accept_one(lfd);
    read_frame(fd);
    sfp_encode_error(&b, 0, 400, "bad frame", "bad magic");
    write_slow(fd, b.data, b.len, 1 << 20);
    b.len = 0;
    close(fd);
    fd = accept_one(lfd);
    id = read_frame(fd);
    encode_reply(&b, (uint32_t)id);
    write_slow(fd, b.data, b.len, 1000);
    b.len = 0;
    id = read_frame(fd);
    sfp_encode_mesh_reply(&b, (uint32_t)id, &mr);
    write_slow(fd, b.data, b.len, 1 << 20);
    read_frame(fd);
    sfp_buf_free(&b);
    close(fd);
}

static void test_binary(void)
{
    int port;
    pid_t pid = spawn(script_binary, &port);
    sfc_error err;
    sfc_client *c = sfc_connect("127.0.0.1", port, SFC_BINARY, 3000, &err);
    CHECK(c != NULL);
    if (!c) {
        reap(pid);
        return;
    }
    sfc_characters l;
    CHECK(sfc_list_characters(c, &l, &err) == SFC_OK);
    check_chars(&l);
    sfc_characters_free(&l);
    sfc_mesh_result m;
    CHECK(sfc_mesh(c, "face", "smiley", SFP_MESH_DRACO, &m, &err) == SFC_ERR_SERVER);
    CHECK(err.status == 404 && strcmp(err.detail, "smiley") == 0);
    CHECK(sfc_mesh(c, "face", NULL, SFP_MESH_RAW, &m, &err) == SFC_ERR_PROTOCOL);
    CHECK(strstr(err.message, "request id") != NULL);
    sfp_pose_request req;
    sfp_stroke st;
    make_request(&req, &st);
    sfc_pose_result r;
    CHECK(sfc_pose(c, "face", &req, &r, &err) == SFC_ERR_SERVER && err.status == 400);
    sleep_ms(50);
    CHECK(sfc_pose(c, "face", &req, &r, &err) == SFC_OK); /* retried on a new connection */
    if (r.payload_)
        check_reply(&r);
    else
        fprintf(stderr, "  binary pose: %s\n", err.message);
    sfc_pose_result_free(&r);
    CHECK(sfc_mesh(c, "face", NULL, SFP_MESH_RAW, &m, &err) == SFC_OK);
    CHECK(m.n_vertices == 1 && m.size == 12);
    sfc_mesh_result_free(&m);
    sfc_close(c);
    reap(pid);
}

static void test_arguments(void)
{
    sfc_error err;
    CHECK(!sfc_connect("localhost", 80, SFC_HTTP, 100, &err) && err.code == SFC_ERR_INVALID);
    CHECK(!sfc_connect("127.0.0.1", 0, SFC_HTTP, 100, &err) && err.code == SFC_ERR_INVALID);
    struct sockaddr_storage sa;
    socklen_t len;
    char host[72];
    CHECK(sfc_parse_address("[::1]", 8080, &sa, &len, host, &err) == SFC_OK &&
          strcmp(host, "[::1]:8080") == 0 && sfc_is_loopback(&sa));
    CHECK(sfc_parse_address("10.0.0.1", 8080, &sa, &len, host, &err) == SFC_OK &&
          !sfc_is_loopback(&sa));
    sfp_buf b = {0};
    sfc_http_put_escaped(&b, "a b/é");
    sfp_put_u8(&b, 0);
    CHECK(strcmp((char *)b.data, "a%20b%2F%C3%A9") == 0);
    sfp_buf_free(&b);

    sfc_characters l;
    CHECK(sfc_characters_from_json(chars_json, strlen(chars_json), &l, &err) == SFC_OK);
    const char *req = "{\"view\":{\"right\":[1,0,0],\"up\":[0,1,0]},\"method\":\"paper\","
                      "\"strokes\":[[[0,0],[1,2]]],\"feature_points\":{\"8.4\":[1,2,3]}}";
    sfc_pose_json pj;
    CHECK(sfc_pose_json_parse(req, strlen(req), &l.characters[0], &pj, &err) == SFC_OK);
    CHECK(pj.req.view_kind == SFP_VIEW_AXES && pj.req.method == 1 && pj.req.n_strokes == 1 &&
          pj.req.strokes[0].n == 2 && pj.req.strokes[0].uv[3] == 2 && pj.req.n_fixed == 1 &&
          pj.req.fixed[0].feature == 1 && pj.req.fixed[0].xyz[2] == 3 &&
          pj.req.character.len == 4);
    sfc_pose_json_free(&pj);
    const char *bad[] = {"{\"feature_points\":{\"1.1\":[1,2,3]}}", "{\"strokes\":[[[0]]]}",
                         "{\"strokes\":[], \"x\":1}", "{}", "{\"method\":\"fast\",\"strokes\":[]}",
                         "[1]", "{\"strokes\":[[[0,1e40]]]}"};
    for (size_t i = 0; i < sizeof bad / sizeof *bad; i++)
        CHECK(sfc_pose_json_parse(bad[i], strlen(bad[i]), &l.characters[0], &pj, &err) ==
              SFC_ERR_INVALID);
    sfc_characters_free(&l);
}

/* ---- against a running sketchfaced ---- */

static void live(int http_port, int binary_port)
{
    sfc_error err;
    sfc_client *h = sfc_connect("127.0.0.1", http_port, SFC_HTTP, 10000, &err);
    sfc_client *b = sfc_connect("127.0.0.1", binary_port, SFC_BINARY, 10000, &err);
    CHECK(h && b);
    if (!h || !b) {
        fprintf(stderr, "live: %s\n", err.message);
        return;
    }
    sfc_characters lh, lb;
    CHECK(sfc_list_characters(h, &lh, &err) == SFC_OK);
    CHECK(sfc_list_characters(b, &lb, &err) == SFC_OK);
    CHECK(lh.n == lb.n && lh.n > 0);
    for (int i = 0; i < lh.n && i < lb.n; i++) {
        const sfc_character *x = &lh.characters[i], *y = &lb.characters[i];
        CHECK(strcmp(x->id, y->id) == 0 && x->n_vertices == y->n_vertices &&
              x->n_features == y->n_features && x->n_poses == y->n_poses);
        for (int f = 0; f < x->n_features && f < y->n_features; f++)
            CHECK(strcmp(x->features[f].id, y->features[f].id) == 0 &&
                  x->features[f].sketchable == y->features[f].sketchable);
    }
    const sfc_character *ch = &lh.characters[0];
    sfp_pose_request req;
    sfp_stroke st;
    static const float lip[] = {-3.2763f, -2.4415f, -1.5f, -2.09f, 0.0f, -2.131f,
                                1.5f, -2.09f, 3.2763f, -2.4415f};
    make_request(&req, &st);
    st.n = 5;
    st.uv = lip;
    req.mesh_format = SFP_MESH_RAW;
    sfc_pose_result rh, rb;
    CHECK(sfc_pose(h, ch->id, &req, &rh, &err) == SFC_OK);
    CHECK(sfc_pose(b, ch->id, &req, &rb, &err) == SFC_OK);
    if (rh.payload_ && rb.payload_) {
        CHECK(rh.reply.mesh_size == ch->n_vertices * 12 && rb.reply.mesh_size == rh.reply.mesh_size);
        CHECK(memcmp(rh.reply.mesh, rb.reply.mesh, rh.reply.mesh_size) == 0);
        CHECK(rh.reply.component == rb.reply.component);
    }
    sfc_pose_result_free(&rh);
    sfc_pose_result_free(&rb);
    /* The rig's weights (SFP_FLAG_RIG_WEIGHTS): one per example pose, in [0, 1],
     * the same over both transports, the mesh as asked. */
    CHECK(sfc_pose_flags(h, ch->id, &req, SFP_FLAG_RIG_WEIGHTS, &rh, &err) == SFC_OK);
    CHECK(sfc_pose_flags(b, ch->id, &req, SFP_FLAG_RIG_WEIGHTS, &rb, &err) == SFC_OK);
    if (rh.payload_ && rb.payload_) {
        CHECK(rh.reply.n_rig == ch->n_poses - 1 && rb.reply.n_rig == rh.reply.n_rig);
        for (int i = 0; i < rh.reply.n_rig; i++)
            CHECK(rh.reply.rig_weights[i] >= 0 && rh.reply.rig_weights[i] <= 1 &&
                  rh.reply.rig_weights[i] == rb.reply.rig_weights[i]);
        CHECK(rh.reply.mesh_size == ch->n_vertices * 12 && rh.reply.rig_residual_cm >= 0);
    }
    sfc_pose_result_free(&rh);
    sfc_pose_result_free(&rb);
    /* Error replies leave the connection usable. */
    sfc_request_set_view(&req, "sideways");
    CHECK(sfc_pose(h, ch->id, &req, &rh, &err) == SFC_ERR_SERVER && err.status == 400);
    CHECK(sfc_pose(b, ch->id, &req, &rb, &err) == SFC_ERR_SERVER && err.status == 400);
    sfc_mesh_result m;
    CHECK(sfc_mesh(h, ch->id, "no-such-pose", SFP_MESH_RAW, &m, &err) == SFC_ERR_SERVER &&
          err.status == 404);
    CHECK(sfc_mesh(b, "no-such-character", NULL, SFP_MESH_RAW, &m, &err) == SFC_ERR_SERVER &&
          err.status == 404);
    for (int k = 0; k < 2; k++) {
        sfc_client *c = k ? b : h;
        CHECK(sfc_mesh(c, ch->id, ch->n_poses > 1 ? ch->poses[1] : NULL, SFP_MESH_DRACO, &m,
                       &err) == SFC_OK && m.size > 0);
        sfc_mesh_result_free(&m);
    }
    /* Idle past the server's --idle-timeout-ms (if short), then call again. */
    const char *idle = getenv("SFC_IDLE_MS");
    if (idle) {
        sleep_ms(atoi(idle));
        sfc_characters again;
        CHECK(sfc_list_characters(h, &again, &err) == SFC_OK);
        sfc_characters_free(&again);
        CHECK(sfc_list_characters(b, &again, &err) == SFC_OK);
        sfc_characters_free(&again);
    }
    sfc_characters_free(&lh);
    sfc_characters_free(&lb);
    sfc_close(h);
    sfc_close(b);
}

int main(int argc, char **argv)
{
    signal(SIGPIPE, SIG_IGN);
    test_arguments();
    test_http_bodies();
    test_http_pose();
    test_timeout();
    test_binary();
    if (argc == 4 && strcmp(argv[1], "--live") == 0)
        live(atoi(argv[2]), atoi(argv[3]));
    printf("sfc-selfcheck: %d checks, %d failed\n", checks, failures);
    return failures != 0;
}
