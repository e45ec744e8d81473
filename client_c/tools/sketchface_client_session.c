/* `sketchface-client session ...`: shared sessions from the command line,
 * over the library's WebSocket transport.
 *   session create CHARACTER                 prints the new session's id
 *   session watch ID [--until-seq S] [--count N] [--name N] [--rcvbuf B]
 *                 [--ready FILE] [--stall-until FILE]
 *                                            prints every event, one a line
 *   session edit ID [--name N] [--repeat N] EDIT...
 *                                            sends edits, each after the last's ack
 *   session bad ID unmasked|utf8|oversize    a broken frame; prints the close code
 *                                            (for the tests: not in --help, nor are
 *                                            watch's --rcvbuf, --ready, --stall-until)
 * Event lines: `welcome seq=S`, `state seq=S by=P edit=E`, `pose seq=S
 * component=C fps=DIGEST mesh=BYTES`, `ack seq=S`, `error status=N ...`,
 * `participants n=N`, `closed code=C`. DIGEST is a hash of the pose's FPs
 * (0.1 µm grid), equal on every client for one state. */
#include <errno.h>
#include <getopt.h>
#include <jansson.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "sketchface_client.h"
#include "sketchface_client_session.h"

static int fail(const char *what, const char *msg)
{
    fprintf(stderr, "sketchface-client session: %s%s%s\n", what, *msg ? ": " : "", msg);
    return 1;
}

static unsigned long long fps_digest(const sfp_pose_reply *p)
{
    unsigned long long h = 1469598103934665603ull; /* FNV-1a */
    for (int i = 0; i < 3 * p->n_features; i++) {
        long long q = (long long)(p->fps[i] * 1e5 + (p->fps[i] < 0 ? -0.5 : 0.5));
        for (int b = 0; b < 8; b++) {
            h ^= (unsigned long long)(q >> (8 * b)) & 0xff;
            h *= 1099511628211ull;
        }
    }
    return h;
}

static void print_event(const sfc_event *ev)
{
    if (ev->kind == SFC_EVENT_CLOSED) {
        printf("closed code=%d\n", ev->close_code);
    } else if (ev->kind == SFC_EVENT_POSE) {
        printf("pose seq=%lld component=%d fps=%016llx mesh=%u\n", (long long)ev->seq,
               (int)(int16_t)ev->pose.component, fps_digest(&ev->pose),
               (unsigned)ev->pose.mesh_size);
    } else {
        json_t *doc = json_loadb((const char *)ev->data, ev->len, 0, NULL);
        if (!strcmp(ev->type, "state")) {
            json_t *by = json_object_get(doc, "by");
            printf("state seq=%lld by=%lld edit=%s\n", (long long)ev->seq,
                   json_is_integer(by) ? (long long)json_integer_value(by) : 0ll,
                   json_string_value(json_object_get(doc, "edit")));
        } else if (!strcmp(ev->type, "welcome") || !strcmp(ev->type, "ack")) {
            printf("%s seq=%lld\n", ev->type, (long long)ev->seq);
        } else if (!strcmp(ev->type, "error")) {
            printf("error status=%d %s: %s\n", ev->status,
                   json_string_value(json_object_get(doc, "error")),
                   json_string_value(json_object_get(doc, "detail")));
        } else if (!strcmp(ev->type, "participants")) {
            printf("participants n=%zu\n", json_array_size(json_object_get(doc, "participants")));
        } else {
            printf("%s\n", ev->type);
        }
        json_decref(doc);
    }
    fflush(stdout);
}

typedef struct opts {
    sfc_session_options s;
    long long until_seq;
    long count, repeat;
    const char *ready, *stall_until;
} opts;

/* Options after the subcommand; leaves optind at the first operand. */
static int parse_opts(int argc, char **argv, opts *o)
{
    enum { O_NAME = 300, O_UNTIL, O_COUNT, O_RCVBUF, O_READY, O_STALL, O_REPEAT };
    static const struct option longopts[] = {
        {"name", required_argument, NULL, O_NAME},
        {"until-seq", required_argument, NULL, O_UNTIL},
        {"count", required_argument, NULL, O_COUNT},
        {"rcvbuf", required_argument, NULL, O_RCVBUF},
        {"ready", required_argument, NULL, O_READY},
        {"stall-until", required_argument, NULL, O_STALL},
        {"repeat", required_argument, NULL, O_REPEAT},
        {NULL, 0, NULL, 0}};
    o->until_seq = -1;
    o->count = -1;
    o->repeat = 1;
    optind = 1;
    opterr = 0;
    int ch;
    while ((ch = getopt_long(argc, argv, ":", longopts, NULL)) != -1) {
        char *end = NULL;
        long long v = 0;
        if (ch == '?' || ch == ':')
            return sf_cli_bad_option(ch, argv), -1;
        if (ch != O_NAME && ch != O_READY && ch != O_STALL) {
            errno = 0;
            v = strtoll(optarg, &end, 10);
            if (errno || *end || end == optarg || v < 0 || v > 1000000000) {
                const char *name = "";
                for (const struct option *lo = longopts; lo->name; lo++)
                    if (lo->val == ch)
                        name = lo->name;
                return sf_cli_usage_error("--%s must be a whole number in 0-1000000000, not '%s'",
                                           name, optarg), -1;
            }
        }
        switch (ch) {
        case O_NAME: o->s.name = optarg; break;
        case O_UNTIL: o->until_seq = v; break;
        case O_COUNT: o->count = (long)v; break;
        case O_RCVBUF: o->s.rcvbuf = (int)v; break;
        case O_READY: o->ready = optarg; break;
        case O_STALL: o->stall_until = optarg; break;
        case O_REPEAT: o->repeat = (long)v; break;
        default: return -1;
        }
    }
    return 0;
}

