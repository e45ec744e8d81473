/* sketchface-client: the sketchface server from the command line.
 *   sketchface-client [options] characters
 *   sketchface-client [options] mesh CHARACTER [--pose NAME] [--format drc|raw|obj] -o OUT
 *   sketchface-client [options] pose CHARACTER (--strokes S.json | --fps F.json)
 *                     [--view V] [--method M] [--format drc|raw|obj|weights] -o OUT
 *   sketchface-client [options] session create|watch|edit|bad ...  (sketchface_client_session.c)
 * Request files are those of `sketchface pose`; FP ids are mapped to indices
 * with the character list fetched from the server.
 * Conventions (docs/cli.md): --version, -h; exit 0 ok, 1 failure, 2 usage
 * error (one line on stderr, nothing sent), 3 an edit the server refused;
 * with -o - stdout holds only the mesh, the report goes to stderr. */
#include <errno.h>
#include <getopt.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "draco_codec.h"
#include "sketchface_client.h"
#include "sketchface_client_session.h"

#ifndef SKETCHFACE_VERSION
#define SKETCHFACE_VERSION "unknown"
#endif

static void usage(FILE *f)
{
    fprintf(f,
        "usage: sketchface-client [--addr A] [--port P] [--http|--binary] [--timeout MS] COMMAND\n"
        "       sketchface-client --version | --help\n"
        "commands:\n"
        "  characters\n"
        "      list the server's characters, their feature points and training poses\n"
        "  mesh CHARACTER [--pose NAME] [--format drc|raw|obj] -o OUT\n"
        "      a training pose's mesh (default: neutral)\n"
        "  pose CHARACTER (--strokes S.json | --fps F.json) [--view front|left|right|top]\n"
        "       [--method default|paper] [--format drc|raw|obj|weights] [--timings] -o OUT\n"
        "      pose from strokes and/or feature points; prints the chosen component and\n"
        "      each stroke's labels (FP ids)\n"
        "        S.json: {\"view\": \"front\", \"strokes\": [[[u,v], ...], ...]}\n"
        "        F.json: {\"feature_points\": {\"8.3\": [x,y,z], ...}}\n"
        "        (one file may hold both; --view/--method override the file's)\n"
        "options:\n"
        "  --addr A       the server's host name or IPv4/IPv6 address (default 127.0.0.1);\n"
        "                 every address a name has is tried in turn\n"
        "  --port P       port (default 8080 with --http, 8081 with --binary)\n"
        "  --http         HTTP/1.1 transport (default)\n"
        "  --binary       binary protocol transport (the server's --listen-binary port)\n"
        "  --timeout MS   per-request timeout (default 30000)\n"
        "formats (-o - writes to standard output):\n"
        "  drc  the Draco bitstream as the server sent it (default)\n"
        "  raw  little-endian float32 x, y, z per vertex, in the training OBJ's vertex order\n"
        "  obj  OBJ text decoded from Draco: positions are quantised and Draco may\n"
        "       reorder vertices, so the vertex order can differ from the training OBJ;\n"
        "       use raw for exact OBJ-order vertices\n"
        "  weights  (pose only) float32 weights of the character's morph basis, one per\n"
        "       target of GET /v1/characters/{id}/basis.glb: neutral + sum w_t target_t\n"
        "shared sessions (WebSocket, on the HTTP port):\n"
        "  session create CHARACTER                   prints the new session's id\n"
        "  session watch ID [--until-seq S] [--count N] [--name N]\n"
        "      print every event, one a line (welcome, state, pose, ack, error,\n"
        "      participants, closed)\n"
        "  session edit ID [--name N] [--repeat N] EDIT...\n"
        "      send each edit after the previous one's ack: undo, redo, clear,\n"
        "      @S.json (a stroke / set_fps edit), bin:S.json (strokes as a POSE frame),\n"
        "      or a JSON message; exit 3 if the server refused one\n"
        "exit status: 0 done, 1 failed, 2 usage error, 3 an edit refused\n");
}

static int fail(const char *what, const char *msg)
{
    fprintf(stderr, "sketchface-client: %s%s%s\n", what, *msg ? ": " : "", msg);
    return 1;
}

