/* Error codes and messages of libsketchface-client. */
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "sfc_internal.h"

const char *sfc_code_name(sfc_code code)
{
    switch (code) {
    case SFC_OK: return "ok";
    case SFC_ERR_INVALID: return "invalid";
    case SFC_ERR_CONNECT: return "connect";
    case SFC_ERR_TIMEOUT: return "timeout";
    case SFC_ERR_IO: return "io";
    case SFC_ERR_PROTOCOL: return "protocol";
    case SFC_ERR_SERVER: return "server";
    case SFC_ERR_NOMEM: return "nomem";
    }
    return "unknown";
}

sfc_code sfc_fail(sfc_error *err, sfc_code code, const char *fmt, ...)
{
    if (err) {
        memset(err, 0, sizeof *err);
        err->code = code;
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(err->message, sizeof err->message, fmt, ap);
        va_end(ap);
    }
    return code;
}

/* Copy n bytes of s into dst (size cap), replacing control characters, so a
 * hostile server cannot put terminal escapes into our messages. */
static void copy_clean(char *dst, size_t cap, const char *s, size_t n)
{
    if (n >= cap)
        n = cap - 1;
    for (size_t i = 0; i < n; i++) {
        unsigned char ch = (unsigned char)s[i];
        dst[i] = (ch < 0x20 || ch == 0x7f) ? ' ' : (char)ch;
    }
    dst[n] = '\0';
}

sfc_code sfc_server_error(sfc_error *err, int status, const char *error, size_t error_len,
                          const char *detail, size_t detail_len)
{
    if (!err)
        return SFC_ERR_SERVER;
    memset(err, 0, sizeof *err);
    err->code = SFC_ERR_SERVER;
    err->status = status;
    copy_clean(err->error, sizeof err->error, error ? error : "", error ? error_len : 0);
    copy_clean(err->detail, sizeof err->detail, detail ? detail : "", detail ? detail_len : 0);
    snprintf(err->message, sizeof err->message, "server: %d %s%s%s", status,
             err->error[0] ? err->error : "error", err->detail[0] ? ": " : "", err->detail);
    return SFC_ERR_SERVER;
}
