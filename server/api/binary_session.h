/* The binary protocol (proto/PROTOCOL.md) on a plain TCP connection:
 * frames back to back, each answered in order with its request id. */
#ifndef SF_BINARY_SESSION_H
#define SF_BINARY_SESSION_H

#include "connection.h"

extern const sf_conn_proto sf_binary_proto;

#endif
