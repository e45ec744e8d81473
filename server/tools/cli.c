#include "cli.h"

#include <getopt.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

static const char *tool = "sketchface";

void sf_cli_name(const char *name) { tool = name; }

int sf_cli_usage_error(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "%s: ", tool);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fprintf(stderr, "\ntry '%s --help'\n", tool);
    return 2;
}

int sf_cli_bad_option(int ch, char **argv)
{
    const char *arg = argv[optind - 1];
    if (ch == ':')
        return sf_cli_usage_error("option '%s' needs a value", arg);
    if (optopt && strncmp(arg, "--", 2) == 0 && strchr(arg, '='))
        return sf_cli_usage_error("option '%.*s' takes no value", (int)(strchr(arg, '=') - arg),
                                  arg);
    if (optopt)
        return sf_cli_usage_error("unknown option '-%c'", optopt);
    return sf_cli_usage_error("unknown option '%s'", arg);
}