static void touch(const char *path)
{
    FILE *f = fopen(path, "w");
    if (f)
        fclose(f);
}

sfc_session *sfc_cli_join(const sfc_cli_target *t, const char *session_id,
                          const sfc_session_options *opt, sfc_error *err)
{
    sfc_session *s = NULL;
    for (int i = 0; i < t->n_addrs && !s; i++)
        if (!(s = sfc_session_join(t->addrs[i], t->port, session_id, opt, err)) &&
            err->code != SFC_ERR_CONNECT)
            break;
    return s;
}

static int cmd_watch(const sfc_cli_target *t, const char *id, const opts *o)
{
    sfc_error err;
    sfc_session *s = sfc_cli_join(t, id, &o->s, &err);
    if (!s)
        return fail("join", err.message);
    if (o->ready)
        touch(o->ready);
    /* A client that stops reading: the server must not wait for it. */
    while (o->stall_until && access(o->stall_until, F_OK) != 0)
        nanosleep(&(struct timespec){0, 20000000}, NULL);
    int rc = 0;
    for (long n = 0; o->count < 0 || n < o->count; n++) {
        sfc_event ev;
        if (sfc_session_next_event(s, -1, &ev, &err) != SFC_OK) {
            rc = fail("event", err.message);
            break;
        }
        print_event(&ev);
        int done = ev.kind == SFC_EVENT_CLOSED ||
                   (ev.kind == SFC_EVENT_POSE && o->until_seq >= 0 && ev.seq >= o->until_seq);
        sfc_event_free(&ev);
        if (done)
            break;
    }
    sfc_session_close(s);
    return rc;
}

/* The message for one EDIT argument; NULL (reported) if it can't be made.
 * *binary: a POSE frame (bin:FILE) rather than JSON. */
static char *edit_message(const char *arg, long ref, int *binary, size_t *len)
{
    *binary = 0;
    json_t *doc = NULL;
    if (!strcmp(arg, "undo") || !strcmp(arg, "redo") || !strcmp(arg, "clear")) {
        doc = json_pack("{s:s}", "type", arg);
    } else if (arg[0] == '@' || !strncmp(arg, "bin:", 4)) {
        const char *path = arg[0] == '@' ? arg + 1 : arg + 4;
        size_t n;
        char *text = sfc_read_file(path, &n);
        if (!text) {
            fail(path, "cannot read");
            return NULL;
        }
        if (arg[0] != '@') { /* strokes only: FP ids would need the character table */
            sfc_pose_json pj;
            sfc_error err;
            if (sfc_pose_json_parse(text, n, NULL, &pj, &err) != SFC_OK) {
                fail(path, err.message);
                free(text);
                return NULL;
            }
            pj.req.mesh_format = SFP_MESH_DRACO;
            sfp_buf b = {0};
            sfp_encode_pose_request(&b, (uint32_t)ref, &pj.req);
            sfc_pose_json_free(&pj);
            free(text);
            *binary = 1;
            *len = b.len;
            return (char *)b.data;
        }
        doc = json_loadb(text, n, 0, NULL);
        free(text);
        if (!json_is_object(doc)) {
            json_decref(doc);
            fail(path, "not a JSON object");
            return NULL;
        }
        json_object_set_new(doc, "type", json_string(json_object_get(doc, "strokes") ? "stroke"
                                                                                        : "set_fps"));
    } else {
        doc = json_loads(arg, 0, NULL);
        if (!json_is_object(doc)) {
            json_decref(doc);
            fail(arg, "an edit is undo, redo, clear, @FILE, bin:FILE or a JSON object");
            return NULL;
        }
    }
    if (!json_object_get(doc, "ref"))
        json_object_set_new(doc, "ref", json_integer(ref));
    char *text = json_dumps(doc, JSON_COMPACT);
    json_decref(doc);
    *len = text ? strlen(text) : 0;
    return text;
}