sfc_client *sfc_cli_connect(const sfc_cli_target *t, sfc_transport transport, sfc_error *err)
{
    sfc_client *c = NULL;
    for (int i = 0; i < t->n_addrs && !c; i++)
        if (!(c = sfc_connect(t->addrs[i], t->port, transport, t->timeout_ms, err)) &&
            err->code != SFC_ERR_CONNECT)
            break;
    return c;
}

typedef enum { FMT_DRC, FMT_RAW, FMT_OBJ, FMT_WEIGHTS } out_format;

/* A weights reply (SFP_MESH_WEIGHTS) as float32, one per target of the
 * basis it names (reported on info). */
static int write_weights(const char *output, FILE *info, const unsigned char *data, size_t size)
{
    static float w[65536];
    uint32_t basis;
    uint16_t n;
    sfp_status st = sfp_decode_weights(data, size, &basis, &n, w, sizeof w / sizeof *w);
    if (st != SFP_OK)
        return fail("weights", sfp_status_message(st));
    fprintf(info, "basis %08x, %u weights (GET /v1/characters/{id}/basis.glb)\n", (unsigned)basis,
            (unsigned)n);
    FILE *f = strcmp(output, "-") == 0 ? stdout : fopen(output, "wb");
    if (!f)
        return fail(output, strerror(errno));
    int werr = n && fwrite(w, sizeof *w, n, f) != n; /* little-endian hosts (x86-64, arm64) */
    werr |= f == stdout ? fflush(f) != 0 : fclose(f) != 0;
    return werr ? fail(output, "write failed") : 0;
}

/* Write a mesh as received (drc/raw), or decode Draco into OBJ text. */
static int write_mesh(const char *output, out_format fmt, const char *character,
                      const unsigned char *data, size_t size)
{
    int n_vertices = 0, n_triangles = 0;
    float *positions = NULL;
    int *triangles = NULL;
    if (fmt == FMT_OBJ) {
        sf_error derr = {0};
        if (sf_draco_decode(data, size, &n_vertices, &positions, &n_triangles, &triangles,
                            &derr) != SF_OK)
            return fail("Draco decode", derr.message);
    }
    FILE *f = strcmp(output, "-") == 0 ? stdout : fopen(output, "wb");
    int rc = 0;
    if (!f) {
        rc = fail(output, strerror(errno));
        goto out;
    }
    int werr = 0;
    if (fmt == FMT_OBJ) {
        werr |= fprintf(f, "# sketchface pose of %s (decoded from Draco: quantised positions, "
                           "vertex order may differ from the training OBJ)\n", character) < 0;
        for (int v = 0; v < n_vertices && !werr; v++)
            werr |= fprintf(f, "v %.5f %.5f %.5f\n", positions[3 * v], positions[3 * v + 1],
                            positions[3 * v + 2]) < 0;
        for (int t = 0; t < n_triangles && !werr; t++)
            werr |= fprintf(f, "f %d %d %d\n", triangles[3 * t] + 1, triangles[3 * t + 1] + 1,
                            triangles[3 * t + 2] + 1) < 0;
    } else {
        werr = size && fwrite(data, 1, size, f) != size;
    }
    if (f == stdout)
        werr |= fflush(f) != 0;
    else
        werr |= fclose(f) != 0;
    if (werr)
        rc = fail(output, "write failed");
out:
    free(positions);
    free(triangles);
    return rc;
}

static int server_fail(const char *what, const sfc_error *err)
{
    return fail(what, err->message);
}

static int cmd_characters(sfc_client *c)
{
    sfc_error err;
    sfc_characters list;
    if (sfc_list_characters(c, &list, &err) != SFC_OK)
        return server_fail("characters", &err);
    for (int i = 0; i < list.n; i++) {
        const sfc_character *ch = &list.characters[i];
        int sketchable = 0;
        for (int f = 0; f < ch->n_features; f++)
            sketchable += ch->features[f].sketchable;
        printf("%s: %u vertices, %u faces, %d feature points (%d sketchable), %d poses\n",
               ch->id, (unsigned)ch->n_vertices, (unsigned)ch->n_faces, ch->n_features,
               sketchable, ch->n_poses);
        printf("  poses:");
        for (int p = 0; p < ch->n_poses; p++)
            printf(" %s", ch->poses[p]);
        printf("\n");
        for (int f = 0; f < ch->n_features; f++) {
            const sfc_feature *fp = &ch->features[f];
            printf("  %-6s %-24s %-14s%s%s\n", fp->id, fp->name, fp->group,
                   fp->sketchable ? " sketchable" : "", fp->boundary ? " boundary" : "");
        }
    }
    sfc_characters_free(&list);
    return 0;
}

