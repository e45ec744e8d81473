/* sketchface: command-line posing and keyframe animation.
 *   sketchface pose --model FILE (--strokes S.json | --fps F.json)
 *                   [--view front|left|right|top] [--method default|paper]
 *                   [--format obj|raw|drc|glb] -o OUT
 * Prints each stroke's labels and the chosen mixture component.
 *   sketchface animate --model FILE --keyframes K.json [--fps 24] [--tension C]
 *                      [--obj-dir DIR] [--glb OUT.glb]
 * Samples the keyframes' cardinal spline (animation.h) into an OBJ per frame
 * and/or one glTF binary with a morph target per keyframe.
 * Conventions (docs/cli.md): --version, -h; exit 0 ok, 1 failure, 2 usage
 * error (one line on stderr); with -o - / --glb - stdout holds only the
 * mesh, the report goes to stderr. */
#include <errno.h>
#include <getopt.h>
#include <jansson.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "animation.h"
#include "draco_codec.h"
#include "keyframes_json.h"
#include "gltf_animation.h"
#include "gltf_plain.h"
#include "mesh_export.h"
#include "model_file.h"
#include "pose_json.h"
#include "posing.h"
#include "cli.h"

#ifndef SKETCHFACE_VERSION
#define SKETCHFACE_VERSION "unknown"
#endif

static void usage(FILE *f)
{
    fprintf(f,
            "usage: sketchface pose --model FILE (--strokes S.json | --fps F.json)\n"
            "                       [--view front|left|right|top] [--method default|paper]\n"
            "                       [--format obj|raw|drc|glb] -o OUT\n"
            "  glb: glTF 2.0 without extensions, in metres, with normals (DCC tools open it)\n"
            "  S.json: {\"view\": \"front\", \"strokes\": [[[u,v], ...], ...]}\n"
            "  F.json: {\"feature_points\": {\"8.3\": [x,y,z], ...}}\n"
            "  (one file may hold both; --view/--method override the file's)\n"
            "       sketchface animate --model FILE --keyframes K.json [--fps 24] [--tension C]\n"
            "                          [--obj-dir DIR] [--glb OUT.glb]\n"
            "  K.json: {\"tension\": 0, \"keyframes\": [{\"time\": 0.0, \"pose\": \"smile\"},\n"
            "           {\"time\": 0.5, \"feature_points\": {\"8.3\": [x,y,z], ...every FP...}}]}\n"
            "  (a keyframe may carry a \"name\"; --tension overrides the file's; at least one\n"
            "   of --obj-dir, which gets DIR/frame_0000.obj ..., and --glb)\n"
            "       sketchface --version | --help\n"
            "  -o - / --glb - write the mesh or GLB alone to stdout (the report goes to stderr)\n"
            "  exit status: 0 done, 1 failed, 2 usage error\n");
}

static char *read_all(const char *path, size_t *len)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return NULL;
    size_t cap = 1 << 16, n = 0;
    char *buf = malloc(cap);
    for (size_t got; buf && (got = fread(buf + n, 1, cap - n, f)) > 0;) {
        n += got;
        if (n == cap) {
            char *nb = cap < (1u << 30) ? realloc(buf, cap *= 2) : NULL;
            if (!nb) {
                free(buf);
                buf = NULL;
            } else {
                buf = nb;
            }
        }
    }
    fclose(f);
    *len = n;
    return buf;
}

static int fail(const char *what, const char *msg)
{
    fprintf(stderr, "sketchface: %s%s%s\n", what, *msg ? ": " : "", msg);
    return 1;
}

/* Both commands read a model and one JSON input; 0, or 1 with the error
 * printed and nothing left to free. */
static int load_inputs(const char *model_path, const char *input, sf_model *model,
                       char **text, size_t *len)
{
    sf_error err = {0};
    if (sf_model_load(model_path, model, &err) != SF_OK)
        return fail("model", err.message);
    if (!(*text = read_all(input, len))) {
        sf_model_free(model);
        return fail(input, "cannot read");
    }
    return 0;
}

