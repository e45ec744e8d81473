/* The HTTP API's router: the handler sketchfaced's HTTP listener is given
 * (app.c). It answers CORS preflights, then dispatches on method and path
 * to the handlers of api.h, or serves the static files. */
#ifndef SF_API_ROUTES_H
#define SF_API_ROUTES_H

#include "http_session.h"

extern const sf_http_handler sf_api_handler;

#endif
