/* sketchface: command-line posing.
 *   sketchface pose --model FILE (--strokes S.json | --fps F.json)
 *                   [--view front|left|right|top] [--method default|paper]
 *                   [--format obj|raw|drc] -o OUT
 * Prints each stroke's labels and the chosen mixture component. */
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "draco_codec.h"
#include "mesh_export.h"
#include "model_file.h"
#include "pose_json.h"
#include "posing.h"

static void usage(FILE *f)
{
    fprintf(f,
            "usage: sketchface pose --model FILE (--strokes S.json | --fps F.json)\n"
            "                       [--view front|left|right|top] [--method default|paper]\n"
            "                       [--format obj|raw|drc] -o OUT\n"
            "  S.json: {\"view\": \"front\", \"strokes\": [[[u,v], ...], ...]}\n"
            "  F.json: {\"feature_points\": {\"8.3\": [x,y,z], ...}}\n"
            "  (one file may hold both; --view/--method override the file's)\n");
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

int main(int argc, char **argv)
{
    if (argc < 2 || strcmp(argv[1], "pose") != 0) {
        usage(argc >= 2 && strcmp(argv[1], "--help") == 0 ? stdout : stderr);
        return argc >= 2 && strcmp(argv[1], "--help") == 0 ? 0 : 2;
    }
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
    while ((ch = getopt_long(argc, argv, "o:h", longopts, NULL)) != -1) {
        switch (ch) {
        case 'm': model_path = optarg; break;
        case 's': case 'f':
            if (input)
                return fail("give one of --strokes and --fps (a file may hold both)", "");
            input = optarg;
            break;
        case 'v': view = optarg; break;
        case 'M': method = optarg; break;
        case 'F': format = optarg; break;
        case 'o': output = optarg; break;
        case 'h': usage(stdout); return 0;
        default: usage(stderr); return 2;
        }
    }
    if (!model_path || !input || !output || optind != argc) {
        usage(stderr);
        return 2;
    }
    if (strcmp(format, "obj") != 0 && strcmp(format, "raw") != 0 && strcmp(format, "drc") != 0)
        return fail("--format must be obj, raw or drc", "");
    sf_error err = {0};
    sf_model model;
    if (sf_model_load(model_path, &model, &err) != SF_OK)
        return fail("model", err.message);
    size_t len;
    char *text = read_all(input, &len);
    if (!text) {
        sf_model_free(&model);
        return fail(input, "cannot read");
    }
    sf_pose_json pj;
    sf_poser poser;
    sf_pose_result res = {0};
    int rc = 1;
    if (sf_pose_json_parse(text, len, &model, &pj, &err) != SF_OK) {
        fail(input, err.message);
        goto out_model;
    }
    if ((view && sf_view_named(view, &pj.req.view, &err) != SF_OK) ||
        (method && sf_method_parse(method, &pj.req.method, &err) != SF_OK)) {
        fail("option", err.message);
        goto out_json;
    }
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
    printf("method %s, FP model component %d\n", sf_method_name(pj.req.method), res.component);
    for (int s = 0; s < res.n_strokes; s++) {
        const sf_stroke_labels *l = &res.labels[s];
        printf("stroke %d (%d points):", s, l->n_points);
        for (int j = 0; j < l->n_placed; j++)
            printf(" %s(%s)@%.2f,%.2f", c->features[l->placed[j].feature].id,
                   c->features[l->placed[j].feature].name, l->placed[j].uv[0], l->placed[j].uv[1]);
        printf("\n  point labels:");
        for (int t = 0; t < l->n_points; t++)
            printf(" %s", c->features[l->point_feature[t]].id);
        printf("\n");
    }
    FILE *f = strcmp(output, "-") == 0 ? stdout : fopen(output, "wb");
    if (!f) {
        fail(output, "cannot create");
        goto out_result;
    }
    int werr;
    if (strcmp(format, "drc") == 0) {
        sf_draco_opts dopts = {.position_bits = 14, .speed = 5};
        sf_draco_encoder *enc = sf_draco_encoder_new(c, &dopts, &err);
        const unsigned char *data;
        size_t size;
        werr = !enc || sf_draco_encode(enc, res.vertices, &data, &size, &err) != SF_OK ||
               fwrite(data, 1, size, f) != size;
        sf_draco_encoder_free(enc);
    } else {
        werr = strcmp(format, "raw") == 0 ? sf_write_raw(f, c->n_vertices, res.vertices)
                                          : sf_write_obj(f, c, res.vertices);
    }
    if ((f != stdout && fclose(f) != 0) || werr != 0)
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
