/* sketchface-train: fit all models of one character and write its model
 * file; or, with --summary, describe an existing model file.
 * Conventions (docs/cli.md): --version, -h; exit 0 ok, 1 failure, 2 usage
 * error (one line on stderr, before any training). */
#include <getopt.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <dirent.h>
#include <sys/stat.h>

#include "character.h"
#include "character_tables.h"
#include "feature_proposal.h"
#include "gltf_import.h"
#include "model.h"
#include "model_file.h"
#include "model_summary.h"
#include "cli.h"
#include "file_io.h"

#ifndef SKETCHFACE_VERSION
#define SKETCHFACE_VERSION "unknown"
#endif
#ifndef SKETCHFACE_CHARACTERS_DIR
#define SKETCHFACE_CHARACTERS_DIR "characters"
#endif

static void usage(FILE *f)
{
    fprintf(f,
            "usage: sketchface-train CHARACTER_DIR -o FILE [options]\n"
            "       sketchface-train --from-glb FILE.glb [--features FEATURES.tsv]\n"
            "                        [--contours CONTOURS.tsv] -o FILE [options]\n"
            "       sketchface-train --from-glb FILE.glb --propose-features OUT.tsv\n"
            "       sketchface-train --summary FILE\n"
            "  -o, --output FILE   model file to write\n"
            "  -q, --quiet         no progress output\n"
            "      --fp-k N        FP pose MPPCA components (default 1)\n"
            "      --fp-q N        FP pose MPPCA latent dimension (default 22)\n"
            "      --dual-q N      dual PPCA latent size, both spaces (default n-1;\n"
            "                      the variance floor keeps the numerical rank)\n"
            "      --map-k N       dual PPCA mapping components (default 1)\n"
            "      --seed N        K-means seed (default 1)\n"
            "      --from-glb FILE glTF binary: the mesh the neutral, each morph target\n"
            "                      (shape key) an example pose, metres (docs/own-character.md)\n"
            "      --features F    its FPs (features.tsv); without it, those of the\n"
            "                      character in --characters of the same topology\n"
            "      --contours C    its feature curves (contours.tsv; default: next to F;\n"
            "                      none there: shortest edge paths through the FPs)\n"
            "      --propose-features OUT  for a mesh of a new topology: write the FPs\n"
            "                      of the best-fitting face in --characters, carried\n"
            "                      onto it, to OUT (a features.tsv; - for stdout), each\n"
            "                      FP's confidence to stderr, and exit (no training)\n"
            "      --characters D  where to look for a character of the same topology\n"
            "                      (default " SKETCHFACE_CHARACTERS_DIR ")\n"
            "      --summary FILE  print what a model file holds and exit\n"
            "      --version       print the version and exit\n"
            "  progress goes to stderr, the model summary to stdout\n"
            "  exit status: 0 done, 1 failed, 2 usage error\n");
}

typedef struct progress_state {
    const char *stage;
    int tty;
} progress_state;

static void progress(void *ctx, const char *stage, int iteration, double log_lik)
{
    progress_state *p = ctx;
    if (!p->stage || strcmp(p->stage, stage) != 0) {
        if (p->stage && p->tty)
            fputc('\n', stderr);
        p->stage = stage;
    }
    if (p->tty)
        fprintf(stderr, "\r  %-13s EM iteration %4d  log-likelihood %.6f", stage,
                iteration, log_lik);
    else if (iteration % 10 == 0) /* logs get every tenth iteration */
        fprintf(stderr, "  %s EM iteration %d log-likelihood %.6f\n", stage,
                iteration, log_lik);
}

/* The character folders in dir, in name order, one at a time: those with a
 * features.tsv that load (hidden ones, paths too long and unreadable
 * folders are skipped). */
typedef struct folder_walk {
    struct dirent **names;
    int n, i;
    const char *dir;
    char folder[768];
} folder_walk;

static void walk_start(folder_walk *w, const char *dir)
{
    memset(w, 0, sizeof *w);
    w->dir = dir;
    w->n = scandir(dir, &w->names, NULL, alphasort);
}

