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

#include "character.h"
#include "model.h"
#include "model_file.h"
#include "model_summary.h"
#include "cli.h"

#ifndef SKETCHFACE_VERSION
#define SKETCHFACE_VERSION "unknown"
#endif

static void usage(FILE *f)
{
    fprintf(f,
            "usage: sketchface-train CHARACTER_DIR -o FILE [options]\n"
            "       sketchface-train --summary FILE\n"
            "  -o, --output FILE   model file to write\n"
            "  -q, --quiet         no progress output\n"
            "      --fp-k N        FP pose MPPCA components (default 1)\n"
            "      --fp-q N        FP pose MPPCA latent dimension (default 22)\n"
            "      --dual-q N      dual PPCA latent size, both spaces (default n-1;\n"
            "                      the variance floor keeps the numerical rank)\n"
            "      --map-k N       dual PPCA mapping components (default 1)\n"
            "      --seed N        K-means seed (default 1)\n"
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
    enum { OPT_FP_K = 256, OPT_FP_Q, OPT_DUAL_Q, OPT_MAP_K, OPT_SEED, OPT_SUMMARY, OPT_VERSION };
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
        {NULL, 0, NULL, 0}};
    sf_train_opts opts;
    sf_train_opts_default(&opts);
    const char *output = NULL, *summary = NULL;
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
        default: return sf_cli_bad_option(ch, argv);
        }
    }
    if (summary && (optind != argc || output))
        return sf_cli_usage_error("--summary FILE takes no CHARACTER_DIR or -o");
    if (!summary) {
        if (optind == argc)
            return sf_cli_usage_error("missing CHARACTER_DIR");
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
    const char *dir = argv[optind];
    progress_state ps = {NULL, isatty(STDERR_FILENO)};
    if (!quiet) {
        opts.progress = progress;
        opts.progress_ctx = &ps;
        fprintf(stderr, "loading %s\n", dir);
    }
    sf_character c;
    if (sf_character_load(dir, &c, &err) != SF_OK) {
        fprintf(stderr, "sketchface-train: %s\n", err.message);
        return 1;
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