static int pose_main(int argc, char **argv)
{
    static const struct option longopts[] = {
        {"model", required_argument, NULL, 'm'}, {"strokes", required_argument, NULL, 's'},
        {"fps", required_argument, NULL, 'f'},   {"view", required_argument, NULL, 'v'},
        {"method", required_argument, NULL, 'M'}, {"format", required_argument, NULL, 'F'},
        {"output", required_argument, NULL, 'o'}, {"help", no_argument, NULL, 'h'},
        {NULL, 0, NULL, 0}};
    const char *model_path = NULL, *input = NULL, *view = NULL, *method = NULL,
               *format = "obj", *output = NULL;
    int ch;
    optind = 2;
    opterr = 0;
    while ((ch = getopt_long(argc, argv, ":o:h", longopts, NULL)) != -1) {
        switch (ch) {
        case 'm': model_path = optarg; break;
        case 's': case 'f':
            if (input)
                return sf_cli_usage_error("give one of --strokes and --fps (a file may hold both)");
            input = optarg;
            break;
        case 'v': view = optarg; break;
        case 'M': method = optarg; break;
        case 'F': format = optarg; break;
        case 'o': output = optarg; break;
        case 'h': usage(stdout); return 0;
        default: return sf_cli_bad_option(ch, argv);
        }
    }
    if (optind != argc)
        return sf_cli_usage_error("unexpected argument '%s'", argv[optind]);
    if (!model_path)
        return sf_cli_usage_error("missing --model FILE");
    if (!input)
        return sf_cli_usage_error("missing --strokes S.json or --fps F.json");
    if (!output)
        return sf_cli_usage_error("missing -o OUT");
    if (strcmp(format, "obj") != 0 && strcmp(format, "raw") != 0 && strcmp(format, "drc") != 0 &&
        strcmp(format, "glb") != 0)
        return sf_cli_usage_error("--format must be obj, raw, drc or glb, not '%s'", format);
    /* Every option checked before the model is read. */
    sf_error err = {0};
    sf_view view_v;
    sf_method method_v;
    if (view && sf_view_named(view, &view_v, &err) != SF_OK)
        return sf_cli_usage_error("--view: %s", err.message);
    if (method && sf_method_parse(method, &method_v, &err) != SF_OK)
        return sf_cli_usage_error("--method: %s", err.message);
    sf_model model;
    size_t len;
    char *text;
    if (load_inputs(model_path, input, &model, &text, &len) != 0)
        return 1;
    sf_pose_json pj;
    sf_poser poser;
    sf_pose_result res = {0};
    int rc = 1;
    if (sf_pose_json_parse(text, len, &model, &pj, &err) != SF_OK) {
        fail(input, err.message);
        goto out_model;
    }
    if (view)
        pj.req.view = view_v;
    if (method)
        pj.req.method = method_v;
    pj.req.want_mesh = 1;
    if (sf_poser_init(&poser, &model, &err) != SF_OK) {
        fail("model", err.message);
        goto out_json;
    }
    if (sf_pose(&poser, &pj.req, &res, &err) != SF_OK) {
        fail("pose", err.message);
        goto out_poser;
    }
    const sf_character *c = &model.character;
    /* The report: on stdout beside a mesh file, on stderr when the mesh is stdout. */
    FILE *info = strcmp(output, "-") == 0 ? stderr : stdout;
    fprintf(info, "method %s, FP model component %d\n", sf_method_name(pj.req.method),
            res.component);
    for (int s = 0; s < res.n_strokes; s++) {
        const sf_stroke_labels *l = &res.labels[s];
        fprintf(info, "stroke %d (%d points):", s, l->n_points);
        for (int j = 0; j < l->n_placed; j++)
            fprintf(info, " %s(%s)@%.2f,%.2f", c->features[l->placed[j].feature].id,
                    c->features[l->placed[j].feature].name, l->placed[j].uv[0],
                    l->placed[j].uv[1]);
        fprintf(info, "\n  point labels:");
        for (int t = 0; t < l->n_points; t++)
            fprintf(info, " %s", c->features[l->point_feature[t]].id);
        fprintf(info, "\n");
    }
    FILE *f = strcmp(output, "-") == 0 ? stdout : fopen(output, "wb");
    if (!f) {
        fail(output, "cannot create");
        goto out_result;
    }
    int werr;
    if (strcmp(format, "drc") == 0) {
        /* One encode: not worth learning a template (the same bytes). */
        sf_draco_opts dopts = {.position_bits = 14, .speed = 5, .draco_writer = 1};
        sf_draco_encoder *enc = sf_draco_encoder_new(c, &dopts, &err);
        const unsigned char *data;
        size_t size;
        werr = !enc || sf_draco_encode(enc, res.vertices, &data, &size, &err) != SF_OK ||
               fwrite(data, 1, size, f) != size;
        sf_draco_encoder_free(enc);
    } else if (strcmp(format, "glb") == 0) {
        sf_gltf_buf glb = {0};
        werr = sf_gltf_write_plain(c, res.vertices, &glb, &err) != SF_OK ||
               fwrite(glb.data, 1, glb.len, f) != glb.len;
        free(glb.data);
    } else {
        werr = strcmp(format, "raw") == 0 ? sf_write_raw(f, c->n_vertices, res.vertices)
                                          : sf_write_obj(f, c, res.vertices);
    }
    if ((f == stdout ? fflush(f) : fclose(f)) != 0 || werr != 0)
        fail(output, "write failed");
    else
        rc = 0;
out_result:
    sf_pose_result_free(&res);
out_poser:
    sf_poser_free(&poser);
out_json:
    sf_pose_json_free(&pj);
out_model:
    free(text);
    sf_model_free(&model);
    return rc;
}

