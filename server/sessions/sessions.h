/* Shared posing sessions: several clients pose one character together over
 * WebSocket. The server is the single ordering point: an accepted edit gets
 * the next sequence number, is committed to SQLite, applied, and the new
 * state (JSON + a binary pose frame with the Draco mesh, encoded once) is
 * pushed to every participant. */
#ifndef SF_SESSIONS_H
#define SF_SESSIONS_H

#include "http_session.h"
#include "sf_error.h"

typedef struct sf_sessions sf_sessions;

/* Open the store in data_dir and restore every session in it. */
sf_code sf_sessions_open(sf_server *srv, const char *data_dir, sf_sessions **out, sf_error *err);
void sf_sessions_free(sf_sessions *s);

/* /v1/sessions[/{id}[/ws|/animation|/animation.glb]] */
void sf_http_sessions(sf_conn *c, sf_http_request *r);

#endif