static int cmd_mesh(sfc_client *c, const char *character, const char *pose, out_format fmt,
                    const char *output)
{
    sfc_error err;
    sfc_mesh_result m;
    if (sfc_mesh(c, character, pose, fmt == FMT_RAW ? SFP_MESH_RAW : SFP_MESH_DRACO, &m, &err) !=
        SFC_OK)
        return server_fail("mesh", &err);
    int rc = write_mesh(output, fmt, character, m.data, m.size);
    sfc_mesh_result_free(&m);
    return rc;
}

static const char *fp_id(const sfc_character *ch, int f)
{
    static char buf[16];
    if (f < 0)
        return "-";
    if (f < ch->n_features)
        return ch->features[f].id;
    snprintf(buf, sizeof buf, "#%d", f);
    return buf;
}

static int cmd_pose(sfc_client *c, const char *character, const char *input, const char *view,
                    const char *method, out_format fmt, int timings, const char *output)
{
    sfc_error err;
    int m = method ? sfc_method_parse(method) : 0;
    size_t len;
    char *text = sfc_read_file(input, &len);
    if (!text)
        return fail(input, "cannot read");
    int rc = 1;
    sfc_characters list = {0};
    sfc_pose_json pj = {0};
    sfc_pose_result res = {0};
    const sfc_character *ch;
    if (sfc_list_characters(c, &list, &err) != SFC_OK) {
        server_fail("characters", &err);
        goto out;
    }
    if (!(ch = sfc_find_character(&list, character))) {
        fail(character, "no such character on the server (see `characters`)");
        goto out;
    }
    if (sfc_pose_json_parse(text, len, ch, &pj, &err) != SFC_OK) {
        fail(input, err.message);
        goto out;
    }
    if (view)
        sfc_request_set_view(&pj.req, view);
    if (method)
        pj.req.method = (uint8_t)m;
    pj.req.mesh_format = fmt == FMT_RAW       ? SFP_MESH_RAW
                         : fmt == FMT_WEIGHTS ? SFP_MESH_WEIGHTS
                                              : SFP_MESH_DRACO;
    if (sfc_pose(c, character, &pj.req, &res, &err) != SFC_OK) {
        server_fail("pose", &err);
        goto out;
    }
    const sfp_pose_reply *r = &res.reply;
    FILE *info = strcmp(output, "-") == 0 ? stderr : stdout;
    fprintf(info, "method %s, FP model component %d\n", pj.req.method ? "paper" : "default",
            r->component);
    for (int s = 0; s < r->n_strokes; s++) {
        const sfp_stroke_labels *l = &r->strokes[s];
        fprintf(info, "stroke %d (%u points):", s, (unsigned)l->n_points);
        for (int j = 0; j < l->n_placed; j++) {
            int f = l->placed[j].feature;
            fprintf(info, " %s(%s)@%.2f,%.2f", fp_id(ch, f),
                    f < ch->n_features ? ch->features[f].name : "?", l->placed[j].uv[0],
                    l->placed[j].uv[1]);
        }
        fprintf(info, "\n  point labels:");
        for (uint32_t t = 0; t < l->n_points; t++)
            fprintf(info, " %s", fp_id(ch, l->point_feature[t]));
        fprintf(info, "\n");
    }
    if (timings)
        fprintf(info, "server ms: labelling %.3f, completion %.3f, mesh %.3f, encoding %.3f\n",
                r->stage_ms[0], r->stage_ms[1], r->stage_ms[2], r->stage_ms[3]);
    if (r->mesh_format != pj.req.mesh_format || !r->mesh_size) {
        fail("pose", "the reply holds no mesh in the format asked for");
        goto out;
    }
    rc = fmt == FMT_WEIGHTS ? write_weights(output, info, r->mesh, r->mesh_size)
                            : write_mesh(output, fmt, character, r->mesh, r->mesh_size);
out:
    sfc_pose_result_free(&res);
    sfc_pose_json_free(&pj);
    sfc_characters_free(&list);
    free(text);
    return rc;
}