/* Every frame's FPs posed and written as DIR/frame_NNNN.obj. */
static int write_obj_frames(const char *dir, const sf_model *m, const sf_keyframes *k,
                            const sf_anim_frames *frames)
{
    if (mkdir(dir, 0777) != 0 && errno != EEXIST)
        return fail(dir, strerror(errno));
    const sf_character *c = &m->character;
    size_t path_len = strlen(dir) + 32;
    char *path = malloc(path_len);
    double *fps = malloc(sizeof *fps * k->dim),
           *mesh = malloc(sizeof *mesh * 3 * c->n_vertices);
    int rc = 0;
    if (!path || !fps || !mesh)
        rc = fail("animate", "out of memory");
    for (int j = 0; j < frames->n_frames && rc == 0; j++) {
        sf_error err = {0};
        sf_spline_blend(frames->weights + (size_t)j * k->n, k->n, k->values, k->dim, fps);
        if (sf_model_fps_to_mesh(m, fps, mesh, &err) != SF_OK) {
            rc = fail("animate", err.message);
            break;
        }
        snprintf(path, path_len, "%s/frame_%04d.obj", dir, j);
        FILE *f = fopen(path, "wb");
        if (!f) {
            rc = fail(path, "cannot create");
            break;
        }
        int werr = sf_write_obj(f, c, mesh);
        if (fclose(f) != 0 || werr != 0)
            rc = fail(path, "write failed");
    }
    free(path), free(fps), free(mesh);
    return rc;
}

