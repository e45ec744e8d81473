/* The browser client's files (GET /, /js/..., /css/...) from the server's
 * web folder (c->srv->web_fd), without leaving it. */
#ifndef SF_STATIC_FILES_H
#define SF_STATIC_FILES_H

#include "http_session.h"

void sf_http_static_file(sf_conn *c, sf_http_request *r);

#endif
