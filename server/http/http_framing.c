#include "http_framing.h"

#include <string.h>

enum {
    START,          /* before the request line: CR LF ignored (RFC 9112 §2.2) */
    LINE,           /* inside a head line */
    LINE_START,     /* after a head line's LF */
    HEAD_END,       /* the blank line read: the parser decides what follows */
    OPAQUE,         /* a body by Content-Length, or none: to the message's end */
    SIZE,           /* chunk size digits */
    EXT,            /* after the size: BWS and extensions */
    SIZE_CR,        /* the size line's CR read */
    DATA,           /* chunk data, left bytes */
    DATA_CR, DATA_LF, /* the CRLF after a chunk's data */
    TRAILER_START,  /* at the start of a trailer line (or the final blank line) */
    TRAILER,        /* inside a trailer line */
    TRAILER_END_LF, /* the final blank line's CR read */
    DONE,           /* the message's last byte checked */
};

void sf_http_framing_start(sf_http_framing *f) { memset(f, 0, sizeof *f); }

void sf_http_framing_body(sf_http_framing *f, int chunked)
{
    f->state = chunked ? SIZE : OPAQUE;
    f->left = 0;
    f->digits = 0;
}

void sf_http_framing_consumed(sf_http_framing *f, size_t n) { f->ahead -= n < f->ahead ? n : f->ahead; }

static int hex(unsigned char ch)
{
    return ch >= '0' && ch <= '9' ? ch - '0'
           : ch >= 'a' && ch <= 'f' ? ch - 'a' + 10
           : ch >= 'A' && ch <= 'F' ? ch - 'A' + 10
                                    : -1;
}

/* RFC 9110 tchar, and what a chunk extension holds besides: BWS ; = */
static int ext_char(unsigned char ch)
{
    return (ch > 0x20 && ch < 0x7f && !strchr("\"(),/:<>?@[\\]{}", ch)) || ch == ' ' || ch == '\t';
}

static size_t broken(int *status, const char **why, int s, const char *w)
{
    *status = s;
    *why = w;
    return 0;
}

size_t sf_http_framing_check(sf_http_framing *f, const unsigned char *data, size_t n,
                             uint64_t body_room, int *status, const char **why)
{
    *status = 0;
    size_t i = f->ahead;
    for (; i < n && f->state != HEAD_END && f->state != DONE; i++) {
        unsigned char ch = data[i];
        switch (f->state) {
        case START:
            if (ch != '\r' && ch != '\n')
                f->state = LINE;
            break;
        case LINE:
            if (ch == '\n')
                f->state = LINE_START;
            break;
        case LINE_START:
            if (ch == ' ' || ch == '\t')
                return broken(status, why, 400,
                              "a header line begins with a space or tab (obs-fold, RFC 9112 "
                              "section 5.2): send each field on one line");
            f->state = ch == '\n' ? HEAD_END : ch == '\r' ? LINE_START : LINE;
            if (ch == '\r' && i + 1 < n && data[i + 1] != '\n')
                f->state = LINE; /* a CR inside a line: the parser judges it */
            break;
        case OPAQUE:
            i = n - 1; /* all of it: the parser stops at the message's end */
            break;
        case SIZE:
            if (hex(ch) >= 0) {
                if (++f->digits > 16)
                    return broken(status, why, 400, "a chunk size of more than 16 hex digits");
                f->left = f->left << 4 | (uint64_t)hex(ch);
                break;
            }
            if (f->digits == 0)
                return broken(status, why, 400, "a chunk line that does not start with its size");
            f->state = EXT; /* and this byte is the first after the size: */
            /* fall through */
        case EXT:
            if (f->quoted == 2) {
                f->quoted = 1;
            } else if (f->quoted == 1) {
                if (ch == '\\')
                    f->quoted = 2;
                else if (ch == '"')
                    f->quoted = 0;
                else if (ch < 0x20 && ch != '\t')
                    return broken(status, why, 400, "a control character in a chunk extension");
            } else if (ch == '"') {
                f->quoted = 1;
            } else if (ch == '\r') {
                f->state = SIZE_CR;
            } else if (ch == '\n') {
                return broken(status, why, 400, "a chunk line ends in a bare LF, not CRLF");
            } else if (!ext_char(ch)) {
                return broken(status, why, 400, "a chunk extension holds a character it may not");
            }
            break;
        case SIZE_CR:
            if (ch != '\n')
                return broken(status, why, 400, "a CR in a chunk line not followed by LF");
            if (f->left > body_room)
                return broken(status, why, 413, "a chunk larger than the body limit");
            body_room -= f->left;
            f->state = f->left ? DATA : TRAILER_START;
            break;
        case DATA: {
            size_t take = n - i < f->left ? n - i : (size_t)f->left;
            f->left -= take;
            i += take - 1;
            if (f->left == 0)
                f->state = DATA_CR;
            break;
        }
        case DATA_CR:
            if (ch != '\r')
                return broken(status, why, 400, "a chunk's data is not followed by CRLF");
            f->state = DATA_LF;
            break;
        case DATA_LF:
            if (ch != '\n')
                return broken(status, why, 400, "a chunk's data is not followed by CRLF");
            f->state = SIZE;
            f->digits = 0;
            f->left = 0;
            break;
        case TRAILER_START:
            if (ch == ' ' || ch == '\t')
                return broken(status, why, 400, "a trailer line begins with a space or tab (obs-fold)");
            f->state = ch == '\r' ? TRAILER_END_LF : ch == '\n' ? DONE : TRAILER;
            break;
        case TRAILER:
            if (ch == '\n')
                f->state = TRAILER_START;
            break;
        case TRAILER_END_LF:
            if (ch != '\n')
                return broken(status, why, 400, "the trailer section does not end in CRLF");
            f->state = DONE;
            break;
        }
    }
    f->ahead = i;
    return i;
}
