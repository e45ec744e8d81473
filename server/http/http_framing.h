/* RFC 9112 framing that libhttp-parser (built lenient, as Debian ships it)
 * lets through, checked on the raw bytes before the parser sees them:
 *  - obs-fold: a header (or trailer) line that begins with a space or tab
 *    continues the previous field, which RFC 9112 §5.2 lets a server refuse
 *    and a proxy in front may read differently (request smuggling): 400;
 *  - chunk lines (§7.1): the size in at most 16 hex digits (else 400, not
 *    an overflow the parser calls "content-length"), a size that alone
 *    passes the body limit refused at once (413) instead of waited for,
 *    extensions of token and quoted-string characters only, and the line
 *    and each chunk's data ended by exactly CRLF: a bare LF in an
 *    extension would otherwise swallow the bytes after it.
 * The checker runs ahead of the parser over each message and stops where
 * the parser must speak first (the end of the head: is the body chunked?)
 * or where the message ends (the next one is checked from its start). */
#ifndef SF_HTTP_FRAMING_H
#define SF_HTTP_FRAMING_H

#include <stddef.h>
#include <stdint.h>

typedef struct sf_http_framing {
    int state;          /* where in the message the next byte is */
    uint64_t left;      /* chunk data bytes to come, or the size being read */
    int digits;         /* of the chunk size read so far */
    int quoted;         /* inside a quoted chunk-extension value (1), after its '\' (2) */
    size_t ahead;       /* bytes from the parser's position already checked */
} sf_http_framing;

/* A new message starts at the parser's position (the connection's first,
 * or the byte after the last message). */
void sf_http_framing_start(sf_http_framing *f);

/* The parser has read the head: its body is chunked or not (Content-Length,
 * or none: nothing of it to check). */
void sf_http_framing_body(sf_http_framing *f, int chunked);

/* Check the bytes of data[0..n) (data: the parser's position) past those
 * checked already; returns how many from data on the parser may be given
 * (all checked ones), or 0 with *status (400 or 413) and *why when the
 * framing is broken. body_room: body bytes the limit still allows. */
size_t sf_http_framing_check(sf_http_framing *f, const unsigned char *data, size_t n,
                             uint64_t body_room, int *status, const char **why);

/* The parser took n of the bytes given. */
void sf_http_framing_consumed(sf_http_framing *f, size_t n);

#endif