/* The next one into c (and w->folder): 1, or 0 at the end. */
static int walk_next(folder_walk *w, sf_character *c)
{
    while (w->i < w->n) {
        const char *name = w->names[w->i++]->d_name;
        char features[1024];
        int k = snprintf(w->folder, sizeof w->folder, "%s/%s", w->dir, name);
        struct stat st;
        if (name[0] == '.' || k < 0 || (size_t)k >= sizeof w->folder)
            continue;
        snprintf(features, sizeof features, "%s/features.tsv", w->folder);
        if (stat(features, &st) == 0 && sf_character_load(w->folder, c, NULL) == SF_OK)
            return 1;
    }
    return 0;
}

static void walk_end(folder_walk *w)
{
    for (int i = 0; i < w->n; i++)
        free(w->names[i]);
    free(w->names);
}

/* c's FPs: from features (and contours, or the contours.tsv beside it), or
 * else from the character folder in dir whose mesh has c's topology. */
static sf_code import_features(sf_character *c, const char *features, const char *contours,
                               const char *dir, int quiet, sf_error *err)
{
    char path[1024], cpath[1024];
    if (features) {
        if (!contours) {
            snprintf(cpath, sizeof cpath, "%s", features);
            char *slash = strrchr(cpath, '/');
            snprintf(slash ? slash + 1 : cpath, sizeof cpath - (size_t)(slash ? slash + 1 - cpath : 0),
                     "contours.tsv");
            contours = cpath;
        }
        struct stat st;
        int have_contours = stat(contours, &st) == 0;
        sf_code rc = sf_character_add_features(c, features, contours, err);
        if (rc == SF_OK && !have_contours)
            rc = sf_features_derive_contours(c, err);
        return rc;
    }
    /* In name order: where several share the topology, the first. */
    folder_walk w;
    sf_character known;
    sf_code rc = SF_ERR_INVALID;
    walk_start(&w, dir);
    while (rc == SF_ERR_INVALID && walk_next(&w, &known)) {
        int same = sf_character_same_topology(c, &known);
        sf_character_free(&known);
        if (!same)
            continue;
        if (!quiet)
            fprintf(stderr, "the mesh has %s's topology: its feature points and contours\n",
                    w.folder);
        snprintf(path, sizeof path, "%s/features.tsv", w.folder);
        snprintf(cpath, sizeof cpath, "%s/contours.tsv", w.folder);
        rc = sf_character_add_features(c, path, cpath, err);
    }
    walk_end(&w);
    if (rc != SF_ERR_INVALID)
        return rc;
    return sf_fail(err, SF_ERR_INVALID,
                   "%s: no character in %s has this mesh's topology (%d vertices, %d faces): "
                   "give its feature points with --features FEATURES.tsv", c->name, dir,
                   c->n_vertices, c->n_faces);
}

/* import_glb's features when they are to be proposed: none read. */
static const char PROPOSE[] = "";

/* c's FPs proposed from the character in dir whose face fits c's best
 * (feature_proposal.h), written to out as a features.tsv. */
static sf_code propose(sf_character *c, const char *dir, const char *out, int quiet, sf_error *err)
{
    sf_character refs[64]; /* the first 64 character folders: more than anyone has */
    const sf_character *ref[64];
    const double *neutral[64];
    int n = 0;
    folder_walk w;
    walk_start(&w, dir);
    while (n < 64 && walk_next(&w, &refs[n])) {
        ref[n] = &refs[n], neutral[n] = refs[n].poses;
        n++;
    }
    walk_end(&w);
    sf_fp_proposal p;
    sf_error why = {0};
    int chosen = -1;
    sf_code rc = SF_OK;
    if (sf_features_propose_best(ref, neutral, n, c, &p, &chosen, &why) != SF_OK)
        rc = sf_fail(err, SF_ERR_INVALID, "%s: no face in %s aligns with this mesh (Y up, facing "
                     "+Z): place its feature points by hand (%s)", c->name, dir, why.message);
    if (rc == SF_OK) {
        FILE *f = strcmp(out, "-") ? fopen(out, "w") : stdout;
        int ok = f && sf_character_write_features(c, f) == 0;
        ok = f && (f == stdout ? fflush(f) : fclose(f)) == 0 && ok;
        if (!ok)
            rc = sf_fail(err, SF_ERR_IO, "%s: cannot write the proposal", out);
        if (!quiet && ok) {
            fprintf(stderr, "%s fits to %.3f cm (scale %.3f):\n", refs[chosen].name, p.fit_rms_cm,
                    p.scale);
            for (int j = 0; j < c->n_features; j++)
                fprintf(stderr, "  %-6s %-16s vertex %6d  confidence %.2f\n", c->features[j].id,
                        c->features[j].name, c->features[j].vertex, p.confidence[j]);
            fprintf(stderr, "proposed feature points written to %s: check them, then train with "
                    "--features %s\n", out, out);
        }
        sf_fp_proposal_free(&p);
        sf_character_clear_features(c);
    }
    for (int i = 0; i < n; i++)
        sf_character_free(&refs[i]);
    return rc;
}

