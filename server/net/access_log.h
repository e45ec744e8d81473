/* The access log: one line per request, frame or upgrade, from every
 * protocol (HTTP, WebSocket, binary frames). */
#ifndef SF_ACCESS_LOG_H
#define SF_ACCESS_LOG_H

#include <stddef.h>
#include <stdio.h>

#include "connection.h"
#include "sf_error.h"

/* "-": stderr, "off" or NULL: none (NULL returned, err untouched), else a
 * file appended to, line-buffered. NULL with err set on failure. */
FILE *sf_access_log_open(const char *spec, sf_error *err);
/* Closes what sf_access_log_open opened (not stderr). NULL is fine. */
void sf_access_log_close(FILE *log);

/* The line of one request on c (nothing when c's server has no log). */
void sf_access_log(const sf_conn *c, const char *method, const char *target, size_t target_len,
                   int status, size_t bytes, double seconds);

#endif