int main(int argc, char **argv)
{
    sf_cli_name("sketchface-client");
    enum { O_ADDR = 256, O_PORT, O_HTTP, O_BINARY, O_TIMEOUT, O_POSE, O_FORMAT, O_STROKES,
           O_FPS, O_VIEW, O_METHOD, O_TIMINGS, O_VERSION };
    static const struct option longopts[] = {
        {"addr", required_argument, NULL, O_ADDR},     {"port", required_argument, NULL, O_PORT},
        {"http", no_argument, NULL, O_HTTP},           {"binary", no_argument, NULL, O_BINARY},
        {"timeout", required_argument, NULL, O_TIMEOUT},
        {"pose", required_argument, NULL, O_POSE},     {"format", required_argument, NULL, O_FORMAT},
        {"strokes", required_argument, NULL, O_STROKES}, {"fps", required_argument, NULL, O_FPS},
        {"view", required_argument, NULL, O_VIEW},     {"method", required_argument, NULL, O_METHOD},
        {"timings", no_argument, NULL, O_TIMINGS},
        {"output", required_argument, NULL, 'o'},      {"help", no_argument, NULL, 'h'},
        {"version", no_argument, NULL, O_VERSION},
        {NULL, 0, NULL, 0}};
    const char *addr = "127.0.0.1", *pose = NULL, *format = "drc", *input = NULL, *view = NULL,
               *method = NULL, *output = NULL;
    int port = 0, timeout_ms = SFC_DEFAULT_TIMEOUT_MS, timings = 0;
    sfc_transport transport = SFC_HTTP;
    /* `session` has options of its own: the global ones come before it, so
     * it is the command when it is the first operand. */
    int session_at = 0;
    for (int i = 1; i < argc; i++) {
        if (argv[i][0] != '-') {
            session_at = strcmp(argv[i], "session") == 0 ? i : 0;
            break;
        }
        static const char *const with_value[] = {"--addr", "--port", "--timeout", "--pose",
                                                 "--format", "--strokes", "--fps", "--view",
                                                 "--method", "--output", "-o"};
        for (size_t k = 0; k < sizeof with_value / sizeof *with_value; k++)
            if (strcmp(argv[i], with_value[k]) == 0) {
                i++; /* its value */
                break;
            }
    }
    int ch;
    opterr = 0;
    while ((ch = getopt_long(session_at ? session_at : argc, argv, ":o:h", longopts, NULL)) != -1) {
        char *end;
        switch (ch) {
        case O_ADDR: addr = optarg; break;
        case O_PORT:
        case O_TIMEOUT: {
            errno = 0;
            long v = strtol(optarg, &end, 10);
            if (errno || *end || end == optarg || v < 1 || v > (ch == O_PORT ? 65535 : 3600000))
                return sf_cli_usage_error("%s must be a whole number in 1-%d, not '%s'",
                                           ch == O_PORT ? "--port" : "--timeout",
                                           ch == O_PORT ? 65535 : 3600000, optarg);
            if (ch == O_PORT)
                port = (int)v;
            else
                timeout_ms = (int)v;
            break;
        }
        case O_HTTP: transport = SFC_HTTP; break;
        case O_BINARY: transport = SFC_BINARY; break;
        case O_POSE: pose = optarg; break;
        case O_FORMAT: format = optarg; break;
        case O_STROKES: case O_FPS:
            if (input)
                return sf_cli_usage_error("give one of --strokes and --fps (a file may hold both)");
            input = optarg;
            break;
        case O_VIEW: view = optarg; break;
        case O_METHOD: method = optarg; break;
        case O_TIMINGS: timings = 1; break;
        case 'o': output = optarg; break;
        case 'h': usage(stdout); return 0;
        case O_VERSION: printf("sketchface-client %s\n", SKETCHFACE_VERSION); return 0;
        default: return sf_cli_bad_option(ch, argv);
        }
    }
    /* Every argument is checked before anything is resolved or sent. */
    if (session_at) {
        if (transport != SFC_HTTP)
            return sf_cli_usage_error("session runs on the HTTP port: leave out --binary");
        if (pose || input || view || method || timings || output || strcmp(format, "drc") != 0)
            return sf_cli_usage_error("--pose, --format, --strokes, --fps, --view, --method, "
                                       "--timings and -o are not for session");
        if (session_at + 1 < argc &&
            (!strcmp(argv[session_at + 1], "-h") || !strcmp(argv[session_at + 1], "--help"))) {
            usage(stdout);
            return 0;
        }
        sfc_cli_target t = {.port = port ? port : 8080, .timeout_ms = timeout_ms};
        sfc_error err;
        if ((t.n_addrs = sfc_resolve(addr, t.addrs, SFC_CLI_MAX_ADDRS, &err)) < 0)
            return fail("--addr", err.message);
        return sfc_cli_session(&t, argc - session_at - 1, argv + session_at + 1);
    }
    if (optind >= argc)
        return sf_cli_usage_error("missing command (characters, mesh, pose or session)");
    const char *cmd = argv[optind];
    int nargs = argc - optind - 1;
    out_format fmt;
    if (strcmp(format, "drc") == 0 || strcmp(format, "draco") == 0)
        fmt = FMT_DRC;
    else if (strcmp(format, "raw") == 0)
        fmt = FMT_RAW;
    else if (strcmp(format, "obj") == 0)
        fmt = FMT_OBJ;
    else if (strcmp(format, "weights") == 0)
        fmt = FMT_WEIGHTS;
    else
        return sf_cli_usage_error("--format must be drc, raw, obj or weights, not '%s'", format);
    int is_chars = strcmp(cmd, "characters") == 0, is_mesh = strcmp(cmd, "mesh") == 0,
        is_pose = strcmp(cmd, "pose") == 0;
    if (!is_chars && !is_mesh && !is_pose)
        return sf_cli_usage_error("unknown command '%s'", cmd);
    if (!is_chars && nargs == 0)
        return sf_cli_usage_error("%s needs CHARACTER", cmd);
    if (nargs > (is_chars ? 0 : 1))
        return sf_cli_usage_error("unexpected argument '%s'", argv[optind + 1 + !is_chars]);
    if (!is_chars && !output)
        return sf_cli_usage_error("missing -o OUT");
    if (is_chars && output)
        return sf_cli_usage_error("characters prints to stdout: leave out -o");
    if (is_pose && !input)
        return sf_cli_usage_error("missing --strokes S.json or --fps F.json");
    if (fmt == FMT_WEIGHTS && !is_pose)
        return sf_cli_usage_error("--format weights is for pose replies");
    if (!is_pose && (input || view || method || timings))
        return sf_cli_usage_error("--strokes, --fps, --view, --method and --timings are for pose");
    if (!is_mesh && pose)
        return sf_cli_usage_error("--pose is for mesh");
    if (method && sfc_method_parse(method) < 0)
        return sf_cli_usage_error("--method must be default or paper, not '%s'", method);
    sfc_cli_target t = {.port = port ? port : transport == SFC_BINARY ? 8081 : 8080,
                        .timeout_ms = timeout_ms};
    sfc_error err;
    if ((t.n_addrs = sfc_resolve(addr, t.addrs, SFC_CLI_MAX_ADDRS, &err)) < 0)
        return fail("--addr", err.message);
    sfc_client *c = sfc_cli_connect(&t, transport, &err);
    if (!c)
        return fail("connect", err.message);
    int rc;
    if (is_chars)
        rc = cmd_characters(c);
    else if (is_mesh)
        rc = cmd_mesh(c, argv[optind + 1], pose, fmt, output);
    else
        rc = cmd_pose(c, argv[optind + 1], input, view, method, fmt, timings, output);
    sfc_close(c);
    return rc;
}
