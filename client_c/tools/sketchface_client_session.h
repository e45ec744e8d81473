/* The CLI's `session` subcommands (sketchface_client_session.c). */
#ifndef SKETCHFACE_CLIENT_SESSION_H
#define SKETCHFACE_CLIENT_SESSION_H

/* argv[0] is the subcommand (create, watch, edit, bad); port is the HTTP
 * port. Returns the exit status. */
int sfc_cli_session(const char *addr, int port, int timeout_ms, int argc, char **argv);

#endif