/* FILE.glb as a character named after the file. */
static sf_code import_glb(const char *glb, const char *features, const char *contours,
                          const char *dir, int quiet, sf_character *c, sf_error *err)
{
    size_t n;
    unsigned char *data = sf_file_read_all(glb, &n, err);
    if (!data)
        return err->code;
    char name[SF_NAME_LEN];
    const char *base = strrchr(glb, '/');
    snprintf(name, sizeof name, "%s", base ? base + 1 : glb);
    char *dot = strrchr(name, '.');
    if (dot && dot != name)
        *dot = 0;
    sf_code rc = sf_glb_read_character(data, n, name, SF_MIN_POSES, c, err);
    free(data);
    if (rc == SF_OK && features != PROPOSE &&
        (rc = import_features(c, features, contours, dir, quiet, err)) != SF_OK)
        sf_character_free(c);
    return rc;
}

static int parse_count(const char *s, const char *flag, int *out)
{
    char *end;
    long v = strtol(s, &end, 10);
    if (*s == '\0' || *end || v < 1 || v > 100000) {
        sf_cli_usage_error("%s needs a positive integer, got '%s'", flag, s);
        return 0;
    }
    *out = (int)v;
    return 1;
}

int main(int argc, char **argv)
{
    sf_cli_name("sketchface-train");
    enum { OPT_FP_K = 256, OPT_FP_Q, OPT_DUAL_Q, OPT_MAP_K, OPT_SEED, OPT_SUMMARY, OPT_VERSION,
           OPT_GLB, OPT_FEATURES, OPT_CONTOURS, OPT_CHARACTERS, OPT_PROPOSE };
    static const struct option longopts[] = {
        {"output", required_argument, NULL, 'o'},
        {"quiet", no_argument, NULL, 'q'},
        {"help", no_argument, NULL, 'h'},
        {"fp-k", required_argument, NULL, OPT_FP_K},
        {"fp-q", required_argument, NULL, OPT_FP_Q},
        {"dual-q", required_argument, NULL, OPT_DUAL_Q},
        {"map-k", required_argument, NULL, OPT_MAP_K},
        {"seed", required_argument, NULL, OPT_SEED},
        {"summary", required_argument, NULL, OPT_SUMMARY},
        {"version", no_argument, NULL, OPT_VERSION},
        {"from-glb", required_argument, NULL, OPT_GLB},
        {"features", required_argument, NULL, OPT_FEATURES},
        {"contours", required_argument, NULL, OPT_CONTOURS},
        {"characters", required_argument, NULL, OPT_CHARACTERS},
        {"propose-features", required_argument, NULL, OPT_PROPOSE},
        {NULL, 0, NULL, 0}};
    sf_train_opts opts;
    sf_train_opts_default(&opts);
    const char *output = NULL, *summary = NULL, *glb = NULL, *features = NULL, *contours = NULL;
    const char *characters = SKETCHFACE_CHARACTERS_DIR, *proposal = NULL;
    int quiet = 0, ch, v;
    opterr = 0;
    while ((ch = getopt_long(argc, argv, ":o:qh", longopts, NULL)) != -1) {
        switch (ch) {
        case 'o': output = optarg; break;
        case 'q': quiet = 1; break;
        case 'h': usage(stdout); return 0;
        case OPT_FP_K: if (!parse_count(optarg, "--fp-k", &opts.fp_k)) return 2; break;
        case OPT_FP_Q: if (!parse_count(optarg, "--fp-q", &opts.fp_q)) return 2; break;
        case OPT_DUAL_Q:
            if (!parse_count(optarg, "--dual-q", &v)) return 2;
            opts.dual.q_fp = opts.dual.q_mesh = v;
            break;
        case OPT_MAP_K: if (!parse_count(optarg, "--map-k", &opts.dual.k_map)) return 2; break;
        case OPT_SEED:
            if (!parse_count(optarg, "--seed", &v)) return 2;
            opts.seed = opts.dual.seed = (uint64_t)v;
            break;
        case OPT_SUMMARY: summary = optarg; break;
        case OPT_VERSION: printf("sketchface-train %s\n", SKETCHFACE_VERSION); return 0;
        case OPT_GLB: glb = optarg; break;
        case OPT_FEATURES: features = optarg; break;
        case OPT_CONTOURS: contours = optarg; break;
        case OPT_CHARACTERS: characters = optarg; break;
        case OPT_PROPOSE: proposal = optarg; break;
        default: return sf_cli_bad_option(ch, argv);
        }
    }
    if (summary && (optind != argc || output || glb))
        return sf_cli_usage_error("--summary FILE takes no CHARACTER_DIR, --from-glb or -o");
    if (!glb && (features || contours))
        return sf_cli_usage_error("--features and --contours go with --from-glb");
    if (glb && optind != argc)
        return sf_cli_usage_error("--from-glb takes no CHARACTER_DIR ('%s')", argv[optind]);
    if (proposal && (!glb || features || output))
        return sf_cli_usage_error("--propose-features goes with --from-glb, without --features or -o");
    if (glb && !output && !proposal)
        return sf_cli_usage_error("missing -o FILE");
    if (!summary && !glb) {
        if (optind == argc)
            return sf_cli_usage_error("missing CHARACTER_DIR (or --from-glb FILE.glb)");
        if (optind < argc - 1)
            return sf_cli_usage_error("unexpected argument '%s'", argv[optind + 1]);
        if (!output)
            return sf_cli_usage_error("missing -o FILE");
    }
    sf_error err = {0};
    sf_model model;
    if (summary) {
        if (sf_model_load(summary, &model, &err) != SF_OK) {
            fprintf(stderr, "sketchface-train: %s\n", err.message);
            return 1;
        }
        sf_model_print_summary(&model, summary, stdout);
        sf_model_free(&model);
        return 0;
    }
    const char *dir = glb ? glb : argv[optind];
    progress_state ps = {NULL, isatty(STDERR_FILENO)};
    if (!quiet) {
        opts.progress = progress;
        opts.progress_ctx = &ps;
        fprintf(stderr, "loading %s\n", dir);
    }
    sf_character c;
    if ((glb ? import_glb(glb, proposal ? PROPOSE : features, contours, characters, quiet, &c, &err)
             : sf_character_load(dir, &c, &err)) != SF_OK) {
        fprintf(stderr, "sketchface-train: %s\n", err.message);
        return 1;
    }
    if (proposal) {
        sf_code rc = propose(&c, characters, proposal, quiet, &err);
        sf_character_free(&c);
        if (rc != SF_OK)
            fprintf(stderr, "sketchface-train: %s\n", err.message);
        return rc == SF_OK ? 0 : 1;
    }
    if (!quiet)
        fprintf(stderr, "training %s: %d poses, %d vertices, %d feature points\n",
                c.name, c.n_poses, c.n_vertices, c.n_features);
    sf_code rc = sf_model_train(&c, &opts, &model, &err);
    sf_character_free(&c);
    if (ps.stage && ps.tty)
        fputc('\n', stderr);
    if (rc != SF_OK) {
        fprintf(stderr, "sketchface-train: training failed: %s\n", err.message);
        return 1;
    }
    size_t bytes = 0;
    rc = sf_model_save(&model, output, &bytes, &err);
    if (rc != SF_OK) {
        fprintf(stderr, "sketchface-train: %s\n", err.message);
        sf_model_free(&model);
        return 1;
    }
    if (!quiet)
        sf_model_print_summary(&model, output, stdout);
    sf_model_free(&model);
    return 0;
}
