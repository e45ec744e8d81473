/* What every command-line tool says the same way (docs/cli.md): a usage
 * error is one line naming the problem and a pointer to --help, exit 2. */
#ifndef SF_CLI_H
#define SF_CLI_H

/* The tool's name in its messages (set once, first thing in main). */
void sf_cli_name(const char *name);

/* "NAME: <message>" and "try 'NAME --help'" on stderr; returns 2. */
__attribute__((format(printf, 1, 2))) int sf_cli_usage_error(const char *fmt, ...);

/* The usage error for getopt_long's '?' or ':' (optstring starting with
 * ':', opterr 0): an unknown option, or one missing or refusing a value. */
int sf_cli_bad_option(int ch, char **argv);

#endif