static int animate_main(int argc, char **argv)
{
    static const struct option longopts[] = {
        {"model", required_argument, NULL, 'm'},   {"keyframes", required_argument, NULL, 'k'},
        {"fps", required_argument, NULL, 'f'},     {"tension", required_argument, NULL, 't'},
        {"obj-dir", required_argument, NULL, 'd'}, {"glb", required_argument, NULL, 'g'},
        {"help", no_argument, NULL, 'h'},          {NULL, 0, NULL, 0}};
    const char *model_path = NULL, *input = NULL, *obj_dir = NULL, *glb = NULL;
    double fps = SF_ANIM_DEFAULT_FPS, tension = -1;
    int ch;
    char *end;
    optind = 2;
    opterr = 0;
    while ((ch = getopt_long(argc, argv, ":h", longopts, NULL)) != -1) {
        switch (ch) {
        case 'm': model_path = optarg; break;
        case 'k': input = optarg; break;
        case 'f':
            fps = strtod(optarg, &end);
            if (end == optarg || *end || !(fps > 0 && fps <= SF_ANIM_MAX_FPS))
                return sf_cli_usage_error("--fps must be a number in (0, 240], not '%s'", optarg);
            break;
        case 't':
            tension = strtod(optarg, &end);
            if (end == optarg || *end || !(tension >= 0 && tension < 1))
                return sf_cli_usage_error("--tension must be a number in [0, 1), not '%s'", optarg);
            break;
        case 'd': obj_dir = optarg; break;
        case 'g': glb = optarg; break;
        case 'h': usage(stdout); return 0;
        default: return sf_cli_bad_option(ch, argv);
        }
    }
    if (optind != argc)
        return sf_cli_usage_error("unexpected argument '%s'", argv[optind]);
    if (!model_path)
        return sf_cli_usage_error("missing --model FILE");
    if (!input)
        return sf_cli_usage_error("missing --keyframes K.json");
    if (!obj_dir && !glb)
        return sf_cli_usage_error("missing --obj-dir DIR or --glb OUT.glb");
    /* The report: on stdout, unless the GLB is. */
    FILE *info = glb && strcmp(glb, "-") == 0 ? stderr : stdout;
    sf_error err = {0};
    sf_model model;
    size_t len;
    char *text;
    if (load_inputs(model_path, input, &model, &text, &len) != 0)
        return 1;
    int rc = 1;
    sf_keyframes keys;
    sf_anim_frames frames = {0};
    sf_gltf_buf out = {0};
    if (sf_keyframes_json_parse(text, len, &model, tension, &keys, &err) != SF_OK) {
        fail(input, err.message);
        goto out_model;
    }
    if (sf_animation_frames_timed(keys.times, keys.timing, keys.n, keys.tension, fps, &frames,
                                  &err) != SF_OK) {
        fail("animate", err.message);
        goto out_keys;
    }
    fprintf(info, "%d keyframes from %g to %g s, tension %g: %d frames at %g fps\n", keys.n,
            keys.times[0], keys.times[keys.n - 1], keys.tension, frames.n_frames, fps);
    /* The GLB is built first: a file glTF cannot hold leaves no OBJs behind. */
    if (glb) {
        if (model.dual.map.k > 1)
            fprintf(stderr, "sketchface: warning: the model has %d FP-to-mesh mapping components; "
                            "the glTF frames blend the keyframe meshes, which posing each frame "
                            "could not match exactly\n", model.dual.map.k);
        if (sf_gltf_keyframe_animation(&model, &keys, fps, &out, NULL, &err) != SF_OK) {
            fail(glb, err.message);
            goto out_keys;
        }
    }
    if (obj_dir) {
        if (write_obj_frames(obj_dir, &model, &keys, &frames) != 0)
            goto out_keys;
        fprintf(info, "wrote %s/frame_0000.obj .. frame_%04d.obj\n", obj_dir,
                frames.n_frames - 1);
    }
    if (glb) {
        FILE *f = strcmp(glb, "-") == 0 ? stdout : fopen(glb, "wb");
        if (!f) {
            fail(glb, "cannot create");
            goto out_keys;
        }
        int werr = fwrite(out.data, 1, out.len, f) != out.len;
        if ((f == stdout ? fflush(f) : fclose(f)) != 0 || werr) {
            fail(glb, "write failed");
            goto out_keys;
        }
        if (f != stdout)
            printf("wrote %s (%zu bytes, %d morph targets)\n", glb, out.len, keys.n);
    }
    rc = 0;
out_keys:
    sf_keyframes_free(&keys);
out_model:
    free(out.data);
    sf_anim_frames_free(&frames);
    free(text);
    sf_model_free(&model);
    return rc;
}

int main(int argc, char **argv)
{
    sf_cli_name("sketchface");
    if (argc < 2)
        return sf_cli_usage_error("missing command (pose or animate)");
    const char *cmd = argv[1];
    if (strcmp(cmd, "pose") == 0)
        return pose_main(argc, argv);
    if (strcmp(cmd, "animate") == 0)
        return animate_main(argc, argv);
    if (strcmp(cmd, "--help") == 0 || strcmp(cmd, "-h") == 0 || strcmp(cmd, "help") == 0) {
        usage(stdout);
        return 0;
    }
    if (strcmp(cmd, "--version") == 0) {
        printf("sketchface %s\n", SKETCHFACE_VERSION);
        return 0;
    }
    if (cmd[0] == '-')
        return sf_cli_usage_error("unknown option '%s'", cmd);
    return sf_cli_usage_error("unknown command '%s'", cmd);
}
