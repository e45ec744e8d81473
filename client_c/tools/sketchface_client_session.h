/* The CLI's `session` subcommands (sketchface_client_session.c). */
#ifndef SKETCHFACE_CLIENT_SESSION_H
#define SKETCHFACE_CLIENT_SESSION_H

#include "cli.h"
#include "sfc_internal.h"

/* The server as --addr and --port named it: every address the name
 * resolves to, tried in turn until one connects. */
#define SFC_CLI_MAX_ADDRS 8
typedef struct sfc_cli_target {
    char addrs[SFC_CLI_MAX_ADDRS][SFC_ADDR_MAX];
    int n_addrs, port, timeout_ms;
} sfc_cli_target;

/* sfc_connect / sfc_session_join on the first of t's addresses that
 * accepts the connection (sketchface_client_cli.c, _session.c). */
sfc_client *sfc_cli_connect(const sfc_cli_target *t, sfc_transport transport, sfc_error *err);
sfc_session *sfc_cli_join(const sfc_cli_target *t, const char *session_id,
                          const sfc_session_options *opt, sfc_error *err);


/* argv[0] is the subcommand (create, watch, edit; bad for the tests); t's
 * port is the HTTP port. Returns the exit status. */
int sfc_cli_session(const sfc_cli_target *t, int argc, char **argv);

#endif