static int cmd_edit(const sfc_cli_target *t, const char *id, const opts *o, int n_edits,
                    char **edits)
{
    sfc_error err;
    sfc_session *s = sfc_cli_join(t, id, &o->s, &err);
    if (!s)
        return fail("join", err.message);
    int rc = 0;
    long ref = 0;
    for (long r = 0; r < o->repeat && rc != 1; r++) {
        for (int i = 0; i < n_edits && rc != 1; i++) {
            int binary;
            size_t len;
            char *msg = edit_message(edits[i], ++ref, &binary, &len);
            if (!msg || sfc_session_send(s, binary, msg, len, &err) != SFC_OK) {
                rc = msg ? fail("send", err.message) : 1;
                free(msg);
                break;
            }
            free(msg);
            /* Its ack or error; the broadcast states on the way are not ours. */
            for (;;) {
                sfc_event ev;
                if (sfc_session_next_event(s, -1, &ev, &err) != SFC_OK) {
                    rc = fail("event", err.message);
                    break;
                }
                int mine = ev.kind == SFC_EVENT_CLOSED || !strcmp(ev.type, "ack") ||
                           !strcmp(ev.type, "error");
                if (mine)
                    print_event(&ev);
                if (!strcmp(ev.type, "error"))
                    rc = 3;
                if (ev.kind == SFC_EVENT_CLOSED)
                    rc = 1;
                sfc_event_free(&ev);
                if (mine)
                    break;
            }
        }
    }
    sfc_session_close(s);
    return rc;
}

/* Frames the server must refuse, each with its close code. */
static int cmd_bad(const sfc_cli_target *t, const char *id, const opts *o, const char *kind)
{
    sfc_error err;
    sfc_session *s = sfc_cli_join(t, id, &o->s, &err);
    if (!s)
        return fail("join", err.message);
    sfc_code rc;
    if (!strcmp(kind, "unmasked")) { /* a client's frames must be masked: 1002 */
        static const char frame[] = "\x81\x0f{\"type\":\"undo\"}";
        rc = sfc_session_send_raw(s, frame, sizeof frame - 1, &err);
    } else if (!strcmp(kind, "utf8")) { /* a text message that is not UTF-8: 1007 */
        rc = sfc_session_send(s, 0, "\xff\xfe not utf-8", 13, &err);
    } else if (!strcmp(kind, "oversize")) { /* over --max-frame-bytes (1 MiB): 1009 */
        size_t n = (2u << 20);
        char *big = malloc(n);
        if (!big) {
            sfc_session_close(s);
            return fail("oversize", "out of memory");
        }
        memset(big, ' ', n);
        rc = sfc_session_send(s, 1, big, n, &err);
        free(big);
    } else {
        sfc_session_close(s);
        return fail(kind, "unknown kind (unmasked, utf8, oversize)");
    }
    if (rc != SFC_OK && rc != SFC_ERR_IO) { /* the server may close before all is sent */
        sfc_session_close(s);
        return fail("send", err.message);
    }
    for (;;) {
        sfc_event ev;
        if (sfc_session_next_event(s, -1, &ev, &err) != SFC_OK) {
            sfc_session_close(s);
            return fail("event", err.message);
        }
        int closed = ev.kind == SFC_EVENT_CLOSED;
        if (closed)
            print_event(&ev);
        sfc_event_free(&ev);
        if (closed)
            break;
    }
    sfc_session_close(s);
    return 0;
}

int sfc_cli_session(const sfc_cli_target *t, int argc, char **argv)
{
    /* argv[0] is the subcommand. */
    if (argc < 1)
        return sf_cli_usage_error("session needs a command (create, watch or edit)");
    const char *sub = argv[0];
    int is_create = !strcmp(sub, "create"), is_watch = !strcmp(sub, "watch"),
        is_edit = !strcmp(sub, "edit"), is_bad = !strcmp(sub, "bad");
    if (!is_create && !is_watch && !is_edit && !is_bad)
        return sf_cli_usage_error("unknown session command '%s' (create, watch or edit)", sub);
    opts o = {0};
    if (parse_opts(argc, argv, &o) != 0)
        return 2;
    o.s.timeout_ms = t->timeout_ms;
    int nargs = argc - optind;
    char **args = argv + optind;
    int want = is_create || is_watch ? 1 : 2;
    if (nargs < want)
        return sf_cli_usage_error("session %s needs %s", sub,
                                   is_create ? "CHARACTER"
                                   : is_watch ? "a session ID"
                                   : is_edit  ? "a session ID and at least one EDIT"
                                              : "a session ID and a kind");
    if (nargs > want && !is_edit)
        return sf_cli_usage_error("unexpected argument '%s'", args[want]);
    if (is_bad && strcmp(args[1], "unmasked") && strcmp(args[1], "utf8") &&
        strcmp(args[1], "oversize"))
        return sf_cli_usage_error("session bad: unknown kind '%s' (unmasked, utf8, oversize)",
                                   args[1]);
    if (is_create) {
        sfc_error err;
        sfc_client *c = sfc_cli_connect(t, SFC_HTTP, &err);
        if (!c)
            return fail("connect", err.message);
        char id[SFC_SESSION_ID_SIZE];
        sfc_code rc = sfc_session_create(c, args[0], id, &err);
        sfc_close(c);
        if (rc != SFC_OK)
            return fail("create", err.message);
        printf("%s\n", id);
        return 0;
    }
    if (is_watch)
        return cmd_watch(t, args[0], &o);
    if (is_edit)
        return cmd_edit(t, args[0], &o, nargs - 1, args + 1);
    return cmd_bad(t, args[0], &o, args[1]);
}
